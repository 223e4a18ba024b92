"""The npz cache of a run [DESIGN §7] and its reader API.

Layout under the run directory:

    cache/topology.npz     static, written once (see `TOPOLOGY_KEYS`)
    cache/frame.0001.npz   one per frame, frames numbered from 1 (see `FRAME_KEYS`)
    cache/checkpoint.npz   the full state after a complete frame, for `--resume`
                           (replaced atomically; `output.checkpoint_interval`)

Every file is written under a temporary name and renamed into place, so a crash leaves
only complete files. Reading:

    run = open_run("out/demo")
    run.topology["segment_parent"]        # static arrays
    len(run)                              # frames written
    frame = run[1]                        # dict of arrays of frame 1 (loaded lazily)
    for frame in run: ...
"""

import json
import os
import re
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from treewind.errors import TreewindInputError
from treewind.io.atomic import atomic_path

#: Static arrays of topology.npz, with shape, dtype and unit (m segments, l leaves, t trees).
TOPOLOGY_KEYS = {
    "tree_first": "(t + 1,) int64: segments of tree j are tree_first[j]..tree_first[j+1]-1",
    "segment_parent": "(m,) int64: parent segment, -1 at each tree's root",
    "segment_tree": "(m,) int64: tree of each segment",
    "segment_rest_offset": "(m, 3) float64, m: base in the parent's frame (world for roots)",
    "segment_rest_rotation": "(m, 4) float64: unit quaternion (w,x,y,z) to the parent frame",
    "segment_rest_base": "(m, 3) float64, m: world base at rest",
    "segment_rest_tip": "(m, 3) float64, m: world tip at rest",
    "segment_length": "(m,) float64, m",
    "segment_radius_base": "(m,) float64, m",
    "segment_radius_tip": "(m,) float64, m",
    "segment_order": "(m,) int32: branch order, trunk 0",
    "segment_leaf_area": "(m,) float64, m^2",
    "tip_segments": "(k,) int64: segments with no children (the branch tips)",
    "leaf_segment": "(l,) int64: segment holding each leaf (global index)",
    "leaf_offset": "(l, 3) float64, m: leaf centre in its segment's frame",
    "leaf_rotation": "(l, 4) float64: leaf frame to segment frame",
    "leaf_size": "(l, 2) float64, m: (length, width)",
    "tree_position": "(t, 3) float64, m: base of each tree",
    "tree_rotation": "(t,) float64, rad: rotation of each tree about z",
    "tree_first_frequency": "(t,) float64, Hz: each tree's lowest mode (inverse iteration)",
    "fps": "() float64, frames per second",
}

#: Arrays of each frame.NNNN.npz.
FRAME_KEYS = {
    "frame": "() int64: frame number, from 1",
    "time": "() float64, s: simulated time at the end of the frame",
    "joint_rotation": "(m, 4) float32: joint quaternion, rotation from rest",
    "segment_base": "(m, 3) float32, m: world base",
    "segment_tip": "(m, 3) float32, m: world tip",
    "tip_position": "(k, 3) float32, m: world positions of the tip segments' tips",
    "tip_wind": "(k, 3) float32, m/s: the resolved wind at the tip segments (the"
    " sheltered mean wind of the exchange, before the synthesised turbulence)",
    "segment_tke": "(m,) float32, m^2/s^2: tke driving each segment",
    "segment_drag": "(m, 3) float32, N: drag force on each segment",
    "base_moment": "(t, 3) float64, N m: load moment about each tree's base",
    "base_shear": "(t, 3) float64, N: load force at each tree's base",
    "peak_base_moment": "(t,) float64, N m: largest |bending moment| over the frame",
}

_FRAME_NAME = re.compile(r"^frame\.(\d{4,})\.npz$")


def frame_path(run_dir: str | os.PathLike, index: int) -> Path:
    return Path(run_dir) / "cache" / f"frame.{index:04d}.npz"


def write_topology(run_dir: str | os.PathLike, arrays: dict) -> Path:
    missing = set(TOPOLOGY_KEYS) - set(arrays)
    if missing:
        raise ValueError(f"topology lacks {sorted(missing)}")
    path = Path(run_dir) / "cache" / "topology.npz"
    with atomic_path(path) as tmp:
        _savez_deflated(tmp, arrays, TOPOLOGY_LEVEL)
    return path


#: zlib level of topology.npz's compressible members.
TOPOLOGY_LEVEL = 1


def _savez_deflated(path, arrays: dict, level: int) -> None:
    """A file np.load reads as np.savez_compressed's (one .npy member per array), with
    each member deflated at zlib `level` only when a probe of its first 64 kB shrinks
    by 10% or more, stored otherwise. Most of the 18-tree stand's 43 MB (leaf offsets and
    rotations, rest poses) are float64 noise to zlib: np.savez_compressed spent 2.8 s on
    it for a 28.6 MB file, this 0.48 s for 30.1 MB."""
    with zipfile.ZipFile(path, "w") as archive:
        for key, value in arrays.items():
            array = np.asanyarray(value)
            probe = np.ascontiguousarray(array).view(np.uint8).reshape(-1)[: 1 << 16].tobytes()
            deflate = probe and len(zlib.compress(probe, level)) <= 0.9 * len(probe)
            # a member opened by name takes the archive's compression and level
            archive.compression = zipfile.ZIP_DEFLATED if deflate else zipfile.ZIP_STORED
            archive.compresslevel = level if deflate else None
            with archive.open(f"{key}.npy", "w", force_zip64=True) as stream:
                np.lib.format.write_array(stream, array, allow_pickle=False)


def write_frame(run_dir: str | os.PathLike, index: int, arrays: dict) -> Path:
    missing = set(FRAME_KEYS) - set(arrays)
    if missing:
        raise ValueError(f"frame lacks {sorted(missing)}")
    path = frame_path(run_dir, index)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)
    return path


def write_checkpoint(run_dir: str | os.PathLike, frame: int, state: dict) -> Path:
    path = Path(run_dir) / "cache" / "checkpoint.npz"
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, checkpoint_frame=np.int64(frame), **state)
    return path


def read_checkpoint(run_dir: str | os.PathLike) -> tuple[int, dict] | None:
    path = Path(run_dir) / "cache" / "checkpoint.npz"
    if not path.is_file():
        return None
    with np.load(path) as data:
        state = {k: data[k] for k in data.files if k != "checkpoint_frame"}
        return int(data["checkpoint_frame"]), state


def frames_on_disk(run_dir: str | os.PathLike) -> list[int]:
    """Frame numbers with a complete file, ascending."""
    cache = Path(run_dir) / "cache"
    if not cache.is_dir():
        return []
    numbers = [int(m.group(1)) for p in cache.iterdir() if (m := _FRAME_NAME.match(p.name))]
    return sorted(numbers)


class Run:
    """A run directory opened for reading; frames load lazily, one file each."""

    def __init__(self, run_dir: str | os.PathLike):
        self.dir = Path(run_dir)
        topology = self.dir / "cache" / "topology.npz"
        if not topology.is_file():
            raise TreewindInputError(f"{self.dir}: not a treewind run (no cache/topology.npz).")
        with np.load(topology) as data:
            self.topology = {k: data[k] for k in data.files}
        info = self.dir / "run.json"
        self.info = json.loads(info.read_text()) if info.is_file() else {}
        self.frame_numbers = frames_on_disk(self.dir)

    def __len__(self) -> int:
        return len(self.frame_numbers)

    def __getitem__(self, frame: int) -> dict[str, np.ndarray]:
        """The arrays of frame `frame` (numbered from 1, as the files)."""
        path = frame_path(self.dir, frame)
        if not path.is_file():
            raise KeyError(
                f"{self.dir}: no frame {frame} (frames on disk:"
                f" {self.frame_numbers[:1]}..{self.frame_numbers[-1:]})"
            )
        with np.load(path) as data:
            return {k: data[k] for k in data.files}

    def arrays(self, frame: int, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
        """Only the arrays `keys` of frame `frame` (the others are not read)."""
        path = frame_path(self.dir, frame)
        if not path.is_file():
            return self[frame]  # the error message of a missing frame
        with np.load(path) as data:
            return {k: data[k] for k in keys}

    def __iter__(self) -> Iterator[dict[str, np.ndarray]]:
        for number in self.frame_numbers:
            yield self[number]

    @property
    def fps(self) -> float:
        return float(self.topology["fps"])


def open_run(run_dir: str | os.PathLike) -> Run:
    """Open a run directory written by `treewind simulate`."""
    return Run(run_dir)
