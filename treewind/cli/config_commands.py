"""`treewind config check` and `treewind config schema`."""

import json

import click

from treewind.cli.base import cli, reports_input_errors

# --- treewind config ----------------------------------------------------------------


@cli.group()
def config():
    """Check run configs and print their schema."""


@config.command("check")
@click.argument("file", type=click.Path(dir_okay=False))
@reports_input_errors
def config_check(file):
    """Validate FILE and print it resolved, every default filled in.

    All problems of the file are reported at once, each with its line and dotted key;
    the exit status is 2 when there is any. Then the inputs it names are opened and
    checked as far as that is cheap, as `simulate --dry-run` does before it builds the
    trees: QSM and skeleton files are read (their cylinders), Weber-Penn parameter
    files and presets resolved, and every tree's size held against its budget.
    """
    from treewind.config import dump_resolved, load_config
    from treewind.scene import estimate_stand_size

    config = load_config(file)
    trees, segments, leaves = estimate_stand_size(config)
    click.echo(dump_resolved(config), nl=False)
    click.echo(
        f"{file}: valid ({trees:,} tree{'s' if trees != 1 else ''}, at most {segments:,.0f}"
        f" segments and {leaves:,.0f} leaves)",
        err=True,
    )


@config.command("schema")
def config_schema():
    """Print the JSON Schema of run configs (for editors' completion and checks)."""
    from treewind.config import TreewindConfig

    schema = TreewindConfig.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "treewind run configuration"
    click.echo(json.dumps(schema, indent=2))
