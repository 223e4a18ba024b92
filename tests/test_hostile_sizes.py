"""Hostile sizes (issue 22): a count that would allocate gigabytes or run for hours is
refused before anything big is allocated, with the estimate and the documented bound.

- Weber-Penn count parameters (`1Branches`, `0CurveRes`, `Leaves`, `Levels`, splits)
  have upper bounds in the parameter table (`weberpenn_params.MAX_*`), and the tree's
  stems, segments and leaves are estimated from the parameters before growing
  (`weberpenn.check_size`: `MAX_TREE_STEMS`, `MAX_TREE_SEGMENTS`,
  `leaves.MAX_TREE_LEAVES`), in a config, an Arbaro XML file or `treewind tree -p`.
- The leaf rule's `per_metre` is bounded (`leaves.MAX_LEAVES_PER_METRE`) and a file
  tree's leaves are counted before the leaf arrays are made.
- A stand's trees are bounded (`stand.MAX_TREES`), and the run's segments summed over
  the stand from the template's estimate (`plan.MAX_RUN_SEGMENTS`).
- Frames (`time_domain.MAX_FRAMES`), gusts (`plan.MAX_GUSTS`), drag points
  (`plan.MAX_DRAG_POINTS`) and the run's memory (`plan.memory_limit`: a share of the
  machine's RAM, or TREEWIND_MEMORY_LIMIT_MB) are checked by the plan before the FLIP
  particles, grids or noise texture exist; `--dry-run` reports the estimate and the
  limit without allocating them.

Every refusal is checked by `hostile.assert_refused`: exit 2, one paragraph naming the
problem, under 5 s and 200 MB.
"""

import pytest
from hostile import assert_refused, run_cli

from treewind.plan import MEMORY_LIMIT_ENV
from treewind.trees.leaves import MAX_TREE_LEAVES
from treewind.trees.load import PRESET_DIR, read_preset
from treewind.trees.weberpenn import (
    MAX_TREE_SEGMENTS,
    MAX_TREE_STEMS,
    estimate_size,
    generate,
    resolve_params,
)

ASPEN = "{source: weberpenn, species: quaking_aspen, params: {%s}}"
SMALL_ASPEN = ASPEN % "Levels: 2, 1Branches: 4"
QUIET = "turbulence: {enabled: false}\nwind: {model: prescribed}\n"


@pytest.fixture(scope="module", autouse=True)
def warmed_up():
    """Import what `simulate` imports (scipy among it: seconds under tracemalloc) and
    load the tree builder's numba kernels once for the module, by building a tiny tree:
    a case's time and memory are then its own work, not Python's or numba's."""
    import treewind.simulation  # noqa: F401
    from treewind.scene import default_leaves, default_wood
    from treewind.trees.load import TreeSpec, build_tree

    spec = TreeSpec("weberpenn", default_leaves(), default_wood(), params={"Levels": 1})
    build_tree(spec, 0)


def one_tree(params: str) -> str:
    return f"{QUIET}trees: [{ASPEN % params}]\n"


def skeleton(tmp_path, twig_length: float = 1000.0):
    """A skeleton CSV: a 10 m trunk and one twig (radius 5 mm) of `twig_length` m."""
    path = tmp_path / "skel.csv"
    path.write_text(
        "id,parent,x0,y0,z0,x1,y1,z1,radius\n"
        "0,-1,0,0,0,0,0,10,0.2\n"
        f"1,0,0,0,10,{twig_length},0,10,0.005\n"
    )
    return path


def arbaro(tmp_path, **params):
    path = tmp_path / "species.xml"
    rows = "".join(f"<param name='{k}' value='{v}'/>" for k, v in params.items())
    path.write_text(f"<arbaro><species name='x'>{rows}</species></arbaro>")
    return path


# --- config check: each count is refused before anything is built --------------------

CONFIG_CASES = {
    "wp_1branches_in_the_millions": (
        one_tree("1Branches: 5000000"),
        ("trees[0]", "1Branches", "5000000", "10000"),
    ),
    "wp_0curveres_in_the_millions": (
        one_tree("0CurveRes: 2000000"),
        ("0CurveRes", "1000"),
    ),
    "wp_leaves_in_the_millions": (one_tree("Leaves: 5000000"), ("Leaves", "10000")),
    "wp_levels_a_million": (one_tree("Levels: 1000000"), ("Levels", "[1, 4]")),
    "wp_base_splits_a_million": (one_tree("0BaseSplits: 1000000"), ("0BaseSplits",)),
    "wp_leaves_nan": (one_tree("Leaves: .nan"), ("Leaves", "nan")),
    "wp_branches_each_bounded_but_product_of_millions": (
        one_tree("1Branches: 2000, 2Branches: 2000"),
        ("stems", f"{MAX_TREE_STEMS:,}", "stems per level", "nBranches"),
    ),
    "wp_leaves_each_bounded_but_product_of_millions": (
        one_tree("Leaves: 10000"),
        ("leaves", f"{MAX_TREE_LEAVES:,}"),
    ),
    "wp_segsplits_grow_geometrically": (
        one_tree("2CurveRes: 1000, 2SegSplits: 2"),
        ("segments", "over 1e308", f"{MAX_TREE_SEGMENTS:,}", "nSegSplits"),
    ),
    "stand_of_a_million_trees": (
        f"{QUIET}stand: {{rows: 1000, cols: 1000, tree: {SMALL_ASPEN}}}\n",
        ("stand", "1,000,000 trees", "10,000"),
    ),
    "stand_rows_beyond_the_bound": (
        f"{QUIET}stand: {{rows: 100000, cols: 1, tree: {SMALL_ASPEN}}}\n",
        ("stand.rows", "10000"),
    ),
    "duration_of_1e9_s": (
        f"time: {{duration: 1.0e9}}\n{QUIET}trees: [{SMALL_ASPEN}]\n",
        ("time", "2.4e+10 frames", "1,000,000"),
    ),
    "duration_inf": (
        f"time: {{duration: .inf}}\n{QUIET}trees: [{SMALL_ASPEN}]\n",
        ("time.duration",),
    ),
    "fps_times_duration_beyond_the_bound": (
        f"time: {{fps: 1000, duration: 1.0e4}}\n{QUIET}trees: [{SMALL_ASPEN}]\n",
        ("time", "1e+07 frames", "1,000,000"),
    ),
    "frames_beyond_the_bound": (
        f"time: {{frames: 2000000000}}\n{QUIET}trees: [{SMALL_ASPEN}]\n",
        ("time.frames", "1000000"),
    ),
    "domain_cell_subnormal": (
        f"domain: {{cell: 1.0e-320}}\n{QUIET}trees: [{SMALL_ASPEN}]\n",
        ("domain.cell", "50,000,000"),
    ),
}


@pytest.mark.parametrize("text,fragments", CONFIG_CASES.values(), ids=CONFIG_CASES.keys())
def test_config_check_refuses(tmp_path, text, fragments):
    path = tmp_path / "run.yaml"
    path.write_text(text)
    assert_refused(["config", "check", path], *fragments)


def test_stand_list_beyond_the_bound_is_refused():
    """A list layout of 10,001 positions (validated directly: the YAML of such a list
    alone takes seconds to parse)."""
    from pydantic import ValidationError

    from treewind.config import StandConfig

    tree = {"source": "weberpenn", "species": "quaking_aspen"}
    positions = [(float(i), 0.0) for i in range(10_001)]
    with pytest.raises(ValidationError, match="10,001 trees; a run may have at most 10,000"):
        StandConfig(layout="list", tree=tree, positions=positions)


@pytest.mark.parametrize("per_metre", ["1.0e12", ".nan", ".inf", "-1"])
def test_config_check_refuses_leaves_per_metre(tmp_path, per_metre):
    csv = skeleton(tmp_path)
    path = tmp_path / "run.yaml"
    path.write_text(
        f"{QUIET}trees: [{{source: skeleton, file: {csv}, leaves: {{per_metre: {per_metre}}}}}]\n"
    )
    assert_refused(["config", "check", path], "per_metre")


def test_config_check_refuses_an_arbaro_file_in_the_millions(tmp_path):
    xml = arbaro(tmp_path, Levels=3, **{"1Branches": 5_000_000})
    path = tmp_path / "run.yaml"
    path.write_text(f"{QUIET}trees: [{{source: weberpenn, file: {xml}}}]\n")
    assert_refused(["config", "check", path], "trees[0]", "1Branches", "10000")


# --- simulate --dry-run: the plan refuses before the big arrays ----------------------


def dry_run(tmp_path, text: str, *fragments: str, args=()):
    path = tmp_path / "run.yaml"
    path.write_text(text)
    return assert_refused(
        ["simulate", path, "--dry-run", "-o", tmp_path / "out", *args], *fragments
    )


def test_dry_run_refuses_particles_just_under_the_cell_limit(tmp_path, monkeypatch):
    """50,000,000 cells (the limit) x 64 particles: 3.2e9 particles, ~300 GB; refused
    from the config, with the estimate and the machine's limit, allocating nothing."""
    monkeypatch.delenv(MEMORY_LIMIT_ENV, raising=False)
    dry_run(
        tmp_path,
        "domain: {size: [500, 500, 200], cell: 1.0, particles_per_cell: 64}\n"
        "wind: {model: flip}\ntrees: [{source: weberpenn, species: quaking_aspen,"
        " params: {Levels: 2, 1Branches: 4}, position: [20, 0, 0]}]\n",
        "3,200,000,000 FLIP particles",
        "MB of memory",
        "more than the limit",
        "of this machine's",
        MEMORY_LIMIT_ENV,
    )


def test_dry_run_refuses_above_the_limit_of_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv(MEMORY_LIMIT_ENV, "50")
    dry_run(
        tmp_path,
        "domain: {size: [40, 20, 20], cell: 0.5}\nwind: {model: flip}\n"
        "trees: [{source: weberpenn, species: quaking_aspen, params: {Levels: 2},"
        " position: [10, 0, 0]}]\n",
        "MB of memory",
        f"limit of 50 MB ({MEMORY_LIMIT_ENV}=50)",
    )


@pytest.mark.parametrize(
    "value", ["lots", "-5", "nan", "x" * 100_000], ids=["word", "negative", "nan", "100_kB"]
)
def test_dry_run_refuses_a_bad_memory_limit(tmp_path, monkeypatch, value):
    monkeypatch.setenv(MEMORY_LIMIT_ENV, value)
    dry_run(tmp_path, f"{QUIET}trees: [{SMALL_ASPEN}]\n", MEMORY_LIMIT_ENV, "positive number")


def test_dry_run_refuses_a_gust_table_of_millions(tmp_path):
    """1e8 s at 0.01 fps is 1e6 frames, within MAX_FRAMES, but a gust every 8 s is
    12.5 million gusts: refused before the table is drawn."""
    dry_run(
        tmp_path,
        "time: {fps: 0.01, duration: 1.0e8}\nnoise: {fps: 24}\n"
        "turbulence: {enabled: false}\n"
        "wind: {model: prescribed, gusts: {mean_interval: 8}}\n"
        f"trees: [{SMALL_ASPEN}]\n",
        "wind.gusts",
        "12,500,000 gusts",
        "100,000",
    )


def test_dry_run_refuses_a_stand_whose_segments_add_up(tmp_path):
    """100 x 100 willows, each within its own budget: ~1.6e9 segments over the stand,
    estimated from the template's parameters (no tree grown)."""
    dry_run(
        tmp_path,
        f"{QUIET}stand: {{rows: 100, cols: 100, tree: {{source: weberpenn,"
        " species: weeping_willow}}\n",
        "10,000 trees",
        "segments",
        "5,000,000",
    )


def test_dry_run_refuses_frames_beyond_the_bound(tmp_path):
    dry_run(tmp_path, f"{QUIET}trees: [{SMALL_ASPEN}]\n", "--frames", args=["--frames", 10**12])


def test_dry_run_refuses_a_skeleton_with_millions_of_leaves(tmp_path):
    """1 km of twig at 10,000 leaves a metre (each value within its bound): 10 million
    leaves, counted before the leaf arrays are made."""
    csv = skeleton(tmp_path)
    dry_run(
        tmp_path,
        f"{QUIET}trees: [{{source: skeleton, file: {csv}, leaves: {{per_metre: 10000}}}}]\n",
        "trees[0]",
        "skel.csv",
        "leaves on the twigs",
        f"{MAX_TREE_LEAVES:,}",
    )


def test_dry_run_reports_the_estimate_and_the_limit_without_allocating(tmp_path, monkeypatch):
    """64 million particles (~9 GB when run): the dry run plans them from the config and
    stays small; the plan gives the memory estimate, its limit and the output sizes."""
    monkeypatch.setenv(MEMORY_LIMIT_ENV, "1000000")
    path = tmp_path / "run.yaml"
    path.write_text(
        "time: {fps: 24, frames: 2}\n"
        "domain: {size: [400, 200, 100], cell: 1.0, particles_per_cell: 8}\n"
        "wind: {model: flip}\ntrees: [{source: weberpenn, species: quaking_aspen,"
        " params: {Levels: 2, 1Branches: 4}, position: [20, 0, 0]}]\n"
    )
    result, seconds, megabytes, _ = run_cli(["simulate", path, "--dry-run", "-o", tmp_path / "o"])
    assert result.exit_code == 0, result.output
    assert "64,000,000" in result.output
    assert "limit 1,000,000 MB" in result.output
    assert "checkpoint" in result.output
    assert megabytes < 200 and seconds < 10, (megabytes, seconds)
    assert not (tmp_path / "o").exists()


# --- treewind tree ---------------------------------------------------------------------

TREE_CASES = {
    "param_in_the_millions": (
        ["-p", "1Branches=5000000"],
        ("quaking_aspen", "1Branches", "10000"),
    ),
    "params_whose_product_is_millions": (
        ["-p", "1Branches=3000", "-p", "2Branches=3000"],
        ("quaking_aspen", "stems", f"{MAX_TREE_STEMS:,}"),
    ),
    "param_inf": (["-p", "0CurveRes=1e400"], ("0CurveRes",)),
    "param_of_300_kB": (["-p", "Shape=" + "x" * 300_000], ("Shape", "300,000 characters")),
    "cell_of_a_nanometre": (
        ["-p", "Levels=2", "--cell", "1e-9"],
        ("--cell", "drag points", "20,000,000"),
    ),
    "leaves_per_metre_nan": (["--leaves-per-metre", "nan"], ("--leaves-per-metre", "nan")),
    "leaves_per_metre_1e12": (["--leaves-per-metre", "1e12"], ("--leaves-per-metre", "10000")),
}


@pytest.mark.parametrize("args,fragments", TREE_CASES.values(), ids=TREE_CASES.keys())
def test_tree_refuses(args, fragments):
    assert_refused(["tree", "quaking_aspen", *args], *fragments)


def test_tree_refuses_an_arbaro_file_in_the_millions(tmp_path):
    xml = arbaro(tmp_path, Levels=2, **{"1Branches": 2000, "1CurveRes": 1000})
    assert_refused(["tree", xml], "species.xml", "segments", f"{MAX_TREE_SEGMENTS:,}")


def test_tree_refuses_a_skeleton_with_millions_of_leaves(tmp_path):
    csv = skeleton(tmp_path)
    assert_refused(
        ["tree", csv, "--leaves-per-metre", "10000"], "skel.csv", "leaves", f"{MAX_TREE_LEAVES:,}"
    )


# --- the estimate is an upper bound, and the bundled trees are well within it ----------


@pytest.mark.parametrize("species", sorted(p.stem for p in PRESET_DIR.glob("*.yaml")))
def test_bundled_species_are_well_within_the_budget(species):
    p = resolve_params(read_preset(PRESET_DIR / f"{species}.yaml"))
    size = estimate_size(p, p["Levels"])
    assert size.stems < MAX_TREE_STEMS / 2
    assert size.segments < MAX_TREE_SEGMENTS / 5
    assert size.leaves < MAX_TREE_LEAVES / 5


@pytest.mark.parametrize(
    "params",
    [
        {"Levels": 3, "1Branches": 20, "2Branches": 8, "Leaves": 6},
        {"Levels": 4, "1Branches": 6, "2Branches": 5, "3Branches": 4, "Leaves": -3},
        {"Levels": 3, "0BaseSplits": 2, "0SegSplits": 0.5, "1SegSplits": 0.3, "Leaves": 4},
        {"Levels": 2, "1Branches": 30, "1Length": 0.8, "1LengthV": 0.3, "Shape": 3},
    ],
    ids=["plain", "four_levels_fan", "splits", "varied_lengths"],
)
def test_the_estimate_bounds_the_grown_tree(params):
    p = resolve_params(params)
    size = estimate_size(p, p["Levels"])
    for seed in (0, 1):
        tree = generate(params, seed=seed, refine_flare=True)
        assert tree.n_segments <= size.segments
        assert tree.n_leaves <= size.leaves
        assert tree.stems_per_level().sum() <= size.segments
