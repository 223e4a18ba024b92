"""`treewind tree`: build, inspect and export one tree."""

import math
import time

import click
import numpy as np

from treewind.cli.base import InputError, cli, reports_input_errors
from treewind.config import DomainConfig, LeafRuleConfig, TreewindConfig
from treewind.errors import excerpt
from treewind.trees.leaves import MAX_LEAVES_PER_METRE


def _parse_params(pairs) -> dict:
    params = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise InputError(
                f"-p {excerpt(pair)}: give a Weber-Penn"
                " parameter as NAME=VALUE, e.g. -p 1Branches=30."
            )
        try:
            number = float(value)
            params[key] = int(number) if number.is_integer() and "." not in value else number
        except ValueError:
            params[key] = value
    return params


@cli.command()
@click.argument("source")
@click.option("--seed", default=TreewindConfig.model_fields["seed"].default, show_default=True,
              type=int, help="Seed of the tree.")  # fmt: skip
@click.option("--stats", is_flag=True, help="Print the tree's statistics (default when no -o).")
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False),
    help="Write a static glTF 2.0 binary (.glb): tubes, leaf cards, y up.",
)
@click.option(
    "--drag-points",
    is_flag=True,
    help="Add the drag points where the tree meets the wind grid (one per cell length of"
    " segment) to the .glb as a separate, see-through mesh of spheres of a fifth of a cell.",
)
@click.option(
    "--cell",
    default=DomainConfig.model_fields["cell"].default,
    show_default=True,
    type=float,
    help="Wind cell size (m) the drag points are made for.",
)
@click.option(
    "-p",
    "--param",
    "params",
    multiple=True,
    metavar="NAME=VALUE",
    help="Override a Weber-Penn parameter (repeatable), e.g. -p 1Branches=30.",
)
@click.option(
    "--leaves-per-metre",
    type=float,
    default=None,
    help="Leaves per metre of twig for QSM and skeleton trees (default"
    f" {LeafRuleConfig.model_fields['per_metre'].default:g}, as trees[].leaves.per_metre).",
)
@reports_input_errors
def tree(source, seed, stats, output, drag_points, cell, params, leaves_per_metre):
    """Build one tree from SOURCE, print its statistics and/or write it as glTF.

    SOURCE is a species preset name (quaking_aspen, black_tupelo, ca_black_oak,
    weeping_willow), a Weber-Penn parameter file (.yaml, or an Arbaro species .xml), a
    QSM (SimpleForest .csv, TreeQSM .mat or .txt) or a skeleton .csv (id, parent,
    x0, y0, z0, x1, y1, z1, radius).

    \b
    Examples:
      treewind tree quaking_aspen --stats -o aspen.glb
      treewind tree QSM.csv --stats -o qsm.glb --drag-points --cell 0.25
    """
    import dataclasses

    from treewind.io.run import check_output_file
    from treewind.plan import check_drag_points
    from treewind.scene import default_leaves, default_wood
    from treewind.trees.load import build_tree, spec_from_path

    if output and not output.lower().endswith(".glb"):
        raise InputError(
            f"-o {output}: trees are written as binary glTF; give a file name ending in .glb."
        )
    if output:
        check_output_file(output, "tree")  # before the tree is built
    if not (cell > 0 and math.isfinite(cell)):
        raise InputError(f"--cell must be a positive length in m (got {cell}).")
    spec = spec_from_path(source, default_leaves(), default_wood())
    if params:
        if spec.kind != "weberpenn":
            raise InputError(f"-p applies to Weber-Penn trees only; {source} is a {spec.kind}.")
        spec = dataclasses.replace(spec, params=_parse_params(params))
    if leaves_per_metre is not None:
        if not 0 <= leaves_per_metre <= MAX_LEAVES_PER_METRE:  # NaN too
            raise InputError(
                f"--leaves-per-metre must be a number of leaves per metre of twig in"
                f" [0, {MAX_LEAVES_PER_METRE:g}] (got {leaves_per_metre})."
            )
        spec = dataclasses.replace(
            spec, leaves=dataclasses.replace(spec.leaves, per_metre=leaves_per_metre)
        )
    started = time.perf_counter()
    model = build_tree(spec, seed)
    elapsed = time.perf_counter() - started
    click.echo(f"built {source} (seed {seed}) in {elapsed:.2f} s", err=True)
    if stats or not output or drag_points:  # both make the drag points: count them first
        check_drag_points(model.segment_length, cell, key="--cell")
    if stats or not output:
        click.echo(_tree_stats(model, cell))
    if output:
        import numpy as np

        from treewind.io.gltf_static import write_static_glb

        spheres = None
        if drag_points:
            points = _drag_points(model, cell)
            spheres = (points, np.full(len(points), cell / 5))
        write_static_glb(output, model, drag_points=spheres)
        click.echo(f"wrote {output}", err=True)


def _drag_points(model, cell: float):
    """(P, 3) m: the tree's drag points at rest for wind cells of `cell` m
    (`physics.exchange.DragPoints`)."""
    import numpy as np

    from treewind.physics.branches import Segments
    from treewind.physics.exchange import DragPoints
    from treewind.quaternion import rotate
    from treewind.trees.measures import rest_pose

    pose = rest_pose(model)
    axis = rotate(pose.rotation, np.broadcast_to([0.0, 0.0, 1.0], pose.base.shape))
    segments = Segments(pose.base, np.zeros_like(pose.base), axis, pose.base, pose.rotation)
    return DragPoints(model.segment_length, cell).positions(segments)


def _thickening(model) -> str:
    """How many twigs the pipe model thickened for their leaves, and by how much."""
    factor = model.segment_thickening
    if factor is None:
        return "n/a"
    thick = factor[factor > 1.0]
    if not len(thick):
        return "none thickened (pipe model off, huber_value 0, or every twig holds its leaves)"
    return (
        f"{len(thick):,} of {model.segment_count:,} segments thickened for their leaves,"
        f" radius x{np.median(thick):.2f} median, x{thick.max():.1f} at most"
    )


def _first_mode(model) -> str:
    """The lowest mode of the articulated tree with the default branches settings."""
    from treewind.parameters import default_branch_parameters
    from treewind.physics.branches import tree_mechanics

    mech = tree_mechanics(model, default_branch_parameters())
    root = (
        "root clamped"
        if math.isinf(mech.root_stiffness)
        else f"root plate k_r {mech.root_stiffness / 1e3:,.0f} kN m/rad"
    )
    return (
        f"{mech.first_frequency:.3f} Hz lowest, {mech.sway_frequency:.3f} Hz trunk mode"
        f" (default branches settings); {root}"
    )


def _tree_stats(model, cell: float) -> str:
    from treewind.trees import measures

    pose = measures.rest_pose(model)
    front = measures.frontal_area(model, (1.0, 0.0, 0.0), pose)
    stems = ", ".join(f"{n:,}" for n in measures.stems_per_order(model))
    dbh = measures.diameter_at_breast_height(model, pose)
    rows = [
        ("segments", f"{model.segment_count:,}"),
        ("stems per level", stems),
        ("leaves", f"{model.leaf_count:,}"),
        ("height", f"{measures.height(model, pose):.2f} m"),
        ("DBH (1.3 m)", f"{dbh:.3f} m" if dbh == dbh else "n/a (shorter than 1.3 m)"),
        ("leaf area", f"{measures.total_leaf_area(model):.2f} m^2 (one-sided)"),
        (
            "frontal area (+x)",
            f"wood {front['wood']:.2f} m^2, leaves {front['leaves']:.2f} m^2,"
            f" total {front['total']:.2f} m^2",
        ),
        ("wood mass", f"{measures.subtree_mass(model)[0]:.1f} kg"),
        (
            "wood",
            f"E {model.segment_youngs_modulus.max() / 1e9:.2f} GPa (mature), green"
            f" density {model.segment_density.max():.0f} kg/m^3",
        ),
        ("pipe model", _thickening(model)),
        ("sway (articulated)", _first_mode(model)),
        (
            "first frequency",
            f"{measures.first_frequency_estimate(model, pose):.3f} Hz"
            " (uniform-cantilever estimate)",
        ),
        (f"drag points ({cell:g} m cells)", f"{len(_drag_points(model, cell)):,}"),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join([f"tree: {model.name}"] + [f"  {k:<{width}}  {v}" for k, v in rows])
