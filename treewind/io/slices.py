"""EXR slices of the wind: named planes through the domain, one file per plane and frame
[DESIGN §7; issue 7].

    exr/<name>.0001.exr   channels u.x u.y u.z (m/s), k (m^2/s^2), eps (m^2/s^3)

A plane normal to `axis` at `at` m is sampled at the cell centres of the domain's grid
in its two other axes (x-z for axis y, y-z for axis x, x-y for axis z): image columns
run along the first in-plane axis, rows along the second, top row highest (so an x-z
slice shows the ground at the bottom). Header attributes (OpenEXR types in brackets):

    treewind:axis (string), treewind:at (double, m), treewind:cell (double, m)
    treewind:origin (V3d, m): world position of the centre of the bottom-left pixel
    treewind:columns, treewind:rows (string): the world axis of each image direction
    treewind:time (double, s), treewind:frame (int), treewind:tke (string: 'budget',
    'prescribed' or 'none'; with 'none' k and eps are 0)

Values are float32 or half; ZIP compression.

Reading checks that a file is such a slice before its pixels are used (`check_slice`,
on the header alone): the five channels, of one shape; the attributes above (the tke
source may be absent), each of its type, finite, the cell positive, the columns and
rows those of the axis, the slice within MAX_SLICE_EXTENT_M of the world origin.
Pixel values are not checked: a NaN or infinite pixel is the wind's own state at that
frame, shown blank by `treewind slices`.
"""

import math
import os
from pathlib import Path

import numpy as np

from treewind.errors import TreewindInputError, excerpt
from treewind.io.exr import read_exr, read_exr_header, write_exr

#: in-plane world axes (columns, rows) of a plane normal to each axis
PLANE_AXES = {"x": (1, 2), "y": (0, 2), "z": (0, 1)}
CHANNELS = ("u.x", "u.y", "u.z", "k", "eps")
#: the attributes a slice must have to be placed in the world (module docstring)
REQUIRED_ATTRIBUTES = (
    "treewind:axis",
    "treewind:at",
    "treewind:cell",
    "treewind:origin",
    "treewind:columns",
    "treewind:rows",
    "treewind:time",
    "treewind:frame",
)
TKE_SOURCES = ("budget", "prescribed", "none")
#: m: a slice's corners lie within this distance of the world origin (far beyond any
#: domain; it keeps the plots' axis arithmetic finite)
MAX_SLICE_EXTENT_M = 1e9


def slice_path(run_dir: str | os.PathLike, name: str, frame: int) -> Path:
    return Path(run_dir) / "exr" / f"{name}.{frame:04d}.exr"


def slice_points(origin, size, cell: float, axis: str, at: float) -> tuple[np.ndarray, np.ndarray]:
    """The plane's sample points, (rows, cols, 3) m, top row highest; and the world
    position of the bottom-left pixel's centre (3,) m."""
    origin = np.asarray(origin, dtype=np.float64)
    counts = [max(2, int(round(s / cell))) for s in size]
    col_axis, row_axis = PLANE_AXES[axis]
    normal = "xyz".index(axis)
    cols = origin[col_axis] + (np.arange(counts[col_axis]) + 0.5) * cell
    rows = origin[row_axis] + (np.arange(counts[row_axis]) + 0.5) * cell
    points = np.empty((len(rows), len(cols), 3))
    points[..., normal] = at
    points[..., col_axis] = cols[None, :]
    points[..., row_axis] = rows[::-1, None]
    corner = np.empty(3)
    corner[normal], corner[col_axis], corner[row_axis] = at, cols[0], rows[0]
    return points, corner


def write_slice(
    path: str | os.PathLike,
    velocity: np.ndarray,
    tke: np.ndarray,
    corner: np.ndarray,
    axis: str,
    at: float,
    cell: float,
    time: float,
    frame: int,
    tke_source: str,
    half: bool = False,
) -> Path:
    """velocity (rows, cols, 3) m/s and tke (rows, cols, 2) [k, eps] -> one EXR."""
    col_axis, row_axis = PLANE_AXES[axis]
    channels = {f"u.{c}": velocity[..., i] for i, c in enumerate("xyz")}
    channels["k"] = tke[..., 0]
    channels["eps"] = tke[..., 1]
    attributes = {
        "treewind:axis": axis,
        "treewind:at": float(at),
        "treewind:cell": float(cell),
        "treewind:origin": np.asarray(corner, dtype=np.float64),
        "treewind:columns": "xyz"[col_axis],
        "treewind:rows": "xyz"[row_axis],
        "treewind:time": float(time),
        "treewind:frame": int(frame),
        "treewind:tke": tke_source,
    }
    return write_exr(path, channels, attributes, half=half)


def read_slice(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict]:
    """Channels (name -> (rows, cols) float array) and the treewind attributes, after
    `check_slice`'s checks; TreewindInputError naming the file otherwise."""
    check_slice(path)
    return read_exr(path)


def check_slice(path: str | os.PathLike) -> dict:
    """The treewind attributes of the slice at `path`, checked as the module docstring
    says on the header alone (no pixel is read); TreewindInputError naming the file and
    what is wrong otherwise."""
    shapes, attributes = read_exr_header(path)
    _check_channels(path, shapes)
    _check_attributes(path, attributes, next(iter(shapes.values())))
    return attributes


def _check_channels(path, shapes: dict[str, tuple[int, int]]) -> None:
    missing = [name for name in CHANNELS if name not in shapes]
    if missing:
        found = ", ".join(excerpt(name, 20) for name in list(shapes)[:8])
        more = f" and {len(shapes) - 8} more" if len(shapes) > 8 else ""
        raise TreewindInputError(
            f"{path}: not a treewind wind slice: it lacks the channel(s) {', '.join(missing)}"
            f" (a slice has {' '.join(CHANNELS)}; this file has {found or 'none'}{more})."
        )
    if len({shapes[name] for name in CHANNELS}) != 1:
        sizes = ", ".join(f"{name} {shapes[name][1]} x {shapes[name][0]}" for name in CHANNELS)
        raise TreewindInputError(
            f"{path}: the channels of a slice must have one size; they have {sizes}."
        )


def _check_attributes(path, attributes: dict, shape: tuple[int, int]) -> None:
    missing = [key for key in REQUIRED_ATTRIBUTES if key not in attributes]
    if missing:
        raise TreewindInputError(
            f"{path}: lacks the attribute(s) {', '.join(missing)} that place a wind slice in"
            " the world; treewind simulate writes them (output.exr.slices)."
        )

    def refuse(key: str, allowed: str):
        raise TreewindInputError(
            f"{path}: attribute {key} is {excerpt(attributes[key])}; it must be {allowed}."
        )

    axis = attributes["treewind:axis"]
    if not (isinstance(axis, str) and axis in PLANE_AXES):
        refuse("treewind:axis", "x, y or z (the normal of the plane)")
    for key, index in zip(("treewind:columns", "treewind:rows"), PLANE_AXES[axis], strict=True):
        if not (isinstance(attributes[key], str) and attributes[key] == "xyz"[index]):
            refuse(key, f"'{'xyz'[index]}' for a plane normal to {axis}")
    for key in ("treewind:at", "treewind:time"):
        if not _finite_number(attributes[key]):
            refuse(key, "a finite number")
    cell = attributes["treewind:cell"]
    if not (_finite_number(cell) and cell > 0):
        refuse("treewind:cell", "a positive finite length in m")
    origin = attributes["treewind:origin"]
    if not (np.shape(origin) == (3,) and all(_finite_number(v) for v in np.ravel(origin))):
        refuse("treewind:origin", "three finite coordinates in m (x, y, z)")
    frame = attributes["treewind:frame"]
    if not (isinstance(frame, int | np.integer) and not isinstance(frame, bool) and frame >= 0):
        refuse("treewind:frame", "a whole number >= 0")
    tke = attributes.get("treewind:tke", "none")
    if not (isinstance(tke, str) and tke in TKE_SOURCES):
        refuse("treewind:tke", "'budget', 'prescribed' or 'none'")
    reach = max(abs(float(v)) for v in origin) + abs(float(attributes["treewind:at"]))
    if reach + float(cell) * (max(shape) + 1) > MAX_SLICE_EXTENT_M:
        raise TreewindInputError(
            f"{path}: the slice (origin {excerpt(origin)} m, at {attributes['treewind:at']:g}"
            f" m, {shape[1]} x {shape[0]} cells of {cell:g} m) reaches beyond"
            f" {MAX_SLICE_EXTENT_M:g} m of the world origin."
        )


def nonfinite_pixels(channels: dict[str, np.ndarray]) -> tuple[int, int]:
    """How many pixels of a slice have a velocity, and how many a k, that is NaN or
    infinite (the plots leave them blank)."""
    velocity_finite = np.logical_and.reduce([np.isfinite(channels[f"u.{c}"]) for c in "xyz"])
    k_finite = np.isfinite(channels["k"])
    return int(np.count_nonzero(~velocity_finite)), int(np.count_nonzero(~k_finite))


def _finite_number(value) -> bool:
    return (
        isinstance(value, int | float | np.integer | np.floating)
        and not isinstance(value, bool)
        and math.isfinite(value)
    )
