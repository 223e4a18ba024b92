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
"""

import os
from pathlib import Path

import numpy as np

from treewind.io.exr import read_exr, write_exr

#: in-plane world axes (columns, rows) of a plane normal to each axis
PLANE_AXES = {"x": (1, 2), "y": (0, 2), "z": (0, 1)}
CHANNELS = ("u.x", "u.y", "u.z", "k", "eps")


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
    """Channels (name -> (rows, cols) float array) and the treewind attributes."""
    return read_exr(path)
