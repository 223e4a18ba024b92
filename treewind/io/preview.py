"""A finished run's branches over time as a video, without any DCC: `treewind preview`.

Two panels of one size side by side, each view on its own scale (`fit_layout`): the
side view (x downwind to the right, z up; looking along +y) and the top view (x to the
right, y up; looking down). Segments are line segments from base to tip, their widths
the segments' mean diameter at the smaller view's scale clipped to `LINE_WIDTH_PX`;
leaves are small points at their centres. Both are coloured by speed (m/s) on one
fixed scale for the whole video: 0 to the 99th percentile of the drawn speeds over the
rendered frames, in `COLOR_LEVELS` colours.
Speeds are finite differences between consecutive rendered frames: a segment's is its
tip's, a leaf's its centre's (the first frame takes the difference to the second). A
stand of more than `MAX_DRAWN_LEAVES` leaves draws every k-th leaf only (a fixed
stride, the smallest that keeps the count under it).

When the run has EXR wind slices (`treewind.io.slices`), the wind speed |u| of the
latest slice at or before each frame (the first slice before it) is drawn behind the
branches in pale grey (one
fixed scale, 0 to the 99th percentile of |u| over the slices shown): in the side view a
plane normal to y (the one nearest the drawn trees' centre), in the top view a plane
normal to z (the one nearest mid-crown).

The figure and its artists are made once; each frame only updates their data and grabs
the Agg canvas (`PreviewFigure.render`). Videos: H.264 yuv420p MP4 through imageio's
ffmpeg plugin, or a GIF through its pillow plugin (whose frames are held in memory
until the file is written: GIF is for short clips). Every file is written atomically
[DESIGN §6].
"""

import contextlib
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import imageio.v3 as iio
import matplotlib
import numpy as np
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection
from matplotlib.colors import ListedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.path import Path as MplPath
from matplotlib.transforms import Affine2D
from tqdm import tqdm

from treewind import quaternion as quat
from treewind.errors import TreewindInputError, excerpt
from treewind.io.atomic import atomic_path
from treewind.io.cache import Run
from treewind.io.run import check_output_file
from treewind.io.slices import read_slice
from treewind.kernels.branches import posed_frames

#: a stand with more leaves draws every k-th leaf only (fixed stride)
MAX_DRAWN_LEAVES = 200_000
#: (thinnest, thickest) drawn segment, px
LINE_WIDTH_PX = (0.3, 4.0)
#: drawn speeds take this many colours, segment widths this many values (log-spaced)
COLOR_LEVELS, WIDTH_LEVELS = 48, 8
#: diameter of a drawn leaf, px
LEAF_DOT_PX = 1.6
#: video suffix -> format
VIDEO_FORMATS = {".mp4": "mp4", ".gif": "gif"}
#: mp4 frame sizes are multiples of this (H.264's macroblock; no resizing by ffmpeg)
MACRO_BLOCK = 16
#: percentile of the speeds (and of the slices' |u|) at the top of the colour scales
SCALE_PERCENTILE = 99.0

_SLICE_NAME = re.compile(r"^(?P<name>.+)\.(?P<frame>\d{4,})\.exr$")
#: layout in inches of a figure 12.8 in wide (1280 px at 100 dpi; other widths scale dpi)
_FIGURE_WIDTH_IN = 12.8
_LEFT_IN, _GAP_IN, _BOTTOM_IN, _TOP_IN = 0.7, 0.8, 0.55, 0.75
_COLORBAR_IN = 0.95  # one colour bar with its ticks and label
_WIND_GREY = 0.35  # the fastest wind's shade in matplotlib's "Greys" (0 white, 1 black)
_HEIGHT_IN = (3.2, 7.2)  # figure height limits (1280 px wide: 320 to 720 px tall)


# --- what is drawn ------------------------------------------------------------------


@dataclass(frozen=True)
class Selection:
    """The segments and leaves drawn (global indices into the run's topology)."""

    segments: np.ndarray  #: (s,) int64
    leaves: np.ndarray  #: (l,) int64, every `leaf_stride`-th leaf of the drawn trees
    leaf_stride: int


def select_drawn(run: Run, trees: list[int] | None = None) -> Selection:
    """All segments and leaves of `trees` (0-based; all trees when None), the leaves
    thinned to at most MAX_DRAWN_LEAVES by a fixed stride."""
    topo = run.topology
    count = len(topo["tree_first"]) - 1
    segments = np.arange(len(topo["segment_parent"]), dtype=np.int64)
    leaves = np.arange(len(topo["leaf_segment"]), dtype=np.int64)
    if trees:
        bad = [t for t in trees if not 0 <= t < count]
        if bad:
            raise TreewindInputError(
                f"{run.dir}: no tree {bad[0]} (the run has trees 0..{count - 1})"
            )
        segments = segments[np.isin(topo["segment_tree"], trees)]
        leaves = leaves[np.isin(topo["segment_tree"][topo["leaf_segment"]], trees)]
    stride = max(1, -(-len(leaves) // MAX_DRAWN_LEAVES))
    return Selection(segments, leaves[::stride], stride)


def posed_rotations(topology: dict, joint_rotation: np.ndarray) -> np.ndarray:
    """(m, 4) float64: world orientation of every segment, R_i = R_parent E_i q_i
    (`kernels.branches.posed_frames`), from joint_rotation (m, 4) quaternions."""
    m = len(topology["segment_parent"])
    base, rotation = np.empty((m, 3)), np.empty((m, 4))
    posed_frames(
        topology["segment_parent"].astype(np.int64),
        topology["segment_rest_offset"].astype(np.float64),
        topology["segment_rest_rotation"].astype(np.float64),
        np.ascontiguousarray(joint_rotation, dtype=np.float64),
        base,
        rotation,
    )
    return rotation


def leaf_centres(
    topology: dict, leaves: np.ndarray, segment_base: np.ndarray, rotation: np.ndarray
) -> np.ndarray:
    """(l, 3) float64, m: world centres of `leaves`: base + R rotate leaf_offset, of
    each leaf's segment (segment_base (m, 3) m, rotation (m, 4) world orientations)."""
    seg = topology["leaf_segment"][leaves]
    return segment_base[seg] + quat.rotate(rotation[seg], topology["leaf_offset"][leaves])


@dataclass
class FrameGeometry:
    """One cached frame of the drawn selection, with its speeds."""

    frame: int
    time: float  #: s
    base: np.ndarray  #: (s, 3) float64, m: segment bases
    tip: np.ndarray  #: (s, 3) float64, m: segment tips
    leaf: np.ndarray  #: (l, 3) float64, m: leaf centres
    segment_speed: np.ndarray | None = None  #: (s,) float64, m/s: of each tip
    leaf_speed: np.ndarray | None = None  #: (l,) float64, m/s


def frame_geometry(run: Run, frame: int, selection: Selection) -> FrameGeometry:
    """The drawn segments and leaves at cached frame `frame` (speeds not yet set)."""
    keys = ("time", "segment_base", "segment_tip")
    if len(selection.leaves):
        keys += ("joint_rotation",)
    data = run.arrays(frame, keys)
    base = data["segment_base"].astype(np.float64)
    leaf = np.empty((0, 3))
    if len(selection.leaves):
        rotation = posed_rotations(run.topology, data["joint_rotation"])
        leaf = leaf_centres(run.topology, selection.leaves, base, rotation)
    s = selection.segments
    return FrameGeometry(
        frame, float(data["time"]), base[s], data["segment_tip"][s].astype(np.float64), leaf
    )


def iter_geometry(
    run: Run, frames: list[int], selection: Selection, start: int = 0, stop: int | None = None
):
    """Yield the FrameGeometry of each of `frames` (ascending), with speeds: the
    displacement from the previous one times the frame rate between them (the first
    frame: to the second; a single frame: 0). Only frames[start:stop], with the speeds
    the whole sequence gives them (a worker's share of the frames, `render_frames`)."""
    fps = run.fps
    stop = len(frames) if stop is None else min(stop, len(frames))

    def speeds(a: FrameGeometry, b: FrameGeometry) -> tuple[np.ndarray, np.ndarray]:
        rate = fps / (b.frame - a.frame)  # 1/s
        return (
            np.linalg.norm(b.tip - a.tip, axis=1) * rate,
            np.linalg.norm(b.leaf - a.leaf, axis=1) * rate,
        )

    if start >= stop:
        return
    if len(frames) == 1:
        only = frame_geometry(run, frames[0], selection)
        only.segment_speed, only.leaf_speed = np.zeros(len(only.tip)), np.zeros(len(only.leaf))
        yield only
        return
    loaded = {}  # a frame read ahead, by index
    if start == 0:  # the first frame: its speeds to the second
        first = frame_geometry(run, frames[0], selection)
        loaded[1] = frame_geometry(run, frames[1], selection)
        first.segment_speed, first.leaf_speed = speeds(first, loaded[1])
        yield first
        previous, start = first, 1
    else:
        previous = frame_geometry(run, frames[start - 1], selection)
    for k in range(start, stop):
        current = loaded.pop(k, None) or frame_geometry(run, frames[k], selection)
        current.segment_speed, current.leaf_speed = speeds(previous, current)
        yield current
        previous = current


# --- wind slices --------------------------------------------------------------------


def slice_files(run_dir: str | os.PathLike) -> dict[str, dict[int, Path]]:
    """RUN_DIR/exr/<name>.NNNN.exr by name, then frame number."""
    folder = Path(run_dir) / "exr"
    found: dict[str, dict[int, Path]] = {}
    if folder.is_dir():
        for path in sorted(folder.iterdir()):
            if match := _SLICE_NAME.match(path.name):
                found.setdefault(match["name"], {})[int(match["frame"])] = path
    return found


def slice_extent(attributes: dict, shape: tuple[int, int]) -> tuple[float, float, float, float]:
    """(left, right, bottom, top) m of a slice image of `shape` (rows, cols), for
    imshow(origin="upper"): columns along treewind:columns, rows along treewind:rows
    with the top row highest, treewind:origin the centre of the bottom-left pixel."""
    rows, cols = shape
    cell = float(attributes["treewind:cell"])
    origin = np.asarray(attributes["treewind:origin"], dtype=np.float64)
    col_axis = "xyz".index(attributes["treewind:columns"])
    row_axis = "xyz".index(attributes["treewind:rows"])
    left, bottom = origin[col_axis] - cell / 2, origin[row_axis] - cell / 2
    return (left, left + cols * cell, bottom, bottom + rows * cell)


def wind_speed(channels: dict) -> np.ndarray:
    """(rows, cols) float32, m/s: |u| of a slice's channels."""
    return np.sqrt(sum(channels[f"u.{c}"].astype(np.float32) ** 2 for c in "xyz"))


def pick_slice(
    slices: dict[str, dict[int, Path]], axis: str, position: float
) -> tuple[str, dict] | None:
    """The name of the slice normal to `axis` ('x', 'y' or 'z') whose plane is nearest
    `position` (m, along `axis`), with the attributes of its first file; None if the
    run has no slice normal to `axis`. Ties go to the first name in sorted order."""
    best = None
    for name in sorted(slices):
        files = slices[name]
        _, attributes = read_slice(files[min(files)])
        if attributes.get("treewind:axis") != axis:
            continue
        distance = abs(float(attributes["treewind:at"]) - position)
        if best is None or distance < best[0]:
            best = (distance, name, attributes)
    return None if best is None else (best[1], best[2])


def latest_at_or_before(frames: list[int], frame: int) -> int | None:
    """The largest of the ascending `frames` that is <= `frame`, None if none is."""
    k = int(np.searchsorted(frames, frame, side="right"))
    return frames[k - 1] if k else None


class Backdrop:
    """The wind slice behind each view (side, top) and the file shown at each frame.

    The side view takes the plane normal to y nearest the drawn trees' centre at rest,
    the top view the plane normal to z nearest mid-crown (`mid_crown`); a view shows,
    at frame f, that plane's latest file at or before f, and its first file before that
    (a run's slices start at frame `output.exr.every`: the frames before it would show
    a white background, then the wind switching on).
    """

    def __init__(self, run: Run, selection: Selection, frames: list[int]):
        self.slices = slice_files(run.dir)
        topo, s = run.topology, selection.segments
        rest_y = np.concatenate([topo["segment_rest_base"][s, 1], topo["segment_rest_tip"][s, 1]])
        centre_y = 0.5 * float(rest_y.min() + rest_y.max())
        #: per view, (name, attributes of its first file) or None
        self.views = [
            pick_slice(self.slices, "y", centre_y),
            pick_slice(self.slices, "z", mid_crown(run, selection)),
        ]
        self.files = sorted({p for f in frames for p in self.paths_at(f) if p is not None})
        if not self.files:  # no slice at or before any rendered frame
            self.views = [None, None]
        self.loaded: list[Path | None] = [None, None]

    def fresh(self) -> "Backdrop":
        """A copy that has shown nothing yet (for another figure)."""
        copy = object.__new__(Backdrop)
        copy.slices, copy.views, copy.files = self.slices, self.views, self.files
        copy.loaded = [None, None]
        return copy

    def paths_at(self, frame: int) -> list[Path | None]:
        """Per view, the slice file shown at `frame`, or None."""
        paths = []
        for chosen in self.views:
            files = self.slices[chosen[0]] if chosen is not None else {}
            at = latest_at_or_before(sorted(files), frame)
            if at is None and files:  # before the first slice: the first one
                at = min(files)
            paths.append(None if at is None else files[at])
        return paths

    def show(self, figure: "PreviewFigure", frame: int) -> None:
        """Put the slices of `frame` behind the figure's views (reading only new files)."""
        for view, path in enumerate(self.paths_at(frame)):
            if path == self.loaded[view]:
                continue
            self.loaded[view] = path
            if path is None:
                figure.set_wind(view, None)
            else:
                channels, attributes = read_slice(path)
                speed = wind_speed(channels)
                figure.set_wind(view, speed, slice_extent(attributes, speed.shape))


def mid_crown(run: Run, selection: Selection) -> float:
    """m: the middle of the height range of the drawn trees' leaves at rest (of their
    branches above the trunk when leafless)."""
    topo = run.topology
    if len(selection.leaves):
        identity = np.tile(quat.IDENTITY, (len(topo["segment_parent"]), 1))
        rest = posed_rotations(topo, identity)
        z = leaf_centres(topo, selection.leaves, topo["segment_rest_base"], rest)[:, 2]
    else:
        crown = selection.segments[topo["segment_order"][selection.segments] > 0]
        z = topo["segment_rest_tip"][crown if len(crown) else selection.segments][:, 2]
    return 0.5 * float(z.min() + z.max())


# --- the scan: limits and colour scales over the run --------------------------------


@dataclass
class Scan:
    """What the whole video shares, from one pass over its frames."""

    low: np.ndarray  #: (3,) float64, m: lowest x, y, z drawn over the run
    high: np.ndarray  #: (3,) float64, m: highest x, y, z
    speed_max: float  #: m/s, top of the speed colour scale
    wind_max: float | None  #: m/s, top of the wind colour scale (None without slices)


def _sample(values: np.ndarray, at_most: int = 50_000) -> np.ndarray:
    """Every k-th of `values`, at most `at_most` of them (for the percentiles)."""
    return values[:: max(1, -(-len(values) // at_most))]


def scan(run: Run, frames: list[int], selection: Selection, slice_paths: list[Path], progress):
    """Bounds of the drawn geometry, and the colour scales (SCALE_PERCENTILE of the
    drawn speeds over `frames`, and of |u| over `slice_paths`)."""
    low, high = np.full(3, np.inf), np.full(3, -np.inf)
    samples = []
    for g in progress(iter_geometry(run, frames, selection), total=len(frames), desc="scan"):
        for points in (g.base, g.tip, g.leaf):
            if len(points):
                low = np.minimum(low, points.min(axis=0))
                high = np.maximum(high, points.max(axis=0))
        samples += [_sample(g.segment_speed), _sample(g.leaf_speed)]
    speeds = np.concatenate(samples)
    speed_max = float(np.percentile(speeds, SCALE_PERCENTILE)) if len(speeds) else 0.0
    wind_max = None
    if slice_paths:
        wind = [_sample(wind_speed(read_slice(p)[0]).ravel()) for p in slice_paths]
        wind_max = max(float(np.percentile(np.concatenate(wind), SCALE_PERCENTILE)), 1e-3)
    return Scan(low, high, max(speed_max, 1e-3), wind_max)


# --- the figure ---------------------------------------------------------------------


@dataclass
class Layout:
    """Frame size and the two panels (the same size), each on its own scale."""

    width: int  #: px
    height: int  #: px
    scales: tuple[float, float]  #: in/m of the side and top views (dpi = width / _FIGURE_WIDTH_IN)
    #: per view (side, top): ((x low, x high), (vertical low, vertical high)) m
    limits: list[tuple[tuple[float, float], tuple[float, float]]]

    @property
    def scale(self) -> float:
        """in/m of the smaller view: the scale of the drawn line widths in both."""
        return min(self.scales)


def fit_layout(
    low: np.ndarray, high: np.ndarray, width: int, colorbars: int, multiple: int
) -> Layout:
    """Place the x-z and x-y views of the box low..high (3,) m side by side in two
    panels of one size, with `colorbars` colour bars at the right, in a frame `width` px
    wide (rounded to a multiple of `multiple`, as is the height). The frame is as tall as
    the taller view needs at the scale its x range allows, within _HEIGHT_IN; each view
    then takes the largest scale that fits its panel (one scale per view: a wide stand's
    side view is not shrunk to its top view's), and its ranges grow to fill the panel
    (z upwards only, keeping the ground in view)."""
    width = max(multiple, int(round(width / multiple)) * multiple)
    low, high = low.astype(np.float64), high.astype(np.float64)
    span = high - low
    free_w = _FIGURE_WIDTH_IN - _LEFT_IN - _GAP_IN - colorbars * _COLORBAR_IN - 0.15
    panel_w = free_w / 2
    natural = max(span[v] * panel_w / span[0] for v in (2, 1))
    height_in = float(np.clip(natural + _BOTTOM_IN + _TOP_IN, *_HEIGHT_IN))
    dpi = width / _FIGURE_WIDTH_IN
    height = max(multiple, int(round(height_in * dpi / multiple)) * multiple)
    free_h = height / dpi - _BOTTOM_IN - _TOP_IN
    scales, limits = [], []
    for v in (2, 1):  # side (z up), top (y up)
        scale = min(panel_w / span[0], free_h / span[v])  # in/m
        grow_x = 0.5 * (panel_w / scale - span[0])
        if v == 2:
            vertical = (low[2], low[2] + free_h / scale)
        else:
            grow = 0.5 * (free_h / scale - span[1])
            vertical = (low[1] - grow, high[1] + grow)
        scales.append(scale)
        limits.append(((low[0] - grow_x, high[0] + grow_x), vertical))
    return Layout(width, height, (scales[0], scales[1]), limits)


def view_limits(scan: Scan) -> tuple[np.ndarray, np.ndarray]:
    """(3,) low and high m of the axes: the drawn box with a margin (6% of its largest
    side, at least 0.25 m), down to the ground (z = 0) at least."""
    low, high = scan.low.copy(), scan.high.copy()
    low[2] = min(low[2], 0.0)
    margin = max(0.06 * float(np.max(high - low)), 0.25)
    return low - margin, high + margin


class PreviewFigure:
    """The two panels, made once; `render` updates their artists and returns pixels.

    side: x (right) and z (up); top: x (right) and y (up). `wind` holds, per view, the
    (name, attributes) of the slice drawn behind it, or None. Everything but the
    branches, leaves and frame title is drawn once (again only when a wind image
    changes) and copied back each frame. The speeds are drawn in COLOR_LEVELS colours
    and the widths in WIDTH_LEVELS: per view, one LineCollection path per (width,
    colour) group of segments (NaN rows separate its segments), and the leaves as one
    marker call per colour (`_Dots`). A matplotlib Path per segment, a scatter of the
    leaves or a Line2D per colour cost ~10x more per frame.
    """

    def __init__(self, title: str, layout: Layout, scan: Scan, radius: np.ndarray, wind):
        """radius: (s,) m, mean radius of each drawn segment."""
        width, height, scale = layout.width, layout.height, layout.scale
        self.width, self.height = width, height
        dpi = width / _FIGURE_WIDTH_IN
        # a hair over, so that Agg's integer canvas is exactly width x height
        self.figure = Figure(figsize=((width + 0.25) / dpi, (height + 0.25) / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.figure)
        fig_w, fig_h = width / dpi, height / dpi
        # plasma without its palest yellows, which vanish on the light background
        self.colors = matplotlib.colormaps["plasma"](np.linspace(0.0, 0.88, COLOR_LEVELS))
        self.speed_max = scan.speed_max
        # segment widths: the diameter at this scale, clipped, in WIDTH_LEVELS levels
        edges = np.geomspace(*LINE_WIDTH_PX, WIDTH_LEVELS + 1)
        diameter_px = np.clip(2.0 * radius * scale * dpi, *LINE_WIDTH_PX)
        self.width_level = np.clip(np.searchsorted(edges, diameter_px) - 1, 0, WIDTH_LEVELS - 1)
        level_pt = np.sqrt(edges[:-1] * edges[1:]) * 72.0 / dpi  # geometric centres, pt
        self.level_pt = level_pt

        views = (("side", 2, "z (m)"), ("top", 1, "y (m)"))
        self.views, self.lines, self.dots, self.images, self.over = [], [], [], [], []
        panel_x = _LEFT_IN
        for (label, v, ylabel), slice_info, view_scale, (x_range, v_range) in zip(
            views, wind, layout.scales, layout.limits, strict=True
        ):
            w_in = (x_range[1] - x_range[0]) * view_scale
            h_in = (v_range[1] - v_range[0]) * view_scale
            y0 = _BOTTOM_IN + (fig_h - _BOTTOM_IN - _TOP_IN - h_in) / 2
            ax = self.figure.add_axes((panel_x / fig_w, y0 / fig_h, w_in / fig_w, h_in / fig_h))
            panel_x += w_in + _GAP_IN
            ax.set_xlim(*x_range)
            ax.set_ylim(*v_range)
            ax.set_aspect("equal", adjustable="box")
            ax.set_autoscale_on(False)
            ax.set_xlabel("x, downwind (m)")
            ax.set_ylabel(ylabel)
            heading = "side, looking along +y" if label == "side" else "top, looking down"
            image = None
            if slice_info is not None:
                _, attributes = slice_info
                heading += (
                    f"; wind |u| at {attributes['treewind:axis']} ="
                    f" {float(attributes['treewind:at']):g} m"
                )
                image = ax.imshow(
                    np.zeros((2, 2)), origin="upper", cmap="Greys", interpolation="bilinear",
                    norm=Normalize(0.0, scan.wind_max / _WIND_GREY), zorder=0, visible=False,
                    animated=True,
                )  # fmt: skip
            ax.set_title(heading, fontsize=10)
            # drawn again over the wind image: the ground line and the axes' frame
            over = list(ax.spines.values())
            if label == "side":
                over.append(ax.axhline(0.0, color="0.45", linewidth=0.8, zorder=1))
            for artist in over:
                artist.set_animated(True)
            self.over.append(over)
            lines = LineCollection([], capstyle="round", zorder=2, animated=True)
            ax.add_collection(lines, autolim=False)
            dots = _Dots(self.colors, LEAF_DOT_PX, alpha=0.8)
            dots.set_animated(True)
            ax.add_artist(dots)
            self.views.append((ax, v))
            self.lines.append(lines)
            self.dots.append(dots)
            self.images.append(image)

        bar_x = panel_x - _GAP_IN + 0.25
        bar_y, bar_h = _BOTTOM_IN, fig_h - _BOTTOM_IN - _TOP_IN
        bar = self.figure.add_axes((bar_x / fig_w, bar_y / fig_h, 0.14 / fig_w, bar_h / fig_h))
        speeds = ScalarMappable(Normalize(0.0, scan.speed_max), ListedColormap(self.colors))
        self.figure.colorbar(speeds, cax=bar, extend="max").set_label("speed (m/s)")
        if scan.wind_max is not None:
            bar_x += _COLORBAR_IN
            bar = self.figure.add_axes((bar_x / fig_w, bar_y / fig_h, 0.14 / fig_w, bar_h / fig_h))
            greys = matplotlib.colormaps["Greys"](np.linspace(0, _WIND_GREY, 256))
            wind_scale = ScalarMappable(Normalize(0.0, scan.wind_max), ListedColormap(greys))
            self.figure.colorbar(wind_scale, cax=bar, extend="max").set_label("wind |u| (m/s)")
        self.prefix = title
        self.title = self.figure.text(
            0.5, 1.0 - 0.15 / fig_h, title, ha="center", va="top", fontsize=12, animated=True
        )
        self.static = None  # pixels of everything static but the wind images
        self.background = None  # and with the current wind images, ground line and frames

    def set_wind(self, view: int, speed: np.ndarray | None, extent=None) -> None:
        """Show wind speed (rows, cols) m/s behind view 0 (side) or 1 (top) over `extent`
        (left, right, bottom, top) m; None hides it."""
        image = self.images[view]
        if image is None:
            return
        if speed is None:
            image.set_visible(False)
        else:
            image.set_data(speed)
            image.set_extent(extent)
            image.set_visible(True)
        self.background = None

    def speed_level(self, speed: np.ndarray) -> np.ndarray:
        """(n,) int: colour level of speeds (n,) m/s (the top one also above the scale)."""
        level = (speed * (COLOR_LEVELS / self.speed_max)).astype(np.int64)
        return np.clip(level, 0, COLOR_LEVELS - 1)

    def render(self, g: FrameGeometry) -> np.ndarray:
        """(height, width, 3) uint8 RGB of frame `g`."""
        # segments: groups of one width and colour, thick ones first (beneath)
        group = (WIDTH_LEVELS - 1 - self.width_level) * COLOR_LEVELS + self.speed_level(
            g.segment_speed
        )
        order = np.argsort(group, kind="stable")
        counts = np.bincount(group, minlength=WIDTH_LEVELS * COLOR_LEVELS)
        present = np.flatnonzero(counts)
        ends = np.cumsum(counts[present])
        widths = self.level_pt[WIDTH_LEVELS - 1 - present // COLOR_LEVELS]
        colors = self.colors[present % COLOR_LEVELS]
        # leaves: one marker call per colour level
        leaf_level = self.speed_level(g.leaf_speed)
        leaf_order = np.argsort(leaf_level, kind="stable")
        leaf_ends = np.cumsum(np.bincount(leaf_level, minlength=COLOR_LEVELS))
        for (_, v), lines, dots in zip(self.views, self.lines, self.dots, strict=True):
            rows = np.full((len(order), 3, 2), np.nan)
            rows[:, 0] = g.base[order][:, [0, v]]
            rows[:, 1] = g.tip[order][:, [0, v]]
            lines.set_segments([p.reshape(-1, 2) for p in np.split(rows, ends[:-1])])
            lines.set_linewidths(widths)
            lines.set_color(colors)
            dots.set_levels(np.split(g.leaf[leaf_order][:, [0, v]], leaf_ends[:-1]))
        self.title.set_text(f"{self.prefix}: frame {g.frame}, t = {g.time:.3f} s")

        if self.static is None:
            self.canvas.draw()  # all but the animated artists
            self.static = self.canvas.copy_from_bbox(self.figure.bbox)
        if self.background is None:
            self.canvas.restore_region(self.static)
            for (ax, _), image, over in zip(self.views, self.images, self.over, strict=True):
                for artist in ([image] if image is not None else []) + over:
                    ax.draw_artist(artist)
            self.background = self.canvas.copy_from_bbox(self.figure.bbox)
        self.canvas.restore_region(self.background)
        for (ax, _), lines, dots in zip(self.views, self.lines, self.dots, strict=True):
            ax.draw_artist(lines)
            ax.draw_artist(dots)
        self.figure.draw_artist(self.title)
        rgba = np.asarray(self.canvas.buffer_rgba())
        return np.ascontiguousarray(rgba[: self.height, : self.width, :3])


class _Dots(Artist):
    """Markers of one size in a few colours: `set_levels` gives the points (k, 2) of
    each colour in data units; `draw` makes one `renderer.draw_markers` call per colour
    (Agg rasterises the marker once and stamps it)."""

    def __init__(self, colors: np.ndarray, diameter_px: float, alpha: float):
        super().__init__()
        self.face = [(*c[:3], alpha) for c in colors]
        self.marker = MplPath.unit_circle()
        self.marker_trans = Affine2D().scale(diameter_px / 2)
        self.levels: list[np.ndarray] = []

    def set_levels(self, levels: list[np.ndarray]) -> None:
        self.levels = levels
        self.stale = True

    def draw(self, renderer) -> None:
        if not self.get_visible():
            return
        gc = renderer.new_gc()
        gc.set_clip_rectangle(self.axes.bbox)
        gc.set_linewidth(0)
        for face, points in zip(self.face, self.levels, strict=False):
            if len(points):
                renderer.draw_markers(
                    gc, self.marker, self.marker_trans, MplPath(points), self.axes.transData, face
                )
        gc.restore()
        self.stale = False


# --- the writers --------------------------------------------------------------------


def video_format(path: str | os.PathLike) -> str:
    """'mp4' or 'gif' from the suffix of `path`; TreewindInputError for any other."""
    suffix = Path(path).suffix.lower()
    if suffix not in VIDEO_FORMATS:
        raise TreewindInputError(
            f"{path}: unknown video format {excerpt(suffix) if suffix else '(no suffix)'};"
            " use .mp4 or .gif"
        )
    return VIDEO_FORMATS[suffix]


@contextlib.contextmanager
def _encoder(tmp: Path, kind: str, fps: float, target: Path):
    """Yield append(rgb) writing (h, w, 3) uint8 frames to `tmp` as `kind` ('mp4': H.264
    yuv420p through imageio's ffmpeg plugin; 'gif': imageio's pillow plugin, frames of
    1000/fps ms, looping). A failure of the encoder (imageio-ffmpeg raises IOError with
    ffmpeg's command line, or RuntimeError; pillow OSError or ValueError) becomes a
    one-line TreewindInputError naming `target`."""
    import imageio.v2 as imageio

    def failed(exc: Exception) -> TreewindInputError:
        text = str(exc).strip()
        reason = text.splitlines()[0] if text else type(exc).__name__
        return TreewindInputError(f"{target}: cannot write the {kind}: {reason}")

    errors = (OSError, RuntimeError, ValueError)
    try:
        if kind == "mp4":
            writer = imageio.get_writer(
                tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                pixelformat="yuv420p", macro_block_size=MACRO_BLOCK, quality=7,
                ffmpeg_log_level="error",
                # veryfast: the encoder shares the 2 cores with the drawing; smaller
                # than medium's files for this line art at the same crf
                output_params=["-preset", "veryfast", "-movflags", "+faststart"],
            )  # fmt: skip
            append = writer.append_data
        else:
            writer = iio.imopen(tmp, "w", plugin="pillow", extension=".gif")

            def append(rgb):
                writer.write(rgb, duration=1000.0 / fps, loop=0)
    except errors as exc:
        raise failed(exc) from None

    def guarded_append(rgb: np.ndarray) -> None:
        try:
            append(rgb)
        except errors as exc:
            raise failed(exc) from None

    try:
        yield guarded_append
    except BaseException:
        try:
            writer.close()
        except Exception:  # the first error is the one to report
            pass
        raise
    try:
        writer.close()
    except errors as exc:
        raise failed(exc) from None
    if tmp.stat().st_size == 0:  # imageio does not report ffmpeg's exit status
        raise TreewindInputError(f"{target}: cannot write the {kind}: the encoder wrote nothing")


#: frames a worker draws per task (`render_frames`): the main process holds about two
#: tasks' images per worker (2.7 MB a 1280 x 720 frame)
FRAMES_PER_TASK = 6
#: what the worker processes of `render_frames` draw: set before they are forked
_JOB: dict = {}


@dataclass(frozen=True)
class Drawing:
    """Everything fixed of a preview's frames: which, what of them, and where."""

    run: Run
    frames: list  #: cached frame numbers, ascending
    selection: Selection
    backdrop: "Backdrop"
    title: str
    layout: "Layout"
    scan: "Scan"
    radius: np.ndarray  #: (s,) m, mean radius of each drawn segment

    def figure(self) -> "PreviewFigure":
        return PreviewFigure(self.title, self.layout, self.scan, self.radius, self.backdrop.views)


def _draw(drawing: Drawing, figure: "PreviewFigure", backdrop: "Backdrop", start, stop):
    """The RGB images (copies) of drawing.frames[start:stop], in order."""
    out = []
    for g in iter_geometry(drawing.run, drawing.frames, drawing.selection, start, stop):
        backdrop.show(figure, g.frame)
        out.append(figure.render(g).copy())
    return out


def _worker_start() -> None:
    """A worker's own figure and backdrop (matplotlib state is never shared)."""
    drawing = _JOB["drawing"]
    _JOB["figure"] = drawing.figure()
    _JOB["backdrop"] = drawing.backdrop.fresh()


def _worker_draw(bounds: tuple[int, int]) -> list:
    return _draw(_JOB["drawing"], _JOB["figure"], _JOB["backdrop"], *bounds)


def render_frames(drawing: Drawing, workers: int = 1):
    """Yield the (height, width, 3) uint8 RGB image of each of drawing.frames, in order.
    With workers > 1, forked processes draw runs of FRAMES_PER_TASK frames at once,
    each with its own figure (the same image as one process draws: the figure's state
    is its fixed artists and the slice of the frame's backdrop, and each frame's
    speeds come from the frame before it, `iter_geometry`). The workers run numba's
    serial kernels only (`posed_frames`), so forking after a parallel region is safe."""
    import multiprocessing

    n = len(drawing.frames)
    forking = "fork" in multiprocessing.get_all_start_methods()  # not on Windows
    if workers <= 1 or n < 2 * FRAMES_PER_TASK or not forking:
        figure = drawing.figure()
        backdrop = drawing.backdrop.fresh()
        for k in range(n):
            yield from _draw(drawing, figure, backdrop, k, k + 1)
        return
    tasks = [(lo, min(lo + FRAMES_PER_TASK, n)) for lo in range(0, n, FRAMES_PER_TASK)]
    _JOB["drawing"] = drawing
    try:
        context = multiprocessing.get_context("fork")
        with context.Pool(workers, initializer=_worker_start) as pool:
            for images in pool.imap(_worker_draw, tasks):
                yield from images
    finally:
        _JOB.clear()


def render_workers() -> int:
    """Processes that draw a preview: one per core, at most 2 (the encoder takes one)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return max(1, min(2, cores))


@dataclass
class PreviewSummary:
    """What `write_preview` wrote."""

    path: Path
    poster: Path | None
    frames: int
    width: int  #: px
    height: int  #: px
    fps: float
    leaf_stride: int


def write_preview(
    run: Run,
    out_path: str | os.PathLike,
    *,
    fps: float | None = None,
    every: int = 1,
    width: int = 1280,
    trees: list[int] | None = None,
    poster: str | os.PathLike | None = None,
    progress: bool = False,
    workers: int | None = None,
) -> PreviewSummary:
    """Render every `every`-th cached frame of `run` into `out_path` (.mp4 or .gif) at
    `fps` (default the run's), `width` px wide (mp4: rounded to a multiple of 16); with
    `poster`, also the middle frame as a PNG there. Only `trees` (0-based) if given.
    The frames are drawn by `workers` processes (default `render_workers`), the same
    images at any number.

    Refuses an empty cache, an unknown suffix or an unwritable output before drawing.
    """
    out_path = Path(out_path)
    kind = video_format(out_path)
    if not run.frame_numbers:
        raise TreewindInputError(
            f"{run.dir}: no frames in {run.dir / 'cache'} (the run has written its topology"
            " but no frame.NNNN.npz yet)"
        )
    if every < 1:
        raise TreewindInputError(f"--every {every}: give a whole number >= 1")
    fps = run.fps if fps is None else float(fps)
    if not (np.isfinite(fps) and fps > 0):
        raise TreewindInputError(f"--fps {fps:g}: give a frame rate > 0")
    selection = select_drawn(run, trees)
    if not len(selection.segments):
        raise TreewindInputError(f"{run.dir}: the selected trees have no segments")
    frames = run.frame_numbers[::every]
    check_output_file(out_path, "video")
    if poster is not None:
        poster = Path(poster)
        check_output_file(poster, "poster")

    def bar(iterable, total, desc):
        return tqdm(iterable, total=total, desc=desc, unit="frame", disable=not progress,
                    file=sys.stderr, leave=False)  # fmt: skip

    with contextlib.ExitStack() as stack:
        tmp = stack.enter_context(atomic_path(out_path))  # fails here if unwritable
        poster_tmp = stack.enter_context(atomic_path(poster)) if poster is not None else None
        # --- one pass for the limits and colour scales ---
        backdrop = Backdrop(run, selection, frames)
        limits = scan(run, frames, selection, backdrop.files, bar)
        multiple = MACRO_BLOCK if kind == "mp4" else 2
        layout = fit_layout(*view_limits(limits), width, 1 + bool(backdrop.files), multiple)
        radius = run.topology["segment_radius_base"] + run.topology["segment_radius_tip"]
        drawing = Drawing(
            run, frames, selection, backdrop, run.dir.resolve().name, layout, limits,
            0.5 * radius[selection.segments],
        )  # fmt: skip
        # --- one to draw ---
        workers = render_workers() if workers is None else workers
        with _encoder(tmp, kind, fps, out_path) as append:
            images = render_frames(drawing, workers)
            for k, rgb in enumerate(bar(images, len(frames), "render")):
                append(rgb)
                if poster_tmp is not None and k == len(frames) // 2:
                    iio.imwrite(poster_tmp, rgb, extension=".png")
    return PreviewSummary(
        out_path, poster, len(frames), layout.width, layout.height, fps, selection.leaf_stride
    )
