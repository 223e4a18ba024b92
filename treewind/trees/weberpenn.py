"""Weber & Penn 1995 parametric trees ("Creation and Rendering of Realistic Trees", SIGGRAPH 95).

`generate(params, seed)` grows a tree skeleton (straight segments with a base and tip radius)
and its leaves from the parameters of table 1 of the paper (Arbaro spelling; names, defaults
and ranges in `treewind.trees.weberpenn_params`). References below are to section 4 of the
paper ("the model"), by the topic of the paragraph: tree shape / shape ratio, stem length, stem
radius and taper, flare, curvature, splitting (clones), child stems (branch count, placement,
down and rotate angles), vertical attraction, pruning, leaves. Angles in ``params`` are in
degrees (as in the paper and in Arbaro files) and are converted to radians internally; lengths
are metres.

Conventions of the generated skeleton
-------------------------------------
* World frame: z up, the trunk starts at the origin.
* Every stem (trunk, branch, or split clone) is a chain of straight segments; a stem of level
  ``n`` nominally has ``nCurveRes`` segments of equal length ``length / nCurveRes``.
* Each segment carries an orthonormal frame (columns x, y, z; z is the segment direction);
  curvature rotates the frame about its own x axis (paper: "rotated about the x-axis").
* Segments are stored parent-before-child: continuation and clone segments follow their parent
  segment; child stems are generated breadth-first after their parent stem is complete.

Approximations and omissions (documented deviations from the paper)
-------------------------------------------------------------------
* Lobes/LobeDepth only modulate the trunk cross-section around its axis in the paper; a
  segment radius here is the mean radius, so Lobes are validated but otherwise ignored.
* Negative nCurveV (helical stems) is approximated by a constant bend of |nCurveV|/nCurveRes per
  segment combined with a twist of 360/nCurveRes degrees about the segment axis, which traces a
  helix-like path; the paper's exact helix radius/pitch is not reproduced.
* Split angle: the paper subtracts the stem's current declination from nSplitAngle for the
  trunk and spreads clones around the world z axis; here every split (trunk or branch) tilts
  the continuation and its clones by nSplitAngle +/- nSplitAngleV away from the stem axis,
  spread evenly around it from a random start angle. Clone radii are not reduced.
* Pruning (PruneRatio > 0) uses the paper's envelope test on every segment end of a stem of
  level >= 1, but shortens the stem by scaling its whole length (the geometry of a stem is
  linear in its length) in steps of 5 % until all its points are inside the envelope, then
  blends ``length * (1 - PruneRatio) + pruned_length * PruneRatio``; the paper instead
  regrows the stem iteratively.
* Negative nRotate (alternating branches) gives successive children rotate angles
  ``previous + 180 +/- nRotateV`` (two opposite rows), so |nRotate| itself is unused.
* nBranchDist (Arbaro's extension, 0 = whorls, 1 = evenly spread): children are grouped into
  ``round(c*d + (1-d)*min(c, parentCurveRes))`` evenly spaced positions, whorl members spaced
  360/size degrees apart.
* AttractionUp (levels >= 2) bends each segment towards (AttractionUp > 0) or away from
  (AttractionUp < 0) world up by ``AttractionUp * declination / nCurveRes`` about
  ``direction x up``, clamped not to pass the vertical; this is the paper's
  ``curve_up = AttractionUp * declination * cos(orientation) / CurveRes`` applied as a
  rotation in the vertical plane containing the segment instead of about its local x axis.
* Leaves: count per stem ``Leaves * ShapeRatio(LeafDistrib, offset/parent_length)`` with
  error diffusion; leaf down/rotate angles use the parameters of level ``min(Levels, 3)``.
  Negative Leaves places |Leaves| leaves in a fan at the stem tip (spread over
  +/- that level's nDownAngle). LeafBend (bending leaves towards the light/up) is ignored: the
  leaf orientation is that of the down/rotate angles only. LeafShape is ignored (it only
  selects a mesh). The leaf centre sits ``LeafStemLen * length + length / 2`` along the leaf
  axis from its attachment point on the stem.
* Shape ratios are the paper's: conical is ``0.2 + 0.8 r`` (Arbaro uses ``r``), and the
  envelope (shape 8) below its peak is ``((1 - r) / PruneWidthPeak) ** PrunePowerLow``, which
  is 1 at the peak (Arbaro divides by ``1 - PruneWidthPeak`` there).
* 0Scale +/- 0ScaleV multiplies the trunk base radius (the paper's ``radius_trunk``).
* One trunk only (Arbaro's 0Branches, multiple trunks, is ignored), and ZScale is not used.
* Stems shorter than `MIN_STEM_LENGTH` are not generated; radii are floored at
  `MIN_RADIUS_FRACTION` of the stem's base radius so that all radii stay positive.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from treewind.errors import TreewindInputError, excerpt
from treewind.kernels import libm
from treewind.kernels.growth import (
    child_frames,
    leaf_directions,
    place_segments,
    segment_frame,
    split_frame,
    tapered_radii,
    unsplit_stem_frames,
)
from treewind.trees.leaves import MAX_TREE_LEAVES
from treewind.trees.weberpenn_params import (
    DEFAULTS,
    IGNORED_PARAMS,
    LEVEL_PARAMS,
    MODEL_PARAMS,
    RANGES,
    STRING_PARAMS,
)

#: Stems shorter than this (metres) are not generated (e.g. ShapeRatio 0 at an envelope end).
MIN_STEM_LENGTH = 1e-4
#: Radii are floored at this fraction of the stem's base radius (taper 1 reaches 0 at the tip).
MIN_RADIUS_FRACTION = 1e-3
#: Length factors tried by pruning, largest first (5 % steps down to 5 %).
_PRUNE_FACTORS = np.linspace(0.95, 0.05, 19)
#: Scale +/- ScaleV, 0Scale +/- 0ScaleV and 0Length +/- 0LengthV are kept at least this
#: fraction of the nominal value (Arbaro files may have ScaleV == Scale, e.g. ca_black_oak).
MIN_VARIED_FRACTION = 0.05

# --- the budget of one tree, checked on the parameters before growing (`check_size`) ----
#: Most stems (trunk, branches, twigs; split clones are segments of their stem) of one
#: tree: the growth walks stem by stem in Python, ~0.15 ms a stem on a 2-core machine, so
#: 250,000 stems take ~40 s. The bundled weeping willow is estimated at ~91,000.
MAX_TREE_STEMS = 250_000
#: Most segments of one tree: each costs ~2 kB in a run (`treewind.plan`), so a million
#: is ~2 GB. The bundled weeping willow is estimated at ~156,000 (it grows ~65,000).
MAX_TREE_SEGMENTS = 1_000_000


@dataclass
class WeberPennTree:
    """A generated tree: segments (straight cylinder frusta) and leaves, as numpy arrays.

    Segments, ``m`` of them, parent-before-child (``parent[i] < i``):

    - ``parent``: (m,) int32, parent segment index, -1 for the trunk's first segment.
    - ``base``, ``tip``: (m, 3) float64, metres, world start / end point (z up).
    - ``radius_base``, ``radius_tip``: (m,) float64, metres, radius at start / end.
    - ``order``: (m,) int32, branch level (trunk 0).
    - ``branch``: (m,) int32, id of the stem (trunk, branch or split clone), from 0.
    - ``along``: (m,) float64, fraction 0..1 along the parent segment where the base sits
      (1.0 for stem continuations and split clones, 0.0 for the root).
    - ``frame``: (m, 3, 3) float64, orthonormal segment frame, columns x, y, z (z = direction).

    Leaves, ``l`` of them:

    - ``leaf_segment``: (l,) int32, segment the leaf is attached to.
    - ``leaf_along``: (l,) float64, fraction 0..1 along that segment of the attachment point.
    - ``leaf_position``: (l, 3) float64, metres, world position of the leaf centre.
    - ``leaf_normal``: (l, 3) float64, unit normal of the leaf blade.
    - ``leaf_axis``: (l, 3) float64, unit direction from leaf base to leaf tip.
    - ``leaf_size``: (l, 2) float64, metres, (length, width).
    """

    parent: np.ndarray
    base: np.ndarray
    tip: np.ndarray
    radius_base: np.ndarray
    radius_tip: np.ndarray
    order: np.ndarray
    branch: np.ndarray
    along: np.ndarray
    frame: np.ndarray
    leaf_segment: np.ndarray
    leaf_along: np.ndarray
    leaf_position: np.ndarray
    leaf_normal: np.ndarray
    leaf_axis: np.ndarray
    leaf_size: np.ndarray
    params: dict = field(default_factory=dict)
    seed: int = 0

    @property
    def n_segments(self) -> int:
        return int(self.parent.shape[0])

    @property
    def n_leaves(self) -> int:
        return int(self.leaf_segment.shape[0])

    def stems_per_level(self) -> np.ndarray:
        """(n_levels,) int64: number of stems (branch ids, clones included) per level."""
        if self.n_segments == 0:
            return np.zeros(0, dtype=np.int64)
        _, first = np.unique(self.branch, return_index=True)
        return np.bincount(self.order[first]).astype(np.int64)


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------


def _range_text(lo: float, hi: float, integer: bool, lo_inc: bool, hi_inc: bool) -> str:
    kind = "an integer" if integer else "a number"
    if lo == -math.inf and hi == math.inf:
        return f"{kind} (finite)"
    if hi == math.inf:
        return f"{kind} {'>=' if lo_inc else '>'} {lo:g}"
    return f"{kind} in {'[' if lo_inc else '('}{lo:g}, {hi:g}{']' if hi_inc else ')'}"


def resolve_params(params: dict) -> dict[str, float | int | str]:
    """Merge ``params`` over `DEFAULTS` and validate every value (table 1 of the paper).

    Raises `TreewindInputError` naming the parameter and its allowed range for an unknown
    name, a non-numeric value, or a value outside the model's range.
    """
    out: dict[str, float | int | str] = dict(DEFAULTS)
    for name, value in params.items():
        if name in IGNORED_PARAMS:
            continue
        if name not in MODEL_PARAMS:
            raise TreewindInputError(
                f"Unknown Weber & Penn tree parameter {excerpt(name)}. Known parameters are the "
                "general ones (e.g. 'Shape', 'Levels', 'Scale') and per-level ones '0'..'3' "
                f"followed by one of {', '.join(LEVEL_PARAMS)}."
            )
        out[name] = value
    for name, (lo, hi, integer, lo_inc, hi_inc) in RANGES.items():
        value = out[name]
        allowed = _range_text(lo, hi, integer, lo_inc, hi_inc)
        bad = isinstance(value, bool) or not isinstance(value, int | float | np.integer)
        if not bad:
            v = float(value)
            bad = (
                not math.isfinite(v)
                or (integer and v != round(v))
                or v < lo
                or v > hi
                or (v == lo and not lo_inc)
                or (v == hi and not hi_inc)
            )
        if bad:
            raise TreewindInputError(
                f"Weber & Penn tree parameter {name!r} is {excerpt(value)}; it must be {allowed}."
            )
        out[name] = int(round(float(value))) if integer else float(value)
    for name in STRING_PARAMS:
        out[name] = str(out[name])
    for vname, name in (("ScaleV", "Scale"), ("0ScaleV", "0Scale"), ("0LengthV", "0Length")):
        if out[vname] > out[name]:
            raise TreewindInputError(
                f"Weber & Penn tree parameter {vname!r} is {out[vname]!r}; it must be at most "
                f"{name!r} ({out[name]!r}) so that the varied value stays non-negative."
            )
    if out["0Length"] <= 0:
        raise TreewindInputError(
            f"Weber & Penn tree parameter '0Length' is {out['0Length']!r}; it must be > 0."
        )
    return out


class SizeEstimate(NamedTuple):
    """Upper estimates of a tree's size from its parameters alone (`estimate_size`):
    floats, as a hostile parameter set may exceed any integer (inf)."""

    stems: float  #: trunk, branches and twigs (a stem's split clones not counted)
    segments: float  #: every segment, clones and the refined flare included
    leaves: float
    stems_per_level: tuple[float, ...]  #: stems of levels 0, 1, ...


def _most_children(p: dict, level: int) -> float:
    """The most child stems of `level` one parent stem gets (`_Generator.children`):
    1Branches on the trunk; 2Branches * (0.2 + 0.8 (L / L_parent) / 1Length), L at most
    (1Length + 1LengthV) L_parent (the shape ratio is at most 1); nBranches deeper."""
    if level == 1:
        return float(p["1Branches"])
    if level == 2:
        length = p["1Length"]
        if length <= 0:
            return 0.0
        return p["2Branches"] * (0.2 + 0.8 * (length + p["1LengthV"]) / length)
    return float(p[f"{min(level, 3)}Branches"])


def _most_segments_per_stem(p: dict, level: int) -> float:
    """Segments of one stem of `level` with its clones (`_Generator._shape_points`): at
    segment k every segment splits into 1 + nSegSplits (1 + 0BaseSplits at the trunk's
    first), so the count grows geometrically; +1 a step for the error diffusion."""
    res, splits = int(p[f"{min(level, 3)}CurveRes"]), p[f"{min(level, 3)}SegSplits"]
    count = total = 1.0
    for k in range(1, res):
        n_split = p["0BaseSplits"] if level == 0 and k == 1 and p["0BaseSplits"] > 0 else splits
        if n_split > 0:
            count = count * (1.0 + n_split) + 1.0
        total += count
    return total


def estimate_size(p: dict, n_levels: int) -> SizeEstimate:
    """Stems, segments and leaves a tree of resolved parameters `p` grows at most, without
    growing it (section 4, "child stems", "splitting", "leaves"): level by level, the
    stems of a level are those of the one above times the most children each gets (+1:
    the counts are error-diffused), each stem with its segments and clones; leaves are
    |Leaves| per last-level stem. The bundled species grow a third to four fifths of the
    estimated segments (pruning, short stems and the shape ratio lower the counts; they
    never raise them)."""
    per_level, stems, segments = [], 0.0, 16.0  # 16: the refined flare's pieces at most
    level_stems = 1.0
    for level in range(n_levels):
        if level > 0:
            level_stems = level_stems * _most_children(p, level) + 1.0
        per_level.append(level_stems)
        stems += level_stems
        segments += level_stems * _most_segments_per_stem(p, level)
    leaves = 0.0
    if n_levels == p["Levels"] and p["Leaves"] != 0:
        leaves = level_stems * abs(p["Leaves"]) + 1.0
    return SizeEstimate(stems, segments, leaves, tuple(per_level))


def count_text(x: float) -> str:
    """A count for a message: 1,234,567 up to 1e15, then 3.2e+21 (or 'over 1e308')."""
    if not math.isfinite(x):
        return "over 1e308"
    return f"{x:,.0f}" if x < 1e15 else f"{x:.2g}"


def check_size(p: dict, n_levels: int) -> SizeEstimate:
    """`estimate_size`, refused with TreewindInputError when above the tree's budget
    (`MAX_TREE_STEMS`, `MAX_TREE_SEGMENTS`, `leaves.MAX_TREE_LEAVES`): the message gives
    the estimate, the limits and the parameters that multiply the counts."""
    size = estimate_size(p, n_levels)
    over = [
        f"{count_text(value)} {what} (at most {limit:,})"
        for value, what, limit in (
            (size.stems, "stems", MAX_TREE_STEMS),
            (size.segments, "segments", MAX_TREE_SEGMENTS),
            (size.leaves, "leaves", MAX_TREE_LEAVES),
        )
        if value > limit
    ]
    if over:
        levels = ", ".join(count_text(n) for n in size.stems_per_level)
        raise TreewindInputError(
            f"these Weber & Penn tree parameters would grow about {' and '.join(over)};"
            f" stems per level {levels}. The counts multiply: stems by nBranches level"
            " after level, segments by nCurveRes and (1 + nSegSplits) per segment, leaves"
            " by Leaves per last-level stem; lower them (or Levels)."
        )
    return size


# --------------------------------------------------------------------------------------------
# Shape ratio, taper, flare (section 4: "tree shape", "stem radius", "flare")
# --------------------------------------------------------------------------------------------


def shape_ratio(shape: int, ratio, p: dict | None = None):
    """ShapeRatio(shape, ratio) of section 4 ("tree shape"), vectorised over ``ratio``.

    ``ratio`` (float or array, dimensionless) is 0 at the top of the crown and 1 at its base
    for the trunk's children. Shapes: 0 conical, 1 spherical, 2 hemispherical, 3 cylindrical,
    4 tapered cylindrical, 5 flame, 6 inverse conical, 7 tend flame, 8 envelope (uses
    PruneWidthPeak, PrunePowerLow, PrunePowerHigh from ``p``; 0 outside 0..1).
    """
    if isinstance(ratio, float | int) and shape != 8:
        return _shape_ratio_scalar(shape, float(ratio))
    r = np.asarray(ratio, dtype=np.float64)
    if shape == 0:
        out = 0.2 + 0.8 * r
    elif shape == 1:
        out = 0.2 + 0.8 * libm.sin(np.pi * r)
    elif shape == 2:
        out = 0.2 + 0.8 * libm.sin(0.5 * np.pi * r)
    elif shape == 3:
        out = np.ones_like(r)
    elif shape == 4:
        out = 0.5 + 0.5 * r
    elif shape == 5:
        out = np.where(r <= 0.7, r / 0.7, (1.0 - r) / 0.3)
    elif shape == 6:
        out = 1.0 - 0.8 * r
    elif shape == 7:
        out = np.where(r <= 0.7, 0.5 + 0.5 * r / 0.7, 0.5 + 0.5 * (1.0 - r) / 0.3)
    elif shape == 8:
        if p is None:
            raise ValueError("shape 8 (envelope) needs the Prune* parameters")
        peak = float(p["PruneWidthPeak"])
        lo_pow, hi_pow = float(p["PrunePowerLow"]), float(p["PrunePowerHigh"])
        rc = np.clip(r, 0.0, 1.0)
        upper = libm.power(rc / max(1.0 - peak, 1e-12), hi_pow)
        lower = libm.power((1.0 - rc) / max(peak, 1e-12), lo_pow)
        out = np.where(rc < 1.0 - peak, upper, lower)
        out = np.where((r < 0.0) | (r > 1.0), 0.0, out)
    else:
        raise ValueError(f"shape {shape} not in 0..8")
    out = np.maximum(out, 0.0)
    return float(out) if np.ndim(out) == 0 else out


def _shape_ratio_scalar(shape: int, r: float) -> float:
    """Scalar fast path of `shape_ratio` for shapes 0..7 (same formulas)."""
    if shape == 0:
        v = 0.2 + 0.8 * r
    elif shape == 1:
        v = 0.2 + 0.8 * math.sin(math.pi * r)
    elif shape == 2:
        v = 0.2 + 0.8 * math.sin(0.5 * math.pi * r)
    elif shape == 3:
        v = 1.0
    elif shape == 4:
        v = 0.5 + 0.5 * r
    elif shape == 5:
        v = r / 0.7 if r <= 0.7 else (1.0 - r) / 0.3
    elif shape == 6:
        v = 1.0 - 0.8 * r
    elif shape == 7:
        v = 0.5 + 0.5 * r / 0.7 if r <= 0.7 else 0.5 + 0.5 * (1.0 - r) / 0.3
    else:
        raise ValueError(f"shape {shape} not in 0..8")
    return max(v, 0.0)


def stem_radius(z: np.ndarray, radius: float, length: float, taper: float, flare: float | None):
    """Radius (metres) along a stem, section 4 ("stem radius"/taper and "flare").

    ``z``: (k,) float64, fraction 0..1 along the stem. ``taper`` = nTaper in 0..3: 0..1 linear
    taper to ``radius * (1 - taper)``; 1..2 taper to a spherical end; 2..3 periodic taper
    (bulges every ``2 * radius`` of length, depth ``taper - 2``). ``flare`` (trunk only) adds
    ``Flare * (100**y - 1) / 100`` with ``y = max(0, 1 - 8 z)``. Returns (k,) float64 metres,
    floored at ``MIN_RADIUS_FRACTION * radius``.
    """
    z = np.asarray(z, dtype=np.float64)
    r = np.empty(z.size)
    tapered_radii(np.ascontiguousarray(z).reshape(-1), radius, length, taper, r)
    r = r.reshape(z.shape)
    if flare is not None:
        y = np.maximum(0.0, 1.0 - 8.0 * z)
        r = r * (flare * (libm.power(100.0, y) - 1.0) / 100.0 + 1.0)
    return np.maximum(r, MIN_RADIUS_FRACTION * radius)


# --------------------------------------------------------------------------------------------
# Rotation helpers
# --------------------------------------------------------------------------------------------


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# --------------------------------------------------------------------------------------------
# Generator
# --------------------------------------------------------------------------------------------


@dataclass
class _Stem:
    level: int
    frame: np.ndarray  # (3, 3) start frame
    pos: np.ndarray  # (3,) metres, start point
    length: float  # metres
    radius: float  # metres, base radius
    parent_seg: int
    along: float
    offset: float  # metres along the parent stem
    parent_length: float  # metres
    first: int = 0  # global index of the stem's first segment
    seglen: float = 0.0  # metres
    seg_base: np.ndarray | None = None  # (s, 3) metres
    seg_tip: np.ndarray | None = None  # (s, 3) metres
    seg_rb: np.ndarray | None = None  # (s,) metres
    seg_rt: np.ndarray | None = None  # (s,) metres
    seg_frame: np.ndarray | None = None  # (s, 3, 3)
    seg_table: np.ndarray | None = None  # (res, max clones) local ids, padded
    seg_count: np.ndarray | None = None  # (res,) number of segments with index k


class _Generator:
    def __init__(self, p: dict, seed: int, n_levels: int):
        self.p = p
        # {"Length": 1Length, ...} for levels 0..3 (the generator asks ~7 a stem)
        self._per_level = [
            {name[1:]: value for name, value in p.items() if name[:1] == str(level)}
            for level in range(4)
        ]
        self.rng = np.random.default_rng(seed)
        self.n_levels = n_levels
        self.refine_flare = False
        self.refine_trunk = False
        self.split_err = [0.0] * 4
        self.branch_err = [0.0] * 5
        self.leaf_err = 0.0
        self.n_branch = 0
        # segment blocks, one per stem (concatenated at the end)
        self.n_seg = 0
        self.blocks: list[tuple[np.ndarray, ...]] = []
        # leaf lists (per stem arrays)
        self.leaf_seg: list[np.ndarray] = []
        self.leaf_along: list[np.ndarray] = []
        self.leaf_rot: list[np.ndarray] = []
        self.leaf_down: list[np.ndarray] = []
        # unsplit last-level stems whose leaves are placed in one vectorised pass:
        # (first segment, leaf count, stem length m, segment length m, nCurveRes)
        self.leaf_batch: list[tuple[int, int, float, float, int]] = []

    def lp(self, level: int, key: str) -> float:
        """Parameter nKey of a level (levels past 3 take level 3's), e.g. lp(1, "Length")
        is 1Length."""
        return self._per_level[min(level, 3)][key]

    def var(self, v: float) -> float:
        """A uniform random variation in [-v, v] (the paper's "+/- nXxxV")."""
        return float(self.rng.uniform(-1.0, 1.0)) * v

    def varied(self, value: float, v: float) -> float:
        """``value +/- v``, kept >= `MIN_VARIED_FRACTION * value` (for ScaleV == Scale etc.)."""
        return max(value + self.var(v), MIN_VARIED_FRACTION * value)

    # ---------------------------------------------------------------------------------------
    def run(self) -> None:
        """Trunk (section 4, "stem length"/"stem radius"), then child stems breadth-first."""
        p = self.p
        self.scale_tree = self.varied(p["Scale"], p["ScaleV"])
        length = self.varied(p["0Length"], p["0LengthV"]) * self.scale_tree
        radius = length * p["Ratio"] * self.varied(p["0Scale"], p["0ScaleV"])
        frame = _rot_z(float(self.rng.uniform(0.0, 2.0 * math.pi)))
        trunk = _Stem(0, frame, np.zeros(3), length, radius, -1, 0.0, 0.0, length)
        self.trunk_length = length
        self.trunk = trunk
        queue: deque[_Stem] = deque([trunk])
        while queue:
            stem = queue.popleft()
            self.grow(stem)
            if stem.level + 1 < self.n_levels:
                queue.extend(self.children(stem))
            elif self.n_levels == p["Levels"] and p["Leaves"] != 0:
                self.leaves(stem)
        self._batched_leaves()

    # ---------------------------------------------------------------------------------------
    def _curve_angles(self, level: int, res: int) -> np.ndarray:
        """Per-segment bend about local x (radians), section 4 ("curvature")."""
        curve, back, cv = (
            self.lp(level, "Curve"),
            self.lp(level, "CurveBack"),
            self.lp(level, "CurveV"),
        )
        if back == 0.0:
            a = curve / res  # the same for every segment
        else:
            half = max(res / 2.0, 0.5)
            a = np.where(np.arange(res) < res / 2.0, curve / half, back / half)
        if cv >= 0:
            a = a + self.rng.uniform(-1.0, 1.0, res) * cv / res
        else:
            a = a + np.full(res, abs(cv) / res)  # helix approximation (module docstring)
        return np.radians(a)

    def _shape_points(self, stem: _Stem):
        """Grow the stem topology in unit-segment-length coordinates.

        Returns a list of segments ``(k, parent_local, frame, u_base, branch_id, is_clone)``
        where ``u_base`` (3,) is the base offset from the stem start in units of the segment
        length (geometry is linear in the stem length; used by pruning). Implements section 4
        "curvature", "splitting" (clones, with Floyd-Steinberg error diffusion of nSegSplits and
        0BaseSplits on the trunk's first segment) and "vertical attraction".
        """
        p, lvl = self.p, stem.level
        res = int(self.lp(lvl, "CurveRes"))
        seg_splits = self.lp(lvl, "SegSplits")
        twist, attract = self._turns(lvl, res)
        bends = self._curve_angles(lvl, res)
        out = []
        stack = [(0, -1, stem.frame, np.zeros(3), self._new_branch(), False, bends)]
        while stack:
            k, par, frame, u, bid, clone, bends = stack.pop()
            frame = segment_frame(frame, twist, float(bends[k]), attract, res)
            me = len(out)
            out.append((k, par, frame, u, bid, clone))
            if k + 1 >= res:
                continue
            u_tip = u + frame[:, 2]
            if lvl == 0 and k == 0 and p["0BaseSplits"] > 0:
                n_split = int(p["0BaseSplits"])
            else:
                v = seg_splits + self.split_err[lvl]
                n_split = int(math.floor(v + 0.5))
                self.split_err[lvl] = v - n_split
            if n_split <= 0:
                stack.append((k + 1, me, frame, u_tip, bid, False, bends))
                continue
            spread0 = float(self.rng.uniform(0.0, 2.0 * math.pi))
            items = []
            for j in range(n_split + 1):
                split_v = self.var(self.lp(lvl, "SplitAngleV"))
                ang = math.radians(self.lp(lvl, "SplitAngle") + split_v)
                phi = spread0 + 2.0 * math.pi * j / (n_split + 1)
                f = split_frame(frame, phi, ang)
                if j == 0:
                    items.append((k + 1, me, f, u_tip, bid, False, bends))
                else:
                    items.append(
                        (
                            k + 1,
                            me,
                            f,
                            u_tip,
                            self._new_branch(),
                            True,
                            self._curve_angles(lvl, res),
                        )
                    )
            stack.extend(reversed(items))
        return out

    def _turns(self, level: int, res: int) -> tuple[float, float]:
        """(twist, attraction) of a level's segments for `kernels.growth`: the helix
        twist 2 pi / res of a negative nCurveV (else 0) and AttractionUp from level 2."""
        twist = 2.0 * math.pi / res if self.lp(level, "CurveV") < 0 else 0.0
        return twist, (self.p["AttractionUp"] if level >= 2 else 0.0)

    def _never_splits(self, level: int, res: int) -> bool:
        """Whether the stem about to grow has no split (no clone) at any segment.

        If so, the split error of its level is advanced as `_shape_points` would advance
        it (segments 0..res-2, Floyd-Steinberg diffusion of nSegSplits) and True is
        returned; otherwise the error is left as it was for `_shape_points` to walk.
        """
        if level == 0 and self.p["0BaseSplits"] > 0:
            return False
        seg_splits = self.lp(level, "SegSplits")
        err = self.split_err[level]
        for _ in range(res - 1):
            v = seg_splits + err
            n_split = int(math.floor(v + 0.5))
            if n_split > 0:
                return False
            err = v - n_split
        self.split_err[level] = err
        return True

    def _new_branch(self) -> int:
        self.n_branch += 1
        return self.n_branch - 1

    def _inside_envelope(self, pts: np.ndarray) -> np.ndarray:
        """Envelope test of section 4 ("pruning"): (n, 3) points -> (n,) bool."""
        p, s = self.p, self.scale_tree
        r = np.hypot(pts[..., 0], pts[..., 1])
        ratio = (s - pts[..., 2]) / (s * (1.0 - p["BaseSize"]))
        return r / s < p["PruneWidth"] * shape_ratio(8, ratio, p)

    def grow(self, stem: _Stem) -> None:
        """Create the segments of one stem (and its clones), with pruning for level >= 1."""
        p, lvl = self.p, stem.level
        res = int(self.lp(lvl, "CurveRes"))
        if self._never_splits(lvl, res):
            bends = self._curve_angles(lvl, res)
            bid = self._new_branch()
            frames, u = np.empty((res, 3, 3)), np.empty((res, 3))
            unsplit_stem_frames(stem.frame, bends, *self._turns(lvl, res), frames, u)
            ks = np.arange(res)
            pars = ks - 1
            bids = np.full(res, bid, dtype=np.int32)
        else:
            segs = self._shape_points(stem)
            n = len(segs)
            ks = np.fromiter((sg[0] for sg in segs), dtype=np.int64, count=n)
            pars = np.fromiter((sg[1] for sg in segs), dtype=np.int64, count=n)
            frames = np.array([sg[2] for sg in segs])  # (n, 3, 3)
            u = np.array([sg[3] for sg in segs])  # (n, 3)
            bids = np.fromiter((sg[4] for sg in segs), dtype=np.int32, count=n)
        length = stem.length
        if lvl >= 1 and p["PruneRatio"] > 0.0:
            u_tips = u + frames[:, :, 2]  # (s, 3)
            if not np.all(self._inside_envelope(stem.pos + (length / res) * u_tips)):
                # Shorten in 5 % steps (`_PRUNE_FACTORS`) until every segment end is inside.
                pts = stem.pos + (_PRUNE_FACTORS[:, None, None] * (length / res)) * u_tips[None]
                ok = np.all(self._inside_envelope(pts), axis=1)
                f = _PRUNE_FACTORS[np.argmax(ok)] if ok.any() else _PRUNE_FACTORS[-1]
                length = length * (1.0 - p["PruneRatio"]) + length * f * p["PruneRatio"]
                stem.length = length
        seglen = length / res
        z = np.arange(res + 1) / res
        radii = stem_radius(
            z, stem.radius, length, self.lp(lvl, "Taper"), p["Flare"] if lvl == 0 else None
        )
        n = len(ks)
        start = self.n_seg
        base, tip = np.empty((n, 3)), np.empty((n, 3))
        parent, along = np.empty(n, dtype=np.int32), np.empty(n)
        place_segments(
            stem.pos, u, frames, pars, seglen, stem.parent_seg, stem.along, start,
            base, tip, parent, along,
        )  # fmt: skip
        rb, rt = radii[ks], radii[ks + 1]
        self.blocks.append(
            (parent, base, tip, rb, rt, np.full(n, lvl, np.int32), bids, along, frames)
        )
        self.n_seg += n
        stem.first, stem.seglen = start, seglen
        stem.seg_base, stem.seg_tip, stem.seg_rb, stem.seg_rt = base, tip, rb, rt
        stem.seg_frame = frames
        if n == res:  # no splits: segment k is local segment k
            table, count = np.arange(res)[:, None], np.ones(res, dtype=np.int64)
        else:
            count = np.bincount(ks, minlength=res)
            table = np.zeros((res, int(count.max())), dtype=np.int64)
            fill = np.zeros(res, dtype=np.int64)
            for i, k in enumerate(ks):
                table[k, fill[k]] = i
                fill[k] += 1
        stem.seg_table, stem.seg_count = table, count

    # ---------------------------------------------------------------------------------------
    def _count(self, value: float, level: int) -> int:
        v = value + self.branch_err[level]
        n = max(int(math.floor(v + 0.5)), 0)
        self.branch_err[level] = v - n
        return n

    def _pick_segments(self, stem: _Stem, offsets: np.ndarray):
        """Map stem offsets (metres) to (local segment id, fraction along it).

        Where the stem has split (several segments share index k), successive offsets are
        assigned to them round robin.
        """
        res = stem.seg_count.shape[0]
        t = offsets / stem.seglen
        k = np.clip(np.floor(t).astype(np.int64), 0, res - 1)
        frac = np.clip(t - k, 0.0, 1.0)
        i = np.arange(len(offsets))
        seg = stem.seg_table[k, i % stem.seg_count[k]]
        return seg, frac

    def _rotations(self, level: int, n: int) -> np.ndarray:
        """Rotate angles (radians) of n successive children, section 4 ("child stems")."""
        rot, rot_v = self.lp(level, "Rotate"), self.lp(level, "RotateV")
        steps = (180.0 if rot < 0 else rot) + self.rng.uniform(-1.0, 1.0, n) * rot_v
        start = float(self.rng.uniform(0.0, 360.0))
        return np.radians(start + np.cumsum(steps) - steps[0] if n else steps)

    def _down_angles(self, level: int, ratio: np.ndarray) -> np.ndarray:
        """Down angles (radians); negative nDownAngleV varies with position (section 4)."""
        da, dav = self.lp(level, "DownAngle"), self.lp(level, "DownAngleV")
        if dav >= 0:
            d = da + self.rng.uniform(-1.0, 1.0, len(ratio)) * dav
        else:
            d = da + dav * (1.0 - 2.0 * shape_ratio(0, ratio))
        return np.radians(d)

    def children(self, stem: _Stem) -> list[_Stem]:
        """Child stems of ``stem``: count, placement, length, radius, orientation.

        Section 4 ("child stems", "stem length", "stem radius"):
        count = 1Branches for the trunk's children, nBranches * (0.2 + 0.8 * (L/L_parent) /
        (n-1)Length) for children of level-1 stems, nBranches * (1 - 0.5 * offset/L_parent)
        deeper; lengths L_trunk * (nLength +/- nLengthV) * ShapeRatio(Shape, (L - off)/(L - base))
        for level 1 and (nLength +/- nLengthV) * (L_parent - 0.6 * off) deeper; radius
        r_parent * (L_child/L_parent)^RatioPower capped at the parent's radius there.
        """
        p, lvl = self.p, stem.level
        cl = lvl + 1
        L = stem.length
        if lvl == 0:
            want = p["1Branches"]
        elif lvl == 1:
            lmax = self.lp(1, "Length")
            want = (
                0.0
                if lmax <= 0
                else p[f"{cl}Branches"] * (0.2 + 0.8 * (L / stem.parent_length) / lmax)
            )
        else:
            want = self.lp(cl, "Branches") * (1.0 - 0.5 * stem.offset / stem.parent_length)
        n = self._count(want, cl)
        if n == 0:
            return []
        base_len = p["BaseSize"] * L if lvl == 0 else 0.0
        bd = self.lp(cl, "BranchDist")
        res_parent = stem.seg_count.shape[0]
        if bd >= 1.0:
            n_pos = n
        else:
            n_pos = int(round(n * bd + (1.0 - bd) * min(n, res_parent)))
        n_pos = max(1, min(n, n_pos))
        pos_idx = (np.arange(n) * n_pos) // n  # (n,) position of each child
        whorl_size = np.bincount(pos_idx, minlength=n_pos)
        member = np.arange(n) - np.searchsorted(pos_idx, pos_idx)
        offsets_pos = base_len + (L - base_len) * (np.arange(n_pos) + 0.5) / n_pos
        offsets = offsets_pos[pos_idx]
        rot = self._rotations(cl, n_pos)[pos_idx] + 2.0 * np.pi * member / whorl_size[pos_idx]
        span = max(L - base_len, 1e-12)
        ratio = (L - offsets) / span
        down = self._down_angles(cl, ratio)
        lv = self.rng.uniform(-1.0, 1.0, n) * self.lp(cl, "LengthV")
        lmax = self.lp(cl, "Length") + lv
        if lvl == 0:
            lengths = L * lmax * shape_ratio(int(p["Shape"]), ratio, p)
        else:
            lengths = lmax * (L - 0.6 * offsets)
        seg, frac = self._pick_segments(stem, offsets)
        sb, st = stem.seg_base[seg], stem.seg_tip[seg]
        bases = sb + frac[:, None] * (st - sb)  # (n, 3) metres
        r_here = stem.seg_rb[seg] + frac * (stem.seg_rt[seg] - stem.seg_rb[seg])
        radii = np.minimum(
            stem.radius * libm.power(np.maximum(lengths, 0.0) / L, p["RatioPower"]), r_here
        )
        # Child frame = parent segment frame @ Rz(rotate) @ Rx(down).
        frames = np.empty((n, 3, 3))
        child_frames(
            np.ascontiguousarray(stem.seg_frame[seg]),
            np.ascontiguousarray(rot, dtype=np.float64),
            np.ascontiguousarray(down, dtype=np.float64),
            frames,
        )
        gseg = seg + stem.first
        out = []
        for i in np.flatnonzero(lengths >= MIN_STEM_LENGTH):
            out.append(
                _Stem(
                    cl,
                    frames[i],
                    bases[i],
                    float(lengths[i]),
                    float(radii[i]),
                    int(gseg[i]),
                    float(frac[i]),
                    float(offsets[i]),
                    L,
                )
            )
        return out

    # ---------------------------------------------------------------------------------------
    def leaves(self, stem: _Stem) -> None:
        """Leaf attachment points and angles on a last-level stem, section 4 ("leaves")."""
        p = self.p
        ll = min(int(p["Levels"]), 3)
        L = stem.length
        n_leaves = int(p["Leaves"])
        if n_leaves > 0:
            ratio = 1.0 if stem.level == 0 else stem.offset / stem.parent_length
            v = n_leaves * shape_ratio(int(p["LeafDistrib"]), ratio, p) + self.leaf_err
            n = max(int(math.floor(v + 0.5)), 0)
            self.leaf_err = v - n
            if n == 0:
                return
            if stem.seg_table.shape[1] == 1:  # no splits: placed by `_batched_leaves`
                self.leaf_batch.append((stem.first, n, L, stem.seglen, stem.seg_count.shape[0]))
                return
            offsets = L * (np.arange(n) + 0.5) / n
            seg, frac = self._pick_segments(stem, offsets)
            seg = seg + stem.first
            rot = self._rotations(ll, n)
            down = self._down_angles(ll, (L - offsets) / L)
        else:
            n = -n_leaves
            tips = stem.seg_table[-1, : stem.seg_count[-1]]
            seg = tips[np.arange(n) % len(tips)] + stem.first
            frac = np.ones(n)
            fan = math.radians(self.lp(ll, "DownAngle"))
            signed = np.linspace(-fan, fan, n) if n > 1 else np.zeros(1)
            start = float(self.rng.uniform(0.0, 2.0 * math.pi))
            rot = start + np.where(signed < 0, np.pi, 0.0)
            down = np.abs(signed)
        self.leaf_seg.append(seg)
        self.leaf_along.append(frac)
        self.leaf_rot.append(np.asarray(rot, dtype=np.float64))
        self.leaf_down.append(np.asarray(down, dtype=np.float64))

    def _batched_leaves(self) -> None:
        """Vectorised `leaves` for all unsplit stems at once (same formulas, section 4)."""
        if not self.leaf_batch:
            return
        ll = min(int(self.p["Levels"]), 3)
        first, n, length, seglen, res = (np.array(c) for c in zip(*self.leaf_batch, strict=True))
        total = int(n.sum())
        stem = np.repeat(np.arange(len(n)), n)  # (l,) stem of each leaf
        starts = np.cumsum(n) - n
        i = np.arange(total) - starts[stem]  # (l,) index of the leaf on its stem
        offsets = length[stem] * (i + 0.5) / n[stem]  # (l,) metres along the stem
        t = offsets / seglen[stem]
        k = np.clip(np.floor(t).astype(np.int64), 0, res[stem] - 1)
        frac = np.clip(t - k, 0.0, 1.0)
        seg = first[stem] + k
        rot, rot_v = self.lp(ll, "Rotate"), self.lp(ll, "RotateV")
        steps = (180.0 if rot < 0 else rot) + self.rng.uniform(-1.0, 1.0, total) * rot_v
        cum = np.cumsum(steps)
        # rot_i = start + sum of the steps after the stem's first leaf (as `_rotations`).
        stem_start = self.rng.uniform(0.0, 360.0, len(n))
        rot_deg = stem_start[stem] + cum - cum[starts[stem]]
        down = self._down_angles(ll, (length[stem] - offsets) / length[stem])
        self.leaf_seg.append(seg)
        self.leaf_along.append(frac)
        self.leaf_rot.append(np.radians(rot_deg))
        self.leaf_down.append(down)

    # ---------------------------------------------------------------------------------------
    def _refine_flare(self, parent, base, tip, rb, rt, order, branch, along, frames, lseg, lal):
        """Split the trunk's first segment into collinear pieces (section 4, "flare"),
        or with `refine_trunk` every segment of the trunk's chain.

        The flare swells the trunk only below z = 1/8 of its length, much shorter than a
        trunk segment when 0CurveRes is small; a single frustum from the flared base would
        carry the swelling far up the trunk (overstating DBH and mass). The first
        segment is cut into ceil(16 / 0CurveRes) pieces whose end radii follow the exact
        profile; its children and leaves move to the piece they sit on. `refine_trunk`
        cuts every trunk segment so (pieces of at most 1/16 of the trunk), so that its
        bending is resolved along its length and no long rigid piece carries a crown
        (issue 32: the joints' stiffness lumps the wood between them).
        """
        res = int(self.lp(0, "CurveRes"))
        pieces = math.ceil(16 / res)
        if len(parent) == 0 or pieces <= 1:
            return parent, base, tip, rb, rt, order, branch, along, frames, lseg, lal
        # the trunk's chain: segments 0, 1, ... while each is its predecessor's child
        chain = 1
        if self.refine_trunk:
            while (
                chain < min(res, len(parent))
                and parent[chain] == chain - 1
                and branch[chain] == branch[0]
                and order[chain] == order[0]
            ):
                chain += 1
        elif self.p["Flare"] == 0.0:
            return parent, base, tip, rb, rt, order, branch, along, frames, lseg, lal
        trunk = self.trunk
        shift = chain * (pieces - 1)
        z = np.arange(chain * pieces + 1) / (pieces * res)  # piece ends, fraction of trunk
        radii = stem_radius(z, trunk.radius, trunk.length, self.lp(0, "Taper"), self.p["Flare"])
        t = np.arange(pieces + 1) / pieces
        points = [base[i] + t[:, None] * (tip[i] - base[i]) for i in range(chain)]
        starts = np.concatenate([p[:-1] for p in points])
        ends = np.concatenate([p[1:] for p in points])

        def remap(index, frac):
            """Old segment index and fraction along it -> new index and fraction."""
            index = np.asarray(index, dtype=np.int64)
            on_chain = (index >= 0) & (index < chain)
            piece = np.minimum(np.floor(frac * pieces), pieces - 1).astype(np.int64)
            new_index = np.where(
                index >= chain, index + shift, np.where(on_chain, index * pieces + piece, index)
            )
            new_frac = np.where(on_chain, frac * pieces - piece, frac)
            return new_index, new_frac

        new_parent, new_along = remap(parent[chain:], along[chain:])
        head_parent = np.concatenate([[parent[0]], np.arange(chain * pieces - 1)])
        head_along = np.ones(chain * pieces)
        head_along[0] = along[0]
        return (
            np.concatenate([head_parent, new_parent]).astype(np.int32),
            np.concatenate([starts, base[chain:]]),
            np.concatenate([ends, tip[chain:]]),
            np.concatenate([radii[:-1], rb[chain:]]),
            np.concatenate([radii[1:], rt[chain:]]),
            np.concatenate([np.repeat(order[:chain], pieces), order[chain:]]),
            np.concatenate([np.repeat(branch[:chain], pieces), branch[chain:]]),
            np.concatenate([head_along, new_along]),
            np.concatenate([np.repeat(frames[:chain], pieces, axis=0), frames[chain:]]),
            *(remap(lseg, lal) if len(lseg) else (lseg, lal)),
        )

    def result(self, params: dict, seed: int) -> WeberPennTree:
        p = self.p
        cols = list(zip(*self.blocks, strict=True))
        parent, base, tip, rb, rt, order, branch, along, frames = (np.concatenate(c) for c in cols)
        if self.leaf_seg:
            lseg = np.concatenate(self.leaf_seg).astype(np.int32)
            lal = np.concatenate(self.leaf_along)
            rot = np.concatenate(self.leaf_rot)
            down = np.concatenate(self.leaf_down)
        else:
            lseg = np.zeros(0, np.int32)
            lal = rot = down = np.zeros(0)
        if self.refine_flare:
            parent, base, tip, rb, rt, order, branch, along, frames, lseg, lal = self._refine_flare(
                parent, base, tip, rb, rt, order, branch, along, frames, lseg, lal
            )
        # Leaf geometry: local axis (sin d cos r, sin d sin r, cos d) and width direction
        # d/dr (-sin r, cos r, 0), both mapped by the segment frame (`leaf_directions`).
        axis = np.empty((len(lseg), 3))
        side = np.empty((len(lseg), 3))
        leaf_directions(
            np.ascontiguousarray(frames[lseg]),
            np.ascontiguousarray(down, dtype=np.float64),
            np.ascontiguousarray(rot, dtype=np.float64),
            axis,
            side,
        )
        normal = np.cross(side, axis)
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        length = p["LeafScale"]
        width = p["LeafScale"] * p["LeafScaleX"]
        attach = base[lseg] + lal[:, None] * (tip[lseg] - base[lseg])
        centre = attach + axis * (p["LeafStemLen"] * length + 0.5 * length)
        size = np.tile(np.array([length, width], dtype=np.float64), (len(lseg), 1))
        return WeberPennTree(
            parent=parent.astype(np.int32),
            base=base.astype(np.float64),
            tip=tip.astype(np.float64),
            radius_base=rb.astype(np.float64),
            radius_tip=rt.astype(np.float64),
            order=order.astype(np.int32),
            branch=branch.astype(np.int32),
            along=along.astype(np.float64),
            frame=frames.astype(np.float64),
            leaf_segment=lseg,
            leaf_along=lal,
            leaf_position=centre.reshape(-1, 3),
            leaf_normal=normal.reshape(-1, 3),
            leaf_axis=axis.reshape(-1, 3),
            leaf_size=size.reshape(-1, 2),
            params=dict(params),
            seed=seed,
        )


def generate(
    params: dict,
    seed: int,
    max_levels: int | None = None,
    refine_flare: bool = False,
    refine_trunk: bool = False,
) -> WeberPennTree:
    """Generate a Weber & Penn 1995 tree (section 4 as a whole) from ``params``.

    ``params``: Arbaro-style parameter dict (missing names take `DEFAULTS`); ``seed``: seed of
    ``numpy.random.default_rng`` (the only randomness; same seed -> identical arrays);
    ``max_levels``: if given, generate only stem levels ``0 .. max_levels-1`` (leaves are
    then only generated when ``max_levels >= Levels``); ``refine_flare``: cut the trunk's
    first segment into pieces that follow the flared radius profile (see
    `_Generator._refine_flare`; treewind's trees use it, the paper's skeleton does not);
    ``refine_trunk`` (with it): cut every trunk segment so, into pieces of at most 1/16
    of the trunk (for the drawn-wood mechanics). Raises `TreewindInputError` for bad
    parameters and for a tree above the budget of `check_size`.
    """
    p = resolve_params(params)
    n_levels = int(p["Levels"])
    if max_levels is not None:
        if isinstance(max_levels, bool) or not isinstance(max_levels, int) or max_levels < 1:
            raise TreewindInputError(
                f"max_levels is {max_levels!r}; it must be an integer >= 1 (or None)."
            )
        n_levels = min(n_levels, max_levels)
    check_size(p, n_levels)  # before growing: refuse a tree of millions of stems
    gen = _Generator(p, int(seed), n_levels)
    gen.refine_flare = bool(refine_flare or refine_trunk)
    gen.refine_trunk = bool(refine_trunk)
    gen.run()
    return gen.result(params, int(seed))
