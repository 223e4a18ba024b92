"""Motion tracks to analyse [issue 8, §1]: branch-tip paths from a run's cache, or
recorded tracks from a CSV file or a C3D motion-capture file.

A `Tracks` holds k paths sampled at common times: positions (T, k, 3) m and t (T,) s,
with the tree of each path (k,) (-1 for recorded tracks), their names, and the mean
wind direction (3,) (the plane normal to it is where planar metrics are computed).

Every source is checked before any metric is computed: a run's frames as the cache
reads them (`treewind.io.cache.Run`; missing or damaged frames in the window are
skipped and reported, `SkippedFrames`), a CSV row by row (`from_csv`), a C3D file's
positions finite. Times are finite and increasing, positions finite and within
MAX_COORDINATE_M of the origin.
"""

import array
import csv
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from treewind.errors import TreewindInputError, excerpt
from treewind.io.cache import (
    Run,
    cache_gaps,
    consecutive_runs,
    describe_frames,
    open_run,
)

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}

#: The most rows a tracks CSV may hold (e.g. 200 markers over 10,000 samples), checked
#: as the rows are read, before more are kept (32 bytes a row).
MAX_CSV_ROWS = 2_000_000
#: Positions (after --units) beyond this many metres from the origin, and times beyond
#: this many seconds, are refused: a typo or an overflow, not a recording of a tree.
MAX_COORDINATE_M, MAX_TIME_S = 1e6, 1e9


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
    """Unit mean-wind direction of a run (wind.direction of its resolved config, 0 deg
    when absent), (3,)."""
    a = np.radians(run.resolved_number("wind.direction", 0.0))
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
            height = math.nan
        if not math.isfinite(height):
            raise TreewindInputError(
                f"--select {excerpt(select)}: the height must be a finite number of metres,"
                " e.g. above:6"
            )
        chosen = np.flatnonzero(topo["segment_rest_tip"][:, 2] > height)
    elif select.startswith("order:"):
        try:
            order = int(select.split(":", 1)[1])
        except ValueError:
            raise TreewindInputError(
                f"--select {excerpt(select)}: the order must be an integer, e.g. order:2"
            ) from None
        chosen = np.flatnonzero(topo["segment_order"] == order)
    else:
        raise TreewindInputError(
            f"--select {excerpt(select)}: allowed values are tips, all, order:N (N the branch"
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


@dataclass
class SkippedFrames:
    """Frames in a run's window that the analysis skipped: `missing` from cache/ (runs
    (first, last) of `cache.cache_gaps`, `every` frames apart) and `damaged` ({frame:
    what is wrong with its file}); `analysed`: how many frames it read."""

    missing: list
    every: int
    damaged: dict[int, str]
    analysed: int

    def numbers(self) -> dict:
        """{'missing': [[first, last], ...], 'damaged': {frame: reason}} for stats.json."""
        return {"missing": [list(r) for r in self.missing], "damaged": self.damaged}

    def warning(self, source: str) -> str | None:
        """One line naming the skipped frames, e.g. 'out/run: frames 5, 9 missing from
        cache/; skipped them, analysed the 70 others', or None when none were."""
        parts = []
        if self.missing:
            parts.append(f"{describe_frames(self.missing)} missing from cache/")
            if self.every > 1:
                parts[-1] += f" (written every {self.every} frames)"
        if self.damaged:
            runs = consecutive_runs(sorted(self.damaged))
            parts.append(f"{describe_frames(runs)} damaged ({next(iter(self.damaged.values()))})")
        if not parts:
            return None
        return f"{source}: {' and '.join(parts)}; skipped them, analysed the {self.analysed} others"


def from_run(
    run_dir: str | Path,
    start: float | None = None,
    end: float | None = None,
    select: str = "tips",
    trees: list[int] | None = None,
) -> tuple[Tracks, Run, np.ndarray, SkippedFrames]:
    """The tip paths of a run in the window [start, end] s (default: from 100 frames
    or half the run, whichever is shorter, to the end: the spin-up is skipped).

    Frames of the window missing from cache/ (the frames output.cache.every of the
    resolved config schedules and the disk lacks) or damaged (a file the cache cannot
    read, `Run.arrays`) are skipped: the paths are the other frames', at their times.
    The metrics then see a longer step there (the spectral ones take the steps as
    even: a few skipped frames blur the band speed slightly); `SkippedFrames` names
    them for a warning. At least 3 readable frames must remain.
    Returns (tracks, run, frame numbers used, skipped frames)."""
    run = open_run(run_dir)
    frames = run.frame_numbers
    if not frames:
        raise TreewindInputError(f"{run.dir}: the run has no frames yet")
    fps, wind = run.fps, run_wind_direction(run)
    every = run.resolved_number("output.cache.every", 1, integer=True)
    if start is None:
        start = min(100, frames[-1] // 2) / fps
    end = frames[-1] / fps if end is None else end
    window = [f for f in frames if start - 1e-9 <= f / fps <= end + 1e-9]
    if len(window) < 3:
        raise TreewindInputError(
            f"{run.dir}: the window {start:g}-{end:g} s holds {len(window)} frame(s);"
            f" the run spans {frames[0] / fps:g}-{frames[-1] / fps:g} s. Give --start/--end"
            " inside it."
        )
    segments = select_segments(run, select, trees)
    if segments.size == 0:
        raise TreewindInputError(f"{run.dir}: the selection {excerpt(select)} holds no segment")
    tips, used, damaged = [], [], {}
    for number in window:
        try:
            tips.append(run[number]["segment_tip"][segments])
        except TreewindInputError as exc:  # skipped, and named in the warning
            damaged[number] = str(exc).removesuffix(run.repair).strip().rstrip(".")
            continue
        used.append(number)
    low = math.ceil(max(start * fps, 1.0) - 1e-6)  # the window's first and last frame
    high = math.floor(min(end * fps, frames[-1]) + 1e-6)
    skipped = SkippedFrames(cache_gaps(frames, every, low, high), every, damaged, len(used))
    if len(used) < 3:
        runs = describe_frames(consecutive_runs(sorted(damaged)))
        raise TreewindInputError(
            f"{run.dir}: only {len(used)} of the {len(window)} frames in the window"
            f" {start:g}-{end:g} s can be read (3 are needed); {runs} damaged, e.g."
            f" {next(iter(damaged.values()))}"
        )
    tracks = Tracks(
        source=str(run.dir),
        t=np.array(used) / fps,
        position=np.stack(tips).astype(np.float64),
        tree=run.topology["segment_tree"][segments].astype(np.int64),
        names=[f"segment{s}" for s in segments],
        wind=wind,
    )
    return tracks, run, np.array(used), skipped


#: the columns of a tracks CSV, in the order they are kept
CSV_COLUMNS = ("track", "t", "x", "y", "z")


def from_csv(path: str | Path, units: str = "m") -> Tracks:
    """Recorded tracks from a CSV with the header `track, t, x, y, z` (t in s, positions
    in `units`; other columns are ignored); every track must have the same times.

    Refused, naming the row and column: an empty file, a header without a column of
    CSV_COLUMNS, a header and no rows, a cell that is empty, not a number, NaN or
    infinite, a time beyond MAX_TIME_S or a position beyond MAX_COORDINATE_M, two
    rows of one track at one time, more than MAX_CSV_ROWS rows. Rows may come in any
    order: each track is sorted by time.
    """
    path = Path(path)
    if units not in UNITS:
        raise TreewindInputError(f"--units {units!r}: allowed values are {', '.join(UNITS)}")
    samples = _read_csv_samples(path, UNITS[units])
    if not samples:
        raise TreewindInputError(f"{path}: only a header, no rows of tracks")
    names = sorted(samples)
    arrays = [_sorted_track(path, name, samples[name]) for name in names]
    t = arrays[0][:, 0]
    for name, a in zip(names, arrays, strict=True):
        if len(a) != len(t) or not np.allclose(a[:, 0], t):
            raise TreewindInputError(
                f"{path}: track {excerpt(name)} is sampled at other times than"
                f" {excerpt(names[0])}; every track must share the same times"
            )
    position = np.stack([a[:, 1:4] for a in arrays], axis=1)
    return Tracks(str(path), t, position, np.full(len(names), -1), names)


def _read_csv_samples(path: Path, scale: float) -> dict[str, array.array]:
    """{track: flat array of (t, x, y, z in m, row number) per row} of a tracks CSV, each
    cell checked (`_cell`) as it is read."""
    samples: dict[str, array.array] = {}
    try:
        with path.open(newline="", encoding="utf-8-sig") as f:
            reader = csv.DictReader(f)
            if reader.fieldnames is None:
                raise TreewindInputError(
                    f"{path}: the file is empty; a tracks CSV starts with the header"
                    f" {','.join(CSV_COLUMNS)}"
                )
            missing = [c for c in CSV_COLUMNS if c not in reader.fieldnames]
            if missing:
                header = excerpt(",".join(map(str, reader.fieldnames)), 80)
                raise TreewindInputError(
                    f"{path}: the CSV needs the columns {', '.join(CSV_COLUMNS)} (missing:"
                    f" {', '.join(missing)}; the header is {header})"
                )
            for count, row in enumerate(reader, start=1):
                if count > MAX_CSV_ROWS:
                    raise TreewindInputError(
                        f"{path}: more than {MAX_CSV_ROWS:,} rows; split the recording"
                    )
                line = reader.line_num
                t = _cell(path, line, "t", row["t"], MAX_TIME_S, 1.0)
                x, y, z = (_cell(path, line, c, row[c], MAX_COORDINATE_M, scale) for c in "xyz")
                name = row["track"] if row["track"] is not None else ""
                samples.setdefault(name, array.array("d")).extend((t, x, y, z, line))
    except FileNotFoundError:
        raise TreewindInputError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise TreewindInputError(f"{path}: not a UTF-8 text file; a tracks CSV is text") from None
    except csv.Error as exc:
        # the reader counts a line once it is parsed: the bad one is the next
        row = reader.line_num + 1
        raise TreewindInputError(f"{path}, row {row}: not valid CSV ({exc})") from None
    return samples


def _cell(path: Path, line: int, column: str, text: str | None, bound: float, scale: float):
    """The number in `column` of CSV row `line` times `scale`: it must be there, parse
    as a number, be finite and lie within +-bound (after scaling)."""
    where = f"{path}, row {line}, column {column}"
    if text is None or not text.strip():
        raise TreewindInputError(f"{where}: empty; t, x, y and z must be numbers")
    try:
        value = float(text) * scale
    except ValueError:
        raise TreewindInputError(
            f"{where}: {excerpt(text)} is not a number; t, x, y and z must be numbers"
        ) from None
    if not math.isfinite(value):
        raise TreewindInputError(f"{where}: {excerpt(text)} is not finite; give a finite number")
    if abs(value) > bound:
        unit = "s" if column == "t" else "m"
        raise TreewindInputError(
            f"{where}: {excerpt(text)} is beyond the {bound:g} {unit} a track may reach"
        )
    return value


def _sorted_track(path: Path, name: str, flat: array.array) -> np.ndarray:
    """(n, 5) rows (t, x, y, z, row number) of one track, sorted by time; two rows at
    one time are refused, naming both."""
    rows = np.frombuffer(flat, dtype=np.float64).reshape(-1, 5)
    rows = rows[np.argsort(rows[:, 0], kind="stable")]
    same = np.flatnonzero(np.diff(rows[:, 0]) == 0)
    if same.size:
        a, b = rows[same[0]], rows[same[0] + 1]
        raise TreewindInputError(
            f"{path}, rows {int(a[4])} and {int(b[4])}: track {excerpt(name)} has two samples"
            f" at t = {a[0]:g} s; each track needs distinct times"
        )
    return rows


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
    if not (math.isfinite(rate) and rate > 0):
        raise TreewindInputError(f"{path}: the C3D point rate is {rate:g}, not a positive number")
    data = np.stack(frames)  # (T, k, 5): x, y, z, residual, cameras
    valid = np.all(data[:, :, 3] >= 0, axis=1)
    position = data[valid, :, :3] * UNITS.get(unit, 0.001)
    far = ~(np.abs(position) <= MAX_COORDINATE_M)  # NaN and infinities too
    if far.any():
        sample, marker, _ = np.argwhere(far)[0]
        raise TreewindInputError(
            f"{path}: marker {excerpt(labels[marker])} at frame"
            f" {int(np.flatnonzero(valid)[sample]) + 1} is not a finite position within"
            f" {MAX_COORDINATE_M:g} m of the origin"
        )
    t = np.flatnonzero(valid) / rate
    return Tracks(str(path), t, position, np.full(position.shape[1], -1), labels)
