"""One run of a sweep, as a Dask task: simulate, analyze, summarise (`treewind sweep`).

Runs in a worker process, anywhere the run folder is visible (a shared filesystem on
a multi-machine cluster). Everything it needs travels in one plain dict, and
everything it returns is a plain dict, so any scheduler can carry them. It never
raises for a failing run: the error is returned (and the traceback written to
<run>/error.txt), so one bad run does not stop the sweep.
"""

from __future__ import annotations

import json
import threading
import time
import traceback
from pathlib import Path

#: One analysis at a time per process: matplotlib's text layout is not thread-safe, and
#: a worker with several threads runs several tasks in one process.
_PLOTTING = threading.Lock()


def run_state(run_dir: Path) -> str:
    """'complete' (simulated and analysed), 'partial' (a run to resume), or 'missing'."""
    info_path = run_dir / "run.json"
    if not info_path.is_file():
        return "missing"
    try:
        info = json.loads(info_path.read_text())
    except (OSError, ValueError):
        return "missing"
    if info.get("status") == "complete" and (run_dir / "analysis" / "stats.json").is_file():
        return "complete"
    return "partial" if (run_dir / "config.resolved.yaml").is_file() else "missing"


def run_task(task: dict) -> dict:
    """Simulate and analyze one run; return its record.

    task: name, dir (absolute), config_text, base_dir, analyze {start, end, select},
    numba_threads. Returns {name, status 'complete' | 'failed', error, seconds,
    frames, resumed, summary (flat dict of the run's analysis), worker,
    worker_peak_rss_mib}.
    """
    started = time.perf_counter()
    run_dir = Path(task["dir"])
    record = {"name": task["name"], "status": "failed", "error": None, "resumed": False}
    try:
        import numba

        if _worker_threads() > 1:
            # several runs in one process launch parallel kernels at once: only the omp
            # and tbb layers allow that (numba's own workqueue would abort the process)
            numba.config.THREADING_LAYER = "threadsafe"
        threads = max(1, min(int(task.get("numba_threads") or 1), numba.config.NUMBA_NUM_THREADS))
        numba.set_num_threads(threads)
        record["numba_threads"] = threads
        from treewind.config import results_difference
        from treewind.errors import TreewindInputError
        from treewind.simulation import Simulation
        from treewind.sweep.spec import validate_run
        from treewind.yamlio import load_yaml_file

        config = validate_run(task["config_text"], run_dir / "config.yaml", Path(task["base_dir"]))
        resolved = run_dir / "config.resolved.yaml"
        resume = run_state(run_dir) == "partial" and resolved.is_file()
        if resume:  # the same results (the sweep's folder may have been moved)
            try:
                recorded = load_yaml_file(resolved, TreewindInputError, "resolved config")
                resume = results_difference(recorded, config) is None
            except TreewindInputError:
                resume = False
        if not resume:
            _clear(run_dir)
        record["resumed"] = resume
        sim = Simulation(config, run_dir)
        record["frames"] = sim.run(resume=resume)
        from treewind.analysis.report import analyze

        options = dict(task.get("analyze") or {})
        plots_too = options.pop("plots", True)
        with _PLOTTING:
            report = analyze([str(run_dir)], run_dir / "analysis", **options, plots_too=plots_too)
        record["summary"] = summarise(next(iter(report.values())))
        record["status"] = "complete"
        (run_dir / "error.txt").unlink(missing_ok=True)
    except Exception as exc:  # a failing run is recorded; the sweep goes on
        record["error"] = f"{type(exc).__name__}: {exc}".strip()
        try:
            run_dir.mkdir(parents=True, exist_ok=True)
            (run_dir / "error.txt").write_text(traceback.format_exc())
        except OSError:
            pass
    record["seconds"] = round(time.perf_counter() - started, 3)
    try:
        import resource  # the worker's peak so far (it may have run other runs before)

        record["worker_peak_rss_mib"] = round(
            resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1
        )
    except ImportError:  # not Unix
        record["worker_peak_rss_mib"] = None
    try:
        from distributed import get_worker

        record["worker"] = get_worker().address
    except (ImportError, ValueError):
        record["worker"] = None
    return record


def _worker_threads() -> int:
    """Threads of the Dask worker running this task (1 outside a worker)."""
    try:
        from distributed import get_worker

        return int(get_worker().state.nthreads)
    except (ImportError, ValueError, AttributeError):
        return 1


def _clear(run_dir: Path) -> None:
    """Remove what an earlier attempt of this run left (it is started again)."""
    import shutil

    from treewind.io.run import remove_run_outputs

    remove_run_outputs(run_dir)
    shutil.rmtree(run_dir / "analysis", ignore_errors=True)
    (run_dir / "error.txt").unlink(missing_ok=True)


def summarise(entry: dict) -> dict:
    """One run's analysis (its stats.json entry) as a flat row: the median of each path
    metric over all tracks, the mean over trees of each load, the stand's indices."""
    row: dict = {"paths": entry.get("paths")}
    for metric, stats in entry["metrics"]["all"].items():
        row[f"{metric}_median"] = stats.get("median")
    trees = entry.get("trees") or []
    if trees:
        for key in trees[0]:
            if key in ("tree", "x_m", "y_m", "along_wind_m"):  # where, not how, it moved
                continue
            values = [t[key] for t in trees if isinstance(t.get(key), int | float)]
            if values:
                row[f"{key}_tree_mean"] = sum(values) / len(values)
    for key, value in (entry.get("stand") or {}).items():
        row[key] = value
    return row
