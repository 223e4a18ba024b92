"""`treewind analyze`: sources in, stats.json / stats.csv / compare.csv and plots out
[issue 8, §5]."""

import csv
import json
from pathlib import Path

import numpy as np

from treewind.analysis import plots
from treewind.analysis.stats import (
    METRICS,
    NOISE_BAND,
    compare,
    path_summary,
    per_path,
    stand_sheltering,
    tree_loads,
)
from treewind.analysis.tracks import Tracks, from_c3d, from_csv, from_run
from treewind.errors import TreewindInputError
from treewind.io.atomic import atomic_path
from treewind.io.run import check_output_folder


def load_source(source: str, start, end, select, trees, units) -> tuple[Tracks, dict | None]:
    """A run directory, a CSV of tracks or a C3D file; returns (tracks, run extras: the
    run, the frames used and the frames skipped, `tracks.SkippedFrames`)."""
    path = Path(source)
    if path.is_dir():
        if not (path / "cache" / "topology.npz").is_file():
            raise TreewindInputError(
                f"{path}: not a treewind run (no cache/topology.npz); give a run folder"
                " written by 'treewind simulate', a .csv of tracks or a .c3d file"
            )
        tracks, run, frames, skipped = from_run(path, start, end, select, trees)
        return tracks, {"run": run, "frames": frames, "skipped": skipped}
    suffix = path.suffix.lower()
    if suffix == ".csv":
        tracks = from_csv(path, units)
    elif suffix == ".c3d":
        tracks = from_c3d(path)
    elif not path.exists():
        raise TreewindInputError(f"{path}: no such run folder or file")
    else:
        raise TreewindInputError(
            f"{path}: unknown kind of input (allowed: a run folder, .csv, .c3d)"
        )
    keep = np.ones(len(tracks.t), dtype=bool)
    if start is not None:
        keep &= tracks.t >= start
    if end is not None:
        keep &= tracks.t <= end
    if keep.sum() < 3:
        raise TreewindInputError(f"{path}: the window holds {int(keep.sum())} sample(s)")
    tracks.t, tracks.position = tracks.t[keep], tracks.position[keep]
    return tracks, None


def _label(source: str, used: set) -> str:
    name = Path(source).name or source
    label, n = name, 2
    while label in used:
        label, n = f"{name}-{n}", n + 1
    used.add(label)
    return label


def analyze(
    sources: list[str],
    out_dir: str | Path,
    start: float | None = None,
    end: float | None = None,
    select: str = "tips",
    trees: list[int] | None = None,
    units: str = "m",
    band: tuple = NOISE_BAND,
    warn=None,
    step: float | None = None,
    plots_too: bool = True,
) -> dict:
    """Analyse `sources` (`load_source`) into `out_dir`; returns the report of
    stats.json. plots_too: also the PNG plots (about 3 s; a sweep of many runs may want
    only the numbers). Every source is read and checked before any output is written. A run's
    frames that are missing from its cache or damaged are skipped (`tracks.from_run`):
    warn(line), when given, is called with a line naming them as soon as the run is
    read, and stats.json lists them under 'frames_skipped'."""
    out = Path(out_dir)
    check_output_folder(out)
    read = []
    for source in sources:
        tracks, extras = load_source(source, start, end, select, trees, units)
        warning = extras["skipped"].warning(source) if extras is not None else None
        if warning and warn is not None:
            warn(warning)
        read.append((source, tracks, extras))
    out.mkdir(parents=True, exist_ok=True)
    used: set = set()
    report, values, loaded = {}, {}, {}
    for source, tracks, extras in read:
        label = _label(source, used)
        v = per_path(tracks, band, step)
        entry = {
            "source": str(source),
            "paths": tracks.count,
            "window_s": [float(tracks.t[0]), float(tracks.t[-1])],
            "band_hz": [float(band[0]), float(band[1])],
            "step_m": None if step is None else float(step),
            "metrics": path_summary(tracks, v),
        }
        if extras is not None:
            run, frames, skipped = extras["run"], extras["frames"], extras["skipped"]
            if skipped.warning(source):
                entry["frames_skipped"] = skipped.numbers()
            rows = tree_loads(run, frames, tracks.wind)
            entry["trees"] = rows
            entry["stand"] = stand_sheltering(rows)
            if plots_too:
                moment = np.stack([
                    np.hypot(*run.arrays(f, ("base_moment",))["base_moment"][:, :2].T)
                    for f in frames
                ])  # fmt: skip
                plots.plot_base_moments(tracks.t, moment, out / f"{label}_base_moment.png")
        if plots_too:
            plots.plot_paths(tracks, v["length"], out / f"{label}_paths.png")
        report[label], values[label], loaded[label] = entry, v, tracks
    if plots_too:
        plots.plot_metric_histograms(values, METRICS, out / "metrics_histograms.png")
        plots.plot_tip_spectrum(loaded, out / "tip_spectrum.png")
    labels = list(report)
    if len(labels) >= 2:
        first = labels[0]
        report["comparisons"] = {
            f"{other} - {first}": compare(values[first], values[other]) for other in labels[1:]
        }
    _write_json(out / "stats.json", report)
    _write_csv(out / "stats.csv", report, labels)
    if "comparisons" in report:
        with atomic_path(out / "compare.csv") as tmp, tmp.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["comparison", "metric", "a", "b", "difference", "ci_low", "ci_high"])
            for name, rows in report["comparisons"].items():
                for r in rows:
                    w.writerow([name, r["metric"], r["a"], r["b"], r["difference"],
                                r["ci_low"], r["ci_high"]])  # fmt: skip
    return report


def _write_json(path: Path, report: dict) -> None:
    def clean(x):
        if isinstance(x, dict):
            return {str(k): clean(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [clean(v) for v in x]
        if isinstance(x, float | np.floating):
            return None if not np.isfinite(x) else float(x)
        if isinstance(x, np.integer):
            return int(x)
        return x

    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(clean(report), indent=2))


def _write_csv(path: Path, report: dict, labels: list[str]) -> None:
    """One row per source and tree (tree 'all' for the whole source): the median and
    95% interval of each metric, and the tree's loads when from a run."""
    load_keys = []
    for label in labels:
        for row in report[label].get("trees", []):
            load_keys = [k for k in row if k != "tree"]
            break
    header = ["source", "tree", "paths"]
    for m in METRICS:
        header += [f"{m}_median", f"{m}_ci_low", f"{m}_ci_high"]
    header += load_keys
    with atomic_path(path) as tmp, tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for label in labels:
            entry = report[label]
            groups = [("all", entry["metrics"]["all"])] + list(entry["metrics"]["trees"].items())
            loads = {r["tree"]: r for r in entry.get("trees", [])}
            for tree, summary in groups:
                row = [label, tree, summary[METRICS[0]]["n"]]
                for m in METRICS:
                    s = summary[m]
                    row += [s["median"], s["ci_low"], s["ci_high"]]
                if tree != "all" and tree in loads:
                    row += [loads[tree][k] for k in load_keys]
                else:
                    row += [""] * len(load_keys)
                w.writerow(row)
