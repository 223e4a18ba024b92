"""Tests of the Weber & Penn 1995 tree generator and the Arbaro species-file reader.

Reference: J. Weber and J. Penn, "Creation and Rendering of Realistic Trees", SIGGRAPH 95,
section 4 (the model) and table 1 (the parameters). Arbaro species files are read from
../shared/ref/arbaro (never copied into the repository); tests needing them skip without it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from treewind.errors import TreewindInputError
from treewind.trees.arbaro import read_arbaro_params
from treewind.trees.weberpenn import (
    DEFAULTS,
    WeberPennTree,
    generate,
    resolve_params,
    shape_ratio,
    stem_radius,
)

SPECIES = (
    "black_tupelo",
    "ca_black_oak",
    "eastern_cottonwood",
    "european_larch",
    "lombardy_poplar",
    "palm",
    "quaking_aspen",
    "sassafras",
    "tamarack",
    "weeping_willow",
)

# Geometric identities (child base on parent segment, lengths) are computed from the same
# float64 numbers through a handful of operations on values of at most ~50 m, so rounding
# error is ~1e-14 m; 1e-6 m is the tolerance the skeleton contract promises.
POS_TOL = 1e-6


def _species(shared_ref: Path, name: str) -> dict:
    path = shared_ref / "arbaro" / f"{name}.xml"
    if not path.is_file():
        pytest.skip(f"Arbaro file {path} not present")
    return read_arbaro_params(path)


def _simple(**overrides) -> dict:
    """A small deterministic tree: cylindrical shape, no splits, no pruning, no variation."""
    p = {
        "Shape": 3,
        "Levels": 2,
        "Scale": 10.0,
        "ScaleV": 0.0,
        "BaseSize": 0.2,
        "Ratio": 0.02,
        "PruneRatio": 0.0,
        "Leaves": 0,
        "0BaseSplits": 0,
        "0CurveRes": 5,
        "1CurveRes": 4,
        "2CurveRes": 3,
        "3CurveRes": 2,
        "1Branches": 12,
        "1Length": 0.4,
        "1LengthV": 0.0,
        "1DownAngle": 50.0,
        "1DownAngleV": 0.0,
        "2Length": 0.5,
        "2LengthV": 0.0,
    }
    for n in range(4):
        p[f"{n}SegSplits"] = 0.0
    p.update(overrides)
    return p


def assert_valid(tree: WeberPennTree) -> None:
    """Structural contract of `WeberPennTree` (section 4: stems as chains of segments)."""
    m = tree.n_segments
    assert m > 0
    for name in ("parent", "order", "branch"):
        assert getattr(tree, name).dtype == np.int32 and getattr(tree, name).shape == (m,)
    assert tree.base.shape == tree.tip.shape == (m, 3)
    idx = np.arange(m)
    assert tree.parent[0] == -1
    assert np.all(tree.parent[1:] >= 0)
    assert np.all(tree.parent < idx), "parent-before-child order"
    for arr in (tree.base, tree.tip, tree.radius_base, tree.radius_tip, tree.along):
        assert np.all(np.isfinite(arr))
    assert np.all(np.linalg.norm(tree.tip - tree.base, axis=1) > 0)
    assert np.all(tree.radius_base > 0) and np.all(tree.radius_tip > 0)
    assert np.all((tree.along >= 0) & (tree.along <= 1))
    c = idx[1:]
    p = tree.parent[c]
    expect = tree.base[p] + tree.along[c, None] * (tree.tip[p] - tree.base[p])
    np.testing.assert_allclose(tree.base[c], expect, rtol=0, atol=POS_TOL)
    # Levels never decrease from parent to child, and increase by at most one.
    assert np.all((tree.order[c] - tree.order[p] >= 0) & (tree.order[c] - tree.order[p] <= 1))
    # Branch ids are consecutive from 0.
    assert np.array_equal(np.unique(tree.branch), np.arange(tree.branch.max() + 1))
    # Leaves.
    n = tree.n_leaves
    assert tree.leaf_segment.shape == (n,) and tree.leaf_position.shape == (n, 3)
    assert tree.leaf_size.shape == (n, 2)
    if n:
        assert np.all((tree.leaf_segment >= 0) & (tree.leaf_segment < m))
        for arr in (tree.leaf_position, tree.leaf_normal, tree.leaf_axis, tree.leaf_size):
            assert np.all(np.isfinite(arr))
        # Unit vectors: normalised in float64, so 1e-9 is ample.
        np.testing.assert_allclose(np.linalg.norm(tree.leaf_axis, axis=1), 1.0, atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(tree.leaf_normal, axis=1), 1.0, atol=1e-9)
        dots = np.einsum("ij,ij->i", tree.leaf_axis, tree.leaf_normal)
        np.testing.assert_allclose(dots, 0.0, atol=1e-9)
        assert np.all(tree.leaf_size > 0)
        assert np.all((tree.leaf_along >= 0) & (tree.leaf_along <= 1))


@pytest.mark.parametrize("name", SPECIES)
def test_arbaro_species_generate_valid_tree(shared_ref: Path, name: str) -> None:
    """Every Arbaro species (Weber & Penn 1995 table 1 parameters) gives a valid skeleton.

    Checks section 4's stem structure: parent-before-child, positive segment lengths and
    radii, finite values, child bases on their parent segment within 1e-6 m.
    """
    tree = generate(_species(shared_ref, name), seed=7)
    assert_valid(tree)


@pytest.mark.parametrize("name", SPECIES)
def test_trunk_length_within_scale_bounds(shared_ref: Path, name: str) -> None:
    """Trunk length = (Scale +/- ScaleV)(0Length +/- 0LengthV), Weber & Penn 1995 sec. 4.

    ("stem length": length_trunk = (0Length +/- 0LengthV) * scale_tree.) The trunk's own chain
    (branch 0) is nCurveRes equal segments, so its summed length equals the drawn length up to
    float rounding; 1e-9 relative covers that.
    """
    params = _species(shared_ref, name)
    p = resolve_params(params)
    lo = (p["Scale"] - p["ScaleV"]) * (p["0Length"] - p["0LengthV"])
    hi = (p["Scale"] + p["ScaleV"]) * (p["0Length"] + p["0LengthV"])
    for seed in range(3):
        # The trunk is generated first, so max_levels=1 gives the same trunk, much faster.
        tree = generate(params, seed=seed, max_levels=1)
        trunk = tree.branch == 0
        length = np.linalg.norm(tree.tip[trunk] - tree.base[trunk], axis=1).sum()
        assert trunk.sum() == p["0CurveRes"]
        assert lo * (1 - 1e-9) <= length <= hi * (1 + 1e-9)


def test_same_seed_identical_other_seed_differs(shared_ref: Path) -> None:
    """Seeded determinism (Weber & Penn 1995 sec. 4 uses random variations "+/- nXxxV").

    All randomness comes from numpy.random.default_rng(seed), so arrays must be bit-identical.
    """
    params = _species(shared_ref, "quaking_aspen")
    a, b, c = generate(params, 3), generate(params, 3), generate(params, 4)
    for name in (
        "parent",
        "base",
        "tip",
        "radius_base",
        "radius_tip",
        "order",
        "branch",
        "along",
        "leaf_segment",
        "leaf_along",
        "leaf_position",
        "leaf_normal",
        "leaf_axis",
        "leaf_size",
    ):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.base.shape != c.base.shape or not np.array_equal(a.tip, c.tip)


def test_level1_branch_count_equals_1branches() -> None:
    """Without splits or pruning the trunk has exactly 1Branches children (sec. 4, "child
    stems": stems_max of the trunk's children is 1Branches)."""
    for n in (1, 7, 37, 50):
        tree = generate(_simple(**{"1Branches": n}), seed=n)
        assert_valid(tree)
        assert tree.stems_per_level().tolist() == [1, n]
        first = np.flatnonzero((tree.order == 1) & (tree.order[tree.parent] == 0))
        # Every level-1 stem grows from a trunk segment, one first segment per stem.
        assert len(first) == n and len(np.unique(tree.branch[first])) == n


def test_stems_per_level_counts() -> None:
    """Stem counts per level, Weber & Penn 1995 sec. 4 ("child stems").

    Level 2: stems = 2Branches * (0.2 + 0.8 * (L_child / L_parent) / 1Length). With shape 3
    (ShapeRatio = 1) and no length variation, L_child / L_parent = 1Length, so each level-1 stem
    has exactly 2Branches children. Level 3: 3Branches * (1 - 0.5 offset / L_parent) is in
    [0.5, 1] * 3Branches per level-2 stem; the count is error-diffused across stems, so the
    total is within one of the sum of the rounded values' bounds.
    """
    params = _simple(Levels=4, **{"1Branches": 6, "2Branches": 5, "3Branches": 4})
    tree = generate(params, seed=11)
    assert_valid(tree)
    counts = tree.stems_per_level().tolist()
    assert counts[:3] == [1, 6, 30]
    assert 0.5 * 4 * 30 - 1 <= counts[3] <= 4 * 30 + 1
    # One segment per nCurveRes per stem (no splits).
    segs = np.bincount(tree.order)
    assert segs.tolist() == [5, 6 * 4, 30 * 3, counts[3] * 2]


def test_max_levels_truncates() -> None:
    """max_levels limits the recursion depth (sec. 4, "Levels" = recursion levels)."""
    tree = generate(_simple(Levels=3, **{"2Branches": 4}), seed=1, max_levels=2)
    assert tree.stems_per_level().tolist() == [1, 12]
    with pytest.raises(TreewindInputError, match="max_levels"):
        generate(_simple(), seed=1, max_levels=0)


def test_leaf_count_simple_tree() -> None:
    """Leaves per last-level stem = Leaves * ShapeRatio(LeafDistrib, offset/L_parent)
    (Weber & Penn 1995 sec. 4, "leaves"); LeafDistrib 3 (cylindrical) gives ratio 1, so a
    12-branch tree with Leaves = 6 has 72 leaves. Negative Leaves (fan) puts |Leaves| leaves
    at each stem tip."""
    tree = generate(_simple(Leaves=6, LeafDistrib=3, LeafScale=0.1, LeafScaleX=0.5), seed=2)
    assert_valid(tree)
    assert tree.n_leaves == 12 * 6
    assert np.all(tree.order[tree.leaf_segment] == 1)
    np.testing.assert_allclose(tree.leaf_size, [[0.1, 0.05]] * 72)
    # Each level-1 stem carries exactly 6 leaves.
    assert np.all(np.bincount(tree.branch[tree.leaf_segment])[1:] == 6)

    fan = generate(_simple(Leaves=-5, LeafDistrib=3), seed=2)
    assert_valid(fan)
    assert fan.n_leaves == 12 * 5
    np.testing.assert_array_equal(fan.leaf_along, 1.0)
    # Fan leaves sit on the last segment of their stem: no continuation grows from it.
    last = fan.leaf_segment
    assert np.all(~np.isin(last, fan.parent[fan.along == 1.0]))


def test_leaf_count_shape_ratio_distribution() -> None:
    """LeafDistrib uses ShapeRatio (sec. 4, "leaves"): with LeafDistrib 4 (tapered cylinder,
    0.5 + 0.5 r) the total is the error-diffused sum of Leaves * (0.5 + 0.5 offset/L_parent)
    over the stems, i.e. within 1 of that sum."""
    params = _simple(Leaves=10, LeafDistrib=4, BaseSize=0.0)
    tree = generate(params, seed=5)
    L0 = np.linalg.norm(tree.tip - tree.base, axis=1)[tree.branch == 0].sum()
    # Offsets of the level-1 stems along the trunk: segment index * seglen + along * seglen.
    first = np.flatnonzero(np.r_[True, tree.branch[1:] != tree.branch[:-1]])
    first = first[tree.order[first] == 1]
    seg_len0 = L0 / 5
    offsets = (tree.parent[first] + tree.along[first]) * seg_len0
    expected = np.sum(10 * (0.5 + 0.5 * offsets / L0))
    assert abs(tree.n_leaves - expected) <= 1.0


def test_pruning_shortens_stems_into_envelope() -> None:
    """PruneRatio = 1 prunes level >= 1 stems to the envelope (sec. 4, "pruning"):
    inside = sqrt(x^2 + y^2)/Scale < PruneWidth * ShapeRatio(8, (Scale - z)/(Scale(1-BaseSize))).

    With Levels = 2 pruning consumes no random numbers, so the same seed gives the same stem
    directions and the pruned lengths can be compared one to one."""
    base = _simple(**{"1Length": 0.8, "1Branches": 20, "1DownAngle": 80.0})
    pruned_p = dict(base, PruneRatio=1.0, PruneWidth=0.25)
    free, pruned = generate(base, 9), generate(pruned_p, 9)
    assert_valid(pruned)

    def lengths(t):
        seg = np.linalg.norm(t.tip - t.base, axis=1)
        return np.bincount(t.branch, weights=seg)[1:]

    lf, lp = lengths(free), lengths(pruned)
    assert lf.shape == lp.shape
    assert np.all(lp <= lf * (1 + 1e-12))
    assert np.any(lp < 0.9 * lf)
    # Tips of pruned level-1 stems: inside the envelope, except stems at the 5 % floor.
    p = resolve_params(pruned_p)
    scale = p["Scale"]
    tips = pruned.tip[pruned.order == 1]
    ratio = (scale - tips[:, 2]) / (scale * (1 - p["BaseSize"]))
    inside = np.hypot(tips[:, 0], tips[:, 1]) / scale < 0.25 * shape_ratio(8, ratio, p)
    floor = np.repeat(lp <= 0.05 * lf * (1 + 1e-9), 4)
    assert np.all(inside | floor)


def test_shape_ratio_and_taper() -> None:
    """ShapeRatio table and taper/flare formulas of Weber & Penn 1995 sec. 4."""
    np.testing.assert_allclose(shape_ratio(0, [0.0, 1.0]), [0.2, 1.0])
    np.testing.assert_allclose(shape_ratio(1, 0.5), 1.0)
    np.testing.assert_allclose(shape_ratio(5, [0.7, 1.0]), [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(shape_ratio(7, 0.7), 1.0)
    env = dict(DEFAULTS)
    np.testing.assert_allclose(shape_ratio(8, [-0.1, 0.5, 1.1], env), [0.0, 1.0, 0.0])
    # Taper 0: cylinder; taper 1: cone to (floored) zero at the tip.
    z = np.linspace(0, 1, 5)
    np.testing.assert_allclose(stem_radius(z, 0.1, 2.0, 0.0, None), 0.1)
    r1 = stem_radius(z, 0.1, 2.0, 1.0, None)
    np.testing.assert_allclose(r1[:-1], 0.1 * (1 - z[:-1]), rtol=1e-12)
    assert 0 < r1[-1] < 1e-3
    # Periodic taper (2 < nTaper <= 3) never exceeds the stem radius and stays positive.
    r3 = stem_radius(np.linspace(0, 1, 101), 0.1, 2.0, 2.5, None)
    assert np.all((r3 > 0) & (r3 <= 0.1 + 1e-12))
    # Flare at the base: 1 + Flare * (100 - 1)/100.
    np.testing.assert_allclose(stem_radius(np.zeros(1), 0.1, 2.0, 0.0, 0.6), 0.1 * 1.594)


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("Levels", 5),
        ("Levels", 0),
        ("Scale", -1.0),
        ("1CurveRes", 0),
        ("2Taper", 3.5),
        ("Shape", 9),
        ("PruneRatio", 1.5),
        ("Leaves", 2.5),
        ("BaseSize", "big"),
    ],
)
def test_bad_parameter_raises_with_name(name: str, value) -> None:
    """Out-of-range values (table 1 ranges) raise TreewindInputError naming the parameter."""
    with pytest.raises(TreewindInputError, match=name):
        generate(_simple(**{name: value}), seed=0)


def test_unknown_parameter_name_raises() -> None:
    """Names outside Weber & Penn 1995 table 1 (Arbaro spelling) are rejected."""
    with pytest.raises(TreewindInputError, match="Bogus"):
        generate({"Bogus": 1.0}, seed=0)


def test_arbaro_reader_errors(tmp_path: Path) -> None:
    """Arbaro-file problems (table 1 names only) raise TreewindInputError naming the file."""
    good = "<arbaro><species name='x'><param name='Levels' value='2'/>{}</species></arbaro>"
    f = tmp_path / "t.xml"
    f.write_text(good.format(""))
    assert read_arbaro_params(f) == {"Levels": 2}
    f.write_text(good.format("<param name='5Branches' value='3'/>"))
    with pytest.raises(TreewindInputError, match="5Branches") as exc:
        read_arbaro_params(f)
    assert str(f) in str(exc.value)
    f.write_text(good.format("<param name='Ratio' value='abc'/>"))
    with pytest.raises(TreewindInputError, match="Ratio"):
        read_arbaro_params(f)
    # a long value or name is quoted by its excerpt, not whole (issue 35, item 6)
    for param in (
        f"<param name='Ratio' value='{'9' * 300_000}x'/>",
        f"<param name='{'Q' * 300_000}' value='1'/>",
    ):
        f.write_text(good.format(param))
        with pytest.raises(TreewindInputError, match="300,00. characters") as exc:
            read_arbaro_params(f)
        # the path, the excerpt (~90) and the file format's fixed advice (~210)
        assert len(str(exc.value)) - len(str(f)) < 500, str(exc.value)
    f.write_text("<arbaro><species><param name='Levels' value='2'></species>")
    with pytest.raises(TreewindInputError, match="malformed XML"):
        read_arbaro_params(f)
    with pytest.raises(TreewindInputError, match="does not exist"):
        read_arbaro_params(tmp_path / "missing.xml")


def test_arbaro_reader_types(shared_ref: Path) -> None:
    """Real Arbaro files: table 1 names, ints for integer literals, LeafShape kept as text."""
    p = _species(shared_ref, "weeping_willow")
    assert p["Levels"] == 4 and isinstance(p["Levels"], int)
    assert isinstance(p["Scale"], float)
    assert isinstance(p["LeafShape"], str)


def test_quaking_aspen_stem_counts(shared_ref: Path) -> None:
    """Quaking aspen (Weber & Penn 1995 table 1 column 1): one trunk, 1Branches main
    branches and the second level in the expected range. (Its generation time is
    measured by `make bench`, not tested.)"""
    params = _species(shared_ref, "quaking_aspen")
    tree = generate(params, 1)
    counts = tree.stems_per_level()
    assert counts[0] == 1 and counts[1] == 50
    assert 500 < counts[2] < 1500
    assert 5_000 < tree.n_leaves < 40_000


def test_base_splits_make_clones() -> None:
    """0BaseSplits clones at the end of the first trunk segment (Weber & Penn 1995 sec. 4,
    "splitting": clones share the parent segment's tip and continue the stem)."""
    tree = generate(_simple(Levels=1, **{"0BaseSplits": 2, "0SplitAngle": 20.0}), seed=3)
    assert_valid(tree)
    assert tree.stems_per_level().tolist() == [3]
    # 5 segments per trunk chain: 1 shared + 3 chains of 4.
    assert tree.n_segments == 1 + 3 * 4
    starts = np.flatnonzero(tree.parent == 0)
    assert len(starts) == 3
    np.testing.assert_array_equal(tree.along[starts], 1.0)
    assert len(np.unique(tree.branch[starts])) == 3
    # Clones diverge: split angle 20 degrees from the parent axis (exact, no variation).
    d = tree.tip[starts] - tree.base[starts]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d0 = tree.frame[0][:, 2]
    np.testing.assert_allclose(d @ d0, np.cos(np.radians(20.0)), atol=1e-9)


def test_special_parameter_variants_valid() -> None:
    """Negative nCurveV (helix), negative nRotate (alternating), negative nDownAngleV
    (position-dependent down angle), nCurveBack, periodic taper, segment splits, attraction,
    pruning and fan leaves all give valid trees (Weber & Penn 1995 sec. 4)."""
    params = _simple(
        Levels=3,
        Shape=8,
        PruneRatio=0.5,
        AttractionUp=-1.5,
        Leaves=-4,
        **{
            "0Taper": 2.6,
            "0SegSplits": 0.5,
            "0SplitAngle": 15.0,
            "1CurveV": -60.0,
            "1Rotate": -90.0,
            "1DownAngleV": -30.0,
            "1CurveBack": 40.0,
            "1Curve": -30.0,
            "1SegSplits": 0.3,
            "1SplitAngle": 25.0,
            "2Branches": 6,
            "2BranchDist": 0.0,
        },
    )
    for seed in range(3):
        tree = generate(params, seed)
        assert_valid(tree)
        assert tree.n_leaves > 0


@pytest.mark.parametrize(
    "overrides",
    [
        {},
        {"1CurveV": -40.0, "2SegSplits": 0.2, "0BaseSplits": 2},  # helix, splits
        {"2CurveV": -30.0, "1SegSplits": 0.5, "PruneRatio": 1.0},  # pruning
    ],
    ids=["aspen", "helix-and-splits", "pruned"],
)
def test_unsplit_stems_grow_the_bits_of_the_general_walk(monkeypatch, overrides) -> None:
    """A stem without splits grows in one kernel call (`unsplit_stem_frames`); a stem
    that splits walks its segments one `segment_frame` at a time, drawing the split
    angles between them. Both must give the same tree, bit for bit: the fast path is
    only a way of skipping the walk. Forcing every stem through the walk must change
    no array of the quaking aspen preset, nor of variants with a helix (negative
    nCurveV), splits and base splits, and pruning."""
    from treewind.trees import weberpenn
    from treewind.trees.load import read_preset

    preset = Path(__file__).resolve().parents[1] / "samples" / "trees" / "quaking_aspen.yaml"
    params = {**read_preset(preset), **overrides}
    fast = generate(params, seed=4, refine_flare=True)
    monkeypatch.setattr(weberpenn._Generator, "_never_splits", lambda self, level, res: False)
    walked = generate(params, seed=4, refine_flare=True)
    arrays = [k for k, v in vars(fast).items() if isinstance(v, np.ndarray)]
    assert len(arrays) >= 10
    for key in arrays:
        np.testing.assert_array_equal(getattr(fast, key), getattr(walked, key), err_msg=key)


def test_flare_refinement_follows_the_radius_profile() -> None:
    """Weber & Penn 1995, section 4 ("flare"): the trunk swells below z = 1/8 of its
    length. With refine_flare the first trunk segment is cut into pieces whose radii
    follow stem_radius exactly, children and leaves stay where they were, and the
    diameter at 1.3 m is the profile's to within the linear interpolation of a piece."""
    from treewind.trees.weberpenn import stem_radius

    params = {
        "Levels": 2,
        "Scale": 12.0,
        "ScaleV": 0.0,
        "Ratio": 0.02,
        "Flare": 0.8,
        "BaseSize": 0.05,
        "0CurveRes": 3,
        "1Branches": 20,
        "Leaves": 6,
        "0Taper": 1.0,
    }
    plain = generate(params, 4)
    fine = generate(params, 4, refine_flare=True)
    pieces = 6  # ceil(16 / 0CurveRes)
    assert len(fine.parent) == len(plain.parent) + pieces - 1
    assert (fine.parent < np.arange(len(fine.parent))).all()
    # every child base still lies on its (new) parent segment
    child = np.flatnonzero(fine.parent >= 0)
    p = fine.parent[child]
    on_parent = fine.base[p] + fine.along[child, None] * (fine.tip[p] - fine.base[p])
    np.testing.assert_allclose(fine.base[child], on_parent, atol=1e-9)
    np.testing.assert_allclose(
        np.sort(fine.leaf_position, axis=0), np.sort(plain.leaf_position, axis=0), atol=1e-12
    )
    length, radius = 12.0, 12.0 * 0.02
    z = np.arange(pieces + 1) / (pieces * 3)
    np.testing.assert_allclose(
        fine.radius_base[:pieces], stem_radius(z[:-1], radius, length, 1.0, 0.8), rtol=1e-12
    )
    # DBH: exact profile at z = 1.3 m / 12 m vs a chord over a 0.67 m piece (the profile
    # is convex there; the chord error is below 2 % of the radius)
    zb = np.array([1.3 / length])
    exact = stem_radius(zb, radius, length, 1.0, 0.8)[0]
    k = int(zb[0] * pieces * 3)
    t = zb[0] * pieces * 3 - k
    chord = fine.radius_base[k] + t * (fine.radius_tip[k] - fine.radius_base[k])
    assert chord == pytest.approx(exact, rel=0.02)
    coarse = plain.radius_base[0] + zb[0] * 3 * (plain.radius_tip[0] - plain.radius_base[0])
    assert abs(coarse - exact) > 0.1 * exact  # what the refinement mends
