"""`treewind sweep`: many runs over axes of values, on Dask."""

import click

from treewind.cli.base import InputError, cli, reports_input_errors
from treewind.errors import excerpt, short

# --- treewind sweep -----------------------------------------------------------------


@cli.command()
@click.argument("sweep_file", metavar="SWEEP.yaml", type=click.Path(dir_okay=False))
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Folder of the sweep (default: the sweep file's output, else"
              " out/<sweep file name>).")  # fmt: skip
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="An existing Dask scheduler, e.g. tcp://host:8786 (default: a"
              " LocalCluster here). Every worker must see the output folder.")  # fmt: skip
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=None,
    help="LocalCluster workers (default: cores / threads per run).",
)
@click.option(
    "--threads-per-run",
    type=click.IntRange(min=1),
    default=None,
    help="numba threads of each run (default: cores / workers, else 1).",
)
@click.option("--resume", is_flag=True,
              help="Continue a sweep: skip complete runs, resume interrupted ones from"
              " their last frame, run failed and missing ones again.")  # fmt: skip
@click.option("--dry-run", is_flag=True, help="Expand and validate the runs, list them, stop.")
@reports_input_errors
def sweep(sweep_file, out_dir, scheduler, workers, threads_per_run, resume, dry_run):
    """Many runs: a base config and axes of values at dotted keys, on Dask.

    Each run (one combination of the axes, or one step of their zip) is simulated and
    analysed as one Dask task in OUT/runs/run-NNNN/. OUT/sweep.json indexes the runs,
    their parameters and status (rewritten after each run); OUT/sweep.csv has one row
    per run with its parameters and the summary of 'treewind analyze'. A failing run is
    recorded with its error (OUT/runs/run-NNNN/error.txt) and the others go on; the
    exit status is then 1.

    \b
    A sweep file:
      base: demo.yaml                 # relative to the sweep file
      set: {time.duration: 2.0}       # for every run
      axes:
        wind.event[0].speed: [3, 6]
        trees[0].seed: range(2)       # or linspace(a, b, n)
      combine: product                # or zip
      output: out/my_sweep
      analyze: {start: 1.0, select: tips}

    \b
      treewind sweep configs/sweep_example.yaml
      treewind sweep configs/sweep_example.yaml --resume
      treewind sweep study.yaml --scheduler tcp://head:8786 -o /shared/study
    """
    from treewind.sweep.engine import local_layout, prepare, run_sweep

    if scheduler is not None and workers is not None:
        raise InputError(
            "--workers sizes a LocalCluster; with --scheduler the cluster has its own."
        )
    plan = prepare(sweep_file, out_dir)
    if dry_run:
        n_workers, threads = local_layout(workers, threads_per_run)
        click.echo(f"{len(plan.runs)} runs ({plan.spec.combine} of {len(plan.spec.axes)} axes)"
                   f" -> {plan.output}")  # fmt: skip
        for run in plan.runs:
            params = ", ".join(f"{short(k)}={excerpt(v)}" for k, v in run.params.items())
            click.echo(f"  {run.name}: {params}")
        if scheduler is None:
            click.echo(f"would use a LocalCluster of {n_workers} workers x {threads} numba threads")
        return
    try:
        outcome = run_sweep(plan, scheduler, workers, threads_per_run, resume,
                            report=lambda line: click.echo(line, err=True))  # fmt: skip
    except KeyboardInterrupt:
        click.echo(f"interrupted: completed runs are in {plan.output}; continue with --resume.",
                   err=True)  # fmt: skip
        raise SystemExit(130) from None
    done, failed = outcome.count("complete"), outcome.count("failed")
    hours = outcome.seconds / 3600
    click.echo(
        f"{done} of {len(outcome.records)} runs complete, {failed} failed, in"
        f" {outcome.seconds:.0f} s; table {outcome.table}"
    )
    ran = [r for r in outcome.records if r["seconds"] is not None and r["status"] == "complete"]
    if ran and hours > 0:
        click.echo(f"throughput: {len(ran) / hours:.0f} runs/hour of this sweep's runs")
    if failed:
        for r in outcome.records:
            if r["status"] == "failed":
                where = plan.output / r["dir"] / "error.txt"
                click.echo(f"  {r['name']} failed: {r['error']} (see {where})", err=True)
        raise SystemExit(1)
