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

Every read is checked before its data is loaded (`load_npz`): a truncated, emptied or
overwritten file, a missing array, an array of another shape or dtype than the run's
topology gives it (`TOPOLOGY_LAYOUT`, `FRAME_LAYOUT`), or a header declaring more
bytes than the file holds raises `TreewindInputError` naming the file and what is
wrong, never a traceback from numpy or zipfile, and never a runaway allocation.
"""

import contextlib
import functools
import json
import math
import os
import re
import struct
import threading
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from treewind.errors import TreewindInputError, short
from treewind.io.atomic import atomic_path
from treewind.yamlio import load_yaml_file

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


#: Shape and dtype kind of each array of topology.npz and of a frame, checked on reading
#: (the same keys as TOPOLOGY_KEYS and FRAME_KEYS, which say the units). A dimension is
#: a number, a size of the run (m segments, k tips, t trees, l leaves: taken from the
#: topology's headers) or None (any length: tree_first, t + 1, is checked apart).
#: Kinds: "f" floating point (must be finite), "iu" integer.
TOPOLOGY_LAYOUT = {
    "tree_first": ((None,), "iu"),
    "segment_parent": (("m",), "iu"),
    "segment_tree": (("m",), "iu"),
    "segment_rest_offset": (("m", 3), "f"),
    "segment_rest_rotation": (("m", 4), "f"),
    "segment_rest_base": (("m", 3), "f"),
    "segment_rest_tip": (("m", 3), "f"),
    "segment_length": (("m",), "f"),
    "segment_radius_base": (("m",), "f"),
    "segment_radius_tip": (("m",), "f"),
    "segment_order": (("m",), "iu"),
    "segment_leaf_area": (("m",), "f"),
    "tip_segments": (("k",), "iu"),
    "leaf_segment": (("l",), "iu"),
    "leaf_offset": (("l", 3), "f"),
    "leaf_rotation": (("l", 4), "f"),
    "leaf_size": (("l", 2), "f"),
    "tree_position": (("t", 3), "f"),
    "tree_rotation": (("t",), "f"),
    "tree_first_frequency": (("t",), "f"),
    "fps": ((), "f"),
}
FRAME_LAYOUT = {
    "frame": ((), "iu"),
    "time": ((), "f"),
    "joint_rotation": (("m", 4), "f"),
    "segment_base": (("m", 3), "f"),
    "segment_tip": (("m", 3), "f"),
    "tip_position": (("k", 3), "f"),
    "tip_wind": (("k", 3), "f"),
    "segment_tke": (("m",), "f"),
    "segment_drag": (("m", 3), "f"),
    "base_moment": (("t", 3), "f"),
    "base_shear": (("t", 3), "f"),
    "peak_base_moment": (("t",), "f"),
}
#: what each size of a layout counts, for messages
SIZE_NAMES = {"m": "segments", "k": "branch tips", "t": "trees", "l": "leaves"}

#: Deflate expands a member at most ~1032 times (RFC 1951: a 258-byte match in a few
#: bits), so no honest member of an npz declares more; with the stored members'
#: sizes bounded by the file's, this bounds what reading a file can allocate.
MAX_DEFLATE_RATIO = 1032

_FRAME_NAME = re.compile(r"^frame\.(\d{4,})\.npz$")

#: How to write a damaged cache file again: resuming rewrites the topology and redoes
#: damaged or missing frames (`Simulation.resume_point`).
REPAIR = (
    "Write it again with 'treewind simulate {run}/config.resolved.yaml -o {run} --resume'"
    " (the frames on disk are kept)."
)


# --- reading npz files, checked ----------------------------------------------------------


def load_npz(
    path: str | os.PathLike,
    layout: dict | None,
    sizes: dict | None = None,
    finite: bool = False,
    advice: str = "",
) -> dict[str, np.ndarray]:
    """The arrays of the npz file `path` named by `layout` ({key: (shape, kinds)}, as
    TOPOLOGY_LAYOUT; a spec of None: any shape and dtype; layout None: every array).

    Checked before any array data is read: the file is a zip archive, each key is a
    member, its npy header is readable, it holds no Python objects, its dtype kind and
    shape fit the spec (named dimensions are `sizes`; one not given is taken from the
    first array that has it and must agree in the others), and the bytes the header
    declares are the member's and within what the file can hold (MAX_DEFLATE_RATIO).
    Then the data is read (a truncated member, a bad CRC or bad deflate data are caught
    there), and with `finite`, floating-point arrays must hold no NaN or infinity.

    Raises TreewindInputError naming `path` and the problem, followed by `advice`.
    """
    path = Path(path)
    with _named_errors(path, advice), zipfile.ZipFile(_nonempty(path)) as archive:
        members = _checked_members(archive, path, layout, sizes)
        arrays = {}
        for key, member in members.items():
            arrays[key] = _read_member(key, archive, member)
            if finite and arrays[key].dtype.kind == "f":
                _check_finite(key, arrays[key])
    return arrays


def npz_problem(
    path: str | os.PathLike, layout: dict, sizes: dict | None = None, whole: bool = False
) -> str | None:
    """What is wrong with the npz file `path` for `layout` at `sizes`, or None. From
    its zip directory and its arrays' headers alone (no data is read), or with `whole`
    every member's bytes too, against the CRC-32 its zip entry records (a frame
    damaged inside, its headers intact: 1.3 ms for a 250 kB frame of the demo aspen)."""
    path = Path(path)
    try:
        with _named_errors(path, ""), zipfile.ZipFile(_nonempty(path)) as archive:
            _checked_members(archive, path, layout, sizes)
            if whole and (bad := archive.testzip()) is not None:
                raise _Damage(f"{_short(bad, 80)} fails its CRC check (damaged inside)")
    except TreewindInputError as exc:
        return str(exc)
    return None


class _Damage(Exception):
    """What is wrong with the npz file being read, without its path (`_named_errors`
    adds the path and the advice)."""


#: what zipfile, zlib and numpy raise on a damaged file
_READ_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, ValueError, struct.error,
                NotImplementedError, RuntimeError)  # fmt: skip


@contextlib.contextmanager
def _named_errors(path: Path, advice: str):
    """Turn a `_Damage` and what zipfile, zlib, numpy or the OS raise while reading
    `path` into one TreewindInputError naming it (the reason shortened to a line)."""
    try:
        yield
    except FileNotFoundError:
        raise TreewindInputError(f"{path}: no such file. {advice}".strip()) from None
    except _Damage as exc:
        raise TreewindInputError(f"{path}: {exc}. {advice}".strip()) from None
    except OSError as exc:
        reason = _short(exc.strerror or str(exc))
        raise TreewindInputError(f"{path}: cannot be read ({reason}). {advice}".strip()) from None
    except _READ_ERRORS as exc:
        reason = _short(str(exc) or type(exc).__name__)
        problem = f"not a readable npz file: truncated or overwritten ({reason})"
        raise TreewindInputError(f"{path}: {problem}. {advice}".strip()) from None


def _short(text: str, limit: int = 160) -> str:
    """`text` on one line of at most `limit` characters."""
    line = " ".join(text.split())
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _nonempty(path: Path) -> Path:
    if path.stat().st_size == 0:
        raise _Damage("the file is empty (0 bytes): truncated")
    return path


def _checked_members(archive: zipfile.ZipFile, path: Path, layout, sizes) -> dict:
    """{key: member} of the arrays `layout` names (None: all), each checked from its
    header (`_check_header`) before any data is read."""
    members = {i.filename[:-4]: i for i in archive.infolist() if i.filename.endswith(".npy")}
    keys = list(members) if layout is None else list(layout)
    missing = [k for k in keys if k not in members]
    if missing:
        held = ", ".join(short(m, 40) for m in sorted(members)[:6]) or "nothing"
        held += f" and {len(members) - 6} more" if len(members) > 6 else ""
        raise _Damage(f"it lacks the array {missing[0]!r} (it holds {held})")
    known, file_bytes = dict(sizes or {}), path.stat().st_size
    for key in keys:
        spec = None if layout is None else layout[key]
        _check_header(key, archive, members[key], file_bytes, spec, known)
    return {key: members[key] for key in keys}


#: numpy parses an npy header with ast.literal_eval, which CPython 3.11 cannot run in two
#: threads at once: "SystemError: AST constructor recursion depth mismatch", seen when the
#: glTF writer's thread pool loaded frames (the clean-clone suite, 1 run in 4). Headers
#: are parsed one at a time; the arrays' bytes are still read in parallel.
_HEADER_LOCK = threading.Lock()


def _read_header(key: str, stream) -> tuple[tuple, bool, np.dtype]:
    """(shape, fortran_order, dtype) of the npy member open in `stream`, which is left
    at the first byte of the data."""
    with _HEADER_LOCK:
        version = np.lib.format.read_magic(stream)
        if version not in ((1, 0), (2, 0)):
            raise _Damage(f"{key} has an npy header of version {version}, not 1.0 or 2.0")
        read = np.lib.format.read_array_header_1_0 if version == (1, 0) else (
            np.lib.format.read_array_header_2_0)  # fmt: skip
        return read(stream)


def _read_member(key: str, archive, member) -> np.ndarray:
    """The array of a member `_check_header` passed: its header (`_read_header`), then its
    bytes, read to the member's end (where zipfile checks the CRC-32)."""
    with archive.open(member) as stream:
        shape, fortran, dtype = _read_header(key, stream)
        count = math.prod(shape)
        data = stream.read(count * dtype.itemsize)
        if len(data) != count * dtype.itemsize or stream.read(1):
            raise _Damage(f"{key} holds other than the {count * dtype.itemsize:,} bytes declared")
    array = np.empty(count, dtype=dtype)  # writable, as np.load's
    array[:] = np.frombuffer(data, dtype=dtype, count=count)
    return array.reshape(shape, order="F" if fortran else "C")


def _check_header(key, archive, member, file_bytes: int, spec, known: dict) -> None:
    """The array `key` as its npy header declares it: no Python objects; the bytes
    declared are the member's, which the file can hold; the dtype kind and shape of
    `spec` at the sizes `known` (a named size not yet known is taken from here)."""
    with archive.open(member) as stream:
        shape, _, dtype = _read_header(key, stream)
        declared = stream.tell() + math.prod(shape) * dtype.itemsize
    if dtype.hasobject:
        raise _Damage(f"{key} holds pickled Python objects, which a cache never does")
    if declared != member.file_size:
        raise _Damage(
            f"the header of {key} declares {declared:,} bytes, the member holds"
            f" {member.file_size:,}"
        )
    ratio = 1 if member.compress_type == zipfile.ZIP_STORED else MAX_DEFLATE_RATIO
    if member.compress_size > file_bytes or member.file_size > ratio * member.compress_size + 1024:
        raise _Damage(f"{key} declares {member.file_size:,} bytes, more than the file can hold")
    if spec is None:
        return
    dims, kinds = spec
    if dtype.kind not in kinds:
        wanted = "floating-point" if kinds == "f" else "integer"
        raise _Damage(f"{key} holds {dtype} values, not {wanted} ones")
    if len(shape) != len(dims) or not all(
        _fits(d, n, known) for d, n in zip(dims, shape, strict=True)
    ):
        raise _Damage(f"{key} has the shape {shape}, {_expected(dims, known)}")


def _fits(dim, length: int, known: dict) -> bool:
    """Whether an array dimension of `length` is the spec's `dim` (None: any; a name:
    the size `known` gives it, or, not yet known, this length from now on)."""
    if dim is None:
        return True
    if isinstance(dim, str):
        return known.setdefault(dim, length) == length
    return dim == length


def _expected(dims: tuple, known: dict) -> str:
    """'not (28, 3): this run has 28 segments': the shape `dims` at the sizes known."""
    shown = ", ".join("any" if d is None else str(known.get(d, d)) for d in dims)
    named = [f"{known[d]:,} {SIZE_NAMES.get(d, d)}" for d in dims if d in known]
    text = f"not ({shown}{',' if len(dims) == 1 else ''})"
    return f"{text}: this run has {', '.join(named)}" if named else text


def _check_finite(key: str, array: np.ndarray) -> None:
    bad = ~np.isfinite(array)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        at = f" (the first at index {where})" if where else ""
        raise _Damage(f"{key} holds NaN or infinite values{at}")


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


def read_checkpoint(
    run_dir: str | os.PathLike, layout: dict | None = None
) -> tuple[int, dict] | None:
    """(the frame the checkpoint follows, its state arrays), or None without one.

    layout: the state's arrays with their shapes and dtype kinds (`load_npz`; named
    sizes, such as a particle count, are taken from the file); None: every array as
    stored. Raises TreewindInputError naming the file when it is damaged, lacks an
    array of `layout`, has one of another shape or dtype, or no frame number >= 1."""
    path = Path(run_dir) / "cache" / "checkpoint.npz"
    if not path.is_file():
        return None
    frame_spec = {"checkpoint_frame": ((), "iu")}
    arrays = load_npz(path, None if layout is None else {**frame_spec, **layout})
    frame = arrays.pop("checkpoint_frame", None)
    if frame is None or frame.shape != () or frame.dtype.kind not in "iu" or frame < 1:
        raise TreewindInputError(
            f"{path}: no frame number >= 1 in checkpoint_frame (got"
            f" {_short(repr(frame), 40)}); it is damaged."
        )
    return int(frame), arrays


def frames_on_disk(run_dir: str | os.PathLike) -> list[int]:
    """Frame numbers with a file in cache/, ascending (a folder of a frame's name is not
    a frame; frame.0005.npz and frame.00005.npz are one frame, 5)."""
    cache = Path(run_dir) / "cache"
    if not cache.is_dir():
        return []
    numbers = {
        int(m.group(1)) for p in cache.iterdir() if (m := _FRAME_NAME.match(p.name)) and p.is_file()
    }
    return sorted(numbers)


def cache_gaps(numbers: list[int], every: int, low: int = 1, high: int | None = None) -> list:
    """[(first, last), ...]: the runs of frames from `low` to `high` (default: the last
    of `numbers`) that a cache written every `every` frames holds and `numbers` (the
    frames on disk, ascending) lacks; a run of frames first, first + every, ... last.
    Bounded by the count of `numbers`, however large a frame number."""
    high = (numbers[-1] if numbers else 0) if high is None else high
    gaps, previous = [], low - 1
    for n in [n for n in numbers if low <= n <= high] + [high + 1]:
        first, last = (previous // every + 1) * every, (n - 1) // every * every
        if first <= last:
            gaps.append((first, last))
        previous = n
    return gaps


def missing_frames(run: "Run") -> str | None:
    """'frames 5, 9 missing from cache/ (written every 2 frames)': the frames between the
    run's first and last cached ones that its schedule (output.cache.every of its
    resolved config) wrote and that are not on disk, or None."""
    numbers = run.frame_numbers
    if not numbers:
        return None
    every = int(run.resolved_number("output.cache.every", 1, integer=True))
    gaps = cache_gaps(numbers, every, numbers[0], numbers[-1])
    if not gaps:
        return None
    schedule = f" (written every {every} frames)" if every > 1 else ""
    return f"{describe_frames(gaps)} missing from cache/{schedule}"


def describe_frames(runs: list, most: int = 8) -> str:
    """'frame 5', 'frames 5, 9, 12-20': the runs (first, last) of frames, the first
    `most` of them."""
    parts = [str(a) if a == b else f"{a}-{b}" for a, b in runs[:most]]
    if len(runs) > most:
        parts.append(f"... ({len(runs) - most} more runs)")
    single = len(runs) == 1 and runs[0][0] == runs[0][1]
    return ("frame " if single else "frames ") + ", ".join(parts)


def consecutive_runs(numbers: list[int]) -> list:
    """[(first, last), ...] of the runs of consecutive numbers in `numbers` (ascending)."""
    runs: list = []
    for n in numbers:
        if runs and n == runs[-1][1] + 1:
            runs[-1] = (runs[-1][0], n)
        else:
            runs.append((n, n))
    return runs


class Run:
    """A run directory opened for reading; frames load lazily, one file each.

    Opening reads and checks cache/topology.npz (`load_npz` with TOPOLOGY_LAYOUT, then
    `_check_topology`: every index in range); each frame is checked against the
    topology's sizes as it is read (FRAME_LAYOUT, finite, its number and time those
    of its file name). A damaged file raises TreewindInputError naming it.
    run.json and config.resolved.yaml are read only when asked for (`info`,
    `resolved_config`): a damaged run.json does not stop the reading of the frames.
    """

    def __init__(self, run_dir: str | os.PathLike):
        self.dir = Path(run_dir)
        topology = self.dir / "cache" / "topology.npz"
        if not topology.is_file():
            raise TreewindInputError(f"{self.dir}: not a treewind run (no cache/topology.npz).")
        self.repair = REPAIR.format(run=self.dir)
        self.topology = load_npz(topology, TOPOLOGY_LAYOUT, finite=True, advice=self.repair)
        _check_topology(topology, self.topology, self.repair)
        self.sizes = topology_sizes(self.topology)
        self.frame_numbers = frames_on_disk(self.dir)

    @functools.cached_property
    def info(self) -> dict:
        """run.json ({} when absent); TreewindInputError when it is not a JSON object."""
        path = self.dir / "run.json"
        if not path.is_file():
            return {}
        try:
            info = json.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise TreewindInputError(
                f"{path}: not valid JSON, truncated or overwritten ({_short(str(exc))})."
                " It is the run's record (versions, status); 'treewind simulate ... --resume'"
                " writes it again."
            ) from None
        if not isinstance(info, dict):
            raise TreewindInputError(f"{path}: holds a JSON {type(info).__name__}, not an object.")
        return info

    @functools.cached_property
    def resolved_config(self) -> dict:
        """config.resolved.yaml as a mapping ({} when absent); TreewindInputError when
        it is not YAML or not a mapping."""
        path = self.dir / "config.resolved.yaml"
        if not path.is_file():
            return {}
        data = load_yaml_file(path, TreewindInputError, "run's resolved config")
        if data is not None and not isinstance(data, dict):
            raise TreewindInputError(f"{path}: holds a {type(data).__name__}, not a mapping.")
        return data or {}

    def resolved_number(self, dotted: str, default: float, integer: bool = False) -> float:
        """The number at `dotted` (e.g. 'wind.direction') of config.resolved.yaml, or
        `default` when the file or the key is absent; it must be finite (an integer
        >= 1 with `integer`)."""
        value = self.resolved_config
        for part in dotted.split("."):
            value = value.get(part) if isinstance(value, dict) else None
        if value is None:
            return default
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        ok = ok and math.isfinite(value) and (not integer or (value == int(value) and value >= 1))
        if not ok:
            wanted = "an integer >= 1" if integer else "a finite number"
            raise TreewindInputError(
                f"{self.dir / 'config.resolved.yaml'}: {dotted} is"
                f" {_short(repr(value), 40)}, not {wanted}."
            )
        return int(value) if integer else float(value)

    def __len__(self) -> int:
        return len(self.frame_numbers)

    def __getitem__(self, frame: int) -> dict[str, np.ndarray]:
        """The arrays of frame `frame` (numbered from 1, as the files), all of FRAME_KEYS."""
        return self.arrays(frame, tuple(FRAME_LAYOUT))

    def arrays(self, frame: int, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
        """Only the arrays `keys` of frame `frame` (the others are not read), checked."""
        path = frame_path(self.dir, frame)
        if not path.is_file():
            held = describe_frames(consecutive_runs(self.frame_numbers)) if self else "none"
            raise TreewindInputError(f"{self.dir}: no frame {frame} in cache/ (on disk: {held}).")
        layout = {k: FRAME_LAYOUT.get(k) for k in keys}
        arrays = load_npz(path, layout, self.sizes, finite=True, advice=self.repair)
        self._check_numbering(path, frame, arrays)
        return arrays

    def _check_numbering(self, path: Path, frame: int, arrays: dict) -> None:
        """A frame holds the number and time of its file name: one copied or renamed
        over another is damaged."""
        if "frame" in arrays and int(arrays["frame"]) != frame:
            raise TreewindInputError(
                f"{path}: holds frame {int(arrays['frame'])}, not {frame} (copied or renamed"
                f" over it). {self.repair}"
            )
        if "time" in arrays and not math.isclose(float(arrays["time"]), frame / self.fps,
                                                 rel_tol=1e-9, abs_tol=1e-9):  # fmt: skip
            raise TreewindInputError(
                f"{path}: its time is {float(arrays['time']):.6g} s, not frame {frame} at"
                f" {self.fps:g} frames per second ({frame / self.fps:.6g} s). {self.repair}"
            )

    def problem_of_frame(self, frame: int) -> str | None:
        """What is wrong with the file of frame `frame`, from its headers (`npz_problem`)."""
        return npz_problem(frame_path(self.dir, frame), FRAME_LAYOUT, self.sizes)

    def __iter__(self) -> Iterator[dict[str, np.ndarray]]:
        for number in self.frame_numbers:
            yield self[number]

    @property
    def fps(self) -> float:
        return float(self.topology["fps"])


def topology_sizes(topology: dict) -> dict[str, int]:
    """The sizes of FRAME_LAYOUT (m, k, t, l) of a run, from its topology arrays."""
    return {
        "m": len(topology["segment_parent"]),
        "k": len(topology["tip_segments"]),
        "t": len(topology["tree_position"]),
        "l": len(topology["leaf_segment"]),
    }


def _check_topology(path: Path, topology: dict, advice: str) -> None:
    """Every index of the topology points inside it (the readers index with them):
    tree_first runs from 0 to m in t steps of at least one segment; parents are -1
    or segments; trees, tips and leaves' segments are in range; fps is positive."""
    sizes = topology_sizes(topology)
    m, t = sizes["m"], sizes["t"]

    def refuse(problem: str):
        raise TreewindInputError(f"{path}: {problem}; it is damaged. {advice}")

    first = topology["tree_first"]
    if m < 1 or t < 1:
        refuse(f"it holds {m} segments and {t} trees")
    if len(first) != t + 1 or first[0] != 0 or first[-1] != m or np.any(np.diff(first) < 1):
        refuse(f"tree_first is not 0 < ... < {m} over {t} trees")
    for key, low, high in (("segment_parent", -1, m), ("segment_tree", 0, t),
                           ("tip_segments", 0, m), ("leaf_segment", 0, m)):  # fmt: skip
        values = topology[key]
        if values.size and (values.min() < low or values.max() >= high):
            refuse(f"{key} holds values outside {low}..{high - 1}")
    if not topology["fps"] > 0:
        refuse(f"fps is {float(topology['fps']):g}, not positive")


def open_run(run_dir: str | os.PathLike) -> Run:
    """Open a run directory written by `treewind simulate`."""
    return Run(run_dir)
