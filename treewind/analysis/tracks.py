"""Motion tracks to analyse [issue 8, §1]: branch-tip paths from a run's cache, or
recorded tracks from a CSV file or a C3D motion-capture file.

A `Tracks` holds k paths sampled at common times: positions (T, k, 3) m and t (T,) s,
with the tree of each path (k,) (-1 for recorded tracks), their names, and the mean
wind direction (3,) (the plane normal to it is where planar metrics are computed).
"""

import csv
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from treewind.errors import TreewindInputError
from treewind.io.cache import Run, open_run

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}


@dataclass
class Tracks:
    source: str
    t: np.ndarray  #: (T,) s
    position: np.ndarray  #: (T, k, 3) m
    tree: np.ndarray  #: (k,) int, -1 when not from a run
    names: list[str]
    wind: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))

    @property
    def count(self) -> int:
        return int(self.position.shape[1])


def run_wind_direction(run: Run) -> np.ndarray:
    """Unit mean-wind direction of a run (from its resolved config), (3,)."""
    path = run.dir / "config.resolved.yaml"
    direction = 0.0
    if path.is_file():
        data = yaml.safe_load(path.read_text()) or {}
        direction = float((data.get("wind") or {}).get("direction", 0.0))
    a = np.radians(direction)
    return np.array([np.cos(a), np.sin(a), 0.0])


def select_segments(run: Run, select: str, trees: list[int] | None) -> np.ndarray:
    """Global segment indices: 'tips' (no children), 'order:N' (branch order N),
    'above:H' (tip above H m at rest) or 'all'; restricted to `trees` when given."""
    topo = run.topology
    if select == "tips":
        chosen = topo["tip_segments"]
    elif select == "all":
        chosen = np.arange(len(topo["segment_parent"]))
    elif select.startswith("above:"):
        try:
            height = float(select.split(":", 1)[1])
        except ValueError:
            raise TreewindInputError(
                f"--select {select!r}: the height must be a number of metres, e.g. above:6"
            ) from None
        chosen = np.flatnonzero(topo["segment_rest_tip"][:, 2] > height)
    elif select.startswith("order:"):
        try:
            order = int(select.split(":", 1)[1])
        except ValueError:
            raise TreewindInputError(
                f"--select {select!r}: the order must be an integer, e.g. order:2"
            ) from None
        chosen = np.flatnonzero(topo["segment_order"] == order)
    else:
        raise TreewindInputError(
            f"--select {select!r}: allowed values are tips, all, order:N (N the branch"
            " order) and above:H (segments whose tip is above H m at rest)"
        )
    if trees is not None:
        count = len(topo["tree_first"]) - 1
        bad = [t for t in trees if not 0 <= t < count]
        if bad:
            raise TreewindInputError(
                f"{run.dir}: no tree {bad[0]} (the run has trees 0..{count - 1})"
            )
        chosen = chosen[np.isin(topo["segment_tree"][chosen], trees)]
    return np.asarray(chosen, dtype=np.int64)


def from_run(
    run_dir: str | Path,
    start: float | None = None,
    end: float | None = None,
    select: str = "tips",
    trees: list[int] | None = None,
) -> tuple[Tracks, Run, np.ndarray]:
    """The tip paths of a run in the window [start, end] s (default: from 100 frames
    or half the run, whichever is shorter, to the end: the spin-up is skipped).
    Returns (tracks, run, frame numbers used)."""
    run = open_run(run_dir)
    frames = run.frame_numbers
    if not frames:
        raise TreewindInputError(f"{run.dir}: the run has no frames yet")
    times = np.array([float(run[f]["time"]) for f in frames])
    fps = float(run.topology["fps"])
    if start is None:
        start = min(100, len(frames) // 2) / fps
    end = times[-1] if end is None else end
    keep = (times >= start - 1e-9) & (times <= end + 1e-9)
    if keep.sum() < 3:
        raise TreewindInputError(
            f"{run.dir}: the window {start:g}-{end:g} s holds {int(keep.sum())} frame(s);"
            f" the run spans {times[0]:g}-{times[-1]:g} s. Give --start/--end inside it."
        )
    used = [f for f, k in zip(frames, keep, strict=True) if k]
    segments = select_segments(run, select, trees)
    if segments.size == 0:
        raise TreewindInputError(f"{run.dir}: the selection {select!r} holds no segment")
    position = np.stack([run[f]["segment_tip"][segments] for f in used]).astype(np.float64)
    tracks = Tracks(
        source=str(run.dir),
        t=times[keep],
        position=position,
        tree=run.topology["segment_tree"][segments].astype(np.int64),
        names=[f"segment{s}" for s in segments],
        wind=run_wind_direction(run),
    )
    return tracks, run, np.array(used)


def from_csv(path: str | Path, units: str = "m") -> Tracks:
    """Recorded tracks from a CSV with the header `track, t, x, y, z` (t in s, positions
    in `units`); every track must have the same times."""
    path = Path(path)
    if units not in UNITS:
        raise TreewindInputError(f"--units {units!r}: allowed values are {', '.join(UNITS)}")
    try:
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            missing = {"track", "t", "x", "y", "z"} - set(reader.fieldnames or [])
            if missing:
                raise TreewindInputError(
                    f"{path}: the CSV needs the columns track, t, x, y, z (missing:"
                    f" {', '.join(sorted(missing))})"
                )
            rows: dict[str, list] = {}
            for number, row in enumerate(reader, start=2):
                try:
                    values = [float(row[k]) for k in ("t", "x", "y", "z")]
                except (TypeError, ValueError):
                    raise TreewindInputError(
                        f"{path}:{number}: t, x, y and z must be numbers"
                    ) from None
                rows.setdefault(row["track"], []).append(values)
    except FileNotFoundError:
        raise TreewindInputError(f"{path}: no such file") from None
    if not rows:
        raise TreewindInputError(f"{path}: no tracks in the file")
    names = sorted(rows)
    arrays = [np.array(sorted(rows[n])) for n in names]
    t = arrays[0][:, 0]
    for name, a in zip(names, arrays, strict=True):
        if len(a) != len(t) or not np.allclose(a[:, 0], t):
            raise TreewindInputError(
                f"{path}: track {name!r} is sampled at other times than {names[0]!r};"
                " every track must share the same times"
            )
    position = np.stack([a[:, 1:] for a in arrays], axis=1) * UNITS[units]
    return Tracks(str(path), t, position, np.full(len(names), -1), names)


def from_c3d(path: str | Path) -> Tracks:
    """Markers of a C3D motion-capture file as tracks (the file's units, mm by default,
    converted to m; frames where a marker is missing are dropped for all)."""
    import c3d

    path = Path(path)
    try:
        with path.open("rb") as f, warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "no analog data": fine here
            reader = c3d.Reader(f)
            rate = float(reader.point_rate)
            units = reader.get("POINT:UNITS")
            unit = units.string_value.strip().lower() if units is not None else "mm"
            labels = [label.strip() for label in reader.point_labels]
            frames = [points.copy() for _, points, _ in reader.read_frames()]
    except FileNotFoundError:
        raise TreewindInputError(f"{path}: no such file") from None
    except Exception as exc:  # the reader raises bare errors on corrupt files
        raise TreewindInputError(f"{path}: not a readable C3D file ({exc})") from None
    if not frames:
        raise TreewindInputError(f"{path}: the C3D file holds no frames")
    data = np.stack(frames)  # (T, k, 5): x, y, z, residual, cameras
    valid = np.all(data[:, :, 3] >= 0, axis=1)
    position = data[valid, :, :3] * UNITS.get(unit, 0.001)
    t = np.flatnonzero(valid) / rate
    return Tracks(str(path), t, position, np.full(position.shape[1], -1), labels)
