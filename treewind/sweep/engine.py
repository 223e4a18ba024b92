"""Running a sweep on Dask (`treewind sweep`): one task per run, on a LocalCluster or an
existing scheduler; the index (sweep.json) and the table (sweep.csv).

The sweep's folder:

    <output>/sweep.json          the index: every run, its parameters, status, error
    <output>/sweep.csv           one row per run: parameters, status, analysis summary
    <output>/runs/run-NNNN/      one run: config.yaml (as resolved from the sweep), the
                                 outputs of `treewind simulate`, analysis/ of
                                 `treewind analyze`, error.txt if it failed

The run folders are the truth: a run is done when its run.json says complete and its
analysis is written. The index is rewritten (atomically) after every run, so a killed
sweep loses nothing; `--resume` skips the done runs, resumes interrupted ones from
their last frame and re-runs failed or missing ones.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from treewind.config import ConfigError
from treewind.errors import excerpt, short
from treewind.io.atomic import atomic_path
from treewind.sweep.spec import (
    RunSpec,
    SweepError,
    SweepSpec,
    expand,
    load_spec,
    run_config_text,
    validate_run,
)
from treewind.sweep.task import run_state, run_task, summarise


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def local_layout(workers: int | None, threads_per_run: int | None) -> tuple[int, int]:
    """(workers, numba threads per run) for a LocalCluster on this machine: by default
    one single-threaded run per core, so that numba's threads never oversubscribe the
    cores (independent runs scale better than one run's parallel loops)."""
    cores = available_cores()
    threads = threads_per_run or (max(1, cores // workers) if workers else 1)
    workers = workers or max(1, cores // threads)
    return workers, threads


@dataclass
class Sweep:
    """A sweep expanded and checked, ready to run."""

    spec_path: Path
    spec: SweepSpec
    output: Path
    runs: list[RunSpec]
    texts: list[str] = field(default_factory=list)  #: each run's config.yaml

    def run_dir(self, run: RunSpec) -> Path:
        return self.output / "runs" / run.name


def prepare(spec_path: str | Path, output: str | Path | None = None) -> Sweep:
    """Read, expand and validate every run's config (a bad one stops the sweep before
    anything runs, naming the run's config file and line)."""
    spec_path = Path(spec_path)
    spec, base_data = load_spec(spec_path)
    out = Path(output) if output is not None else spec.output or Path("out") / spec_path.stem
    sweep = Sweep(
        spec_path=spec_path, spec=spec, output=out.resolve(), runs=expand(spec, base_data)
    )
    problems = []
    for run in sweep.runs:
        text = run_config_text(run, spec, sweep.run_dir(run))
        sweep.texts.append(text)
        # named in the errors; written only if invalid, apart from the run folders (a
        # sweep being resumed keeps its runs' config.yaml as they ran)
        path = sweep.output / "invalid" / f"{run.name}.yaml"
        try:
            validate_run(text, path, spec.base.parent)
        except ConfigError as exc:
            problems.append((run, path, text, exc))
    if problems:
        for _, path, text, _ in problems:  # for the user to read, with the lines named
            with atomic_path(path) as tmp:
                tmp.write_text(text)
        shown = "\n".join(
            f"{run.name} ({_params_text(run.params)}): {exc}" for run, _, _, exc in problems[:3]
        )
        more = f"\n... and {len(problems) - 3} more runs" if len(problems) > 3 else ""
        raise SweepError(
            f"{spec_path}: {len(problems)} of {len(sweep.runs)} runs have an invalid config;"
            f" nothing was run (each is written to {sweep.output / 'invalid'}):\n{shown}{more}"
        )
    shutil.rmtree(sweep.output / "invalid", ignore_errors=True)  # from an earlier try
    return sweep


def _params_text(params: dict) -> str:
    return ", ".join(f"{short(k)}={excerpt(v)}" for k, v in params.items())


# --- the index ---------------------------------------------------------------------


def _record(sweep: Sweep, run: RunSpec, **state) -> dict:
    base = {
        "name": run.name,
        "dir": str(Path("runs") / run.name),
        "params": run.params,
        "status": "pending",
        "error": None,
        "seconds": None,
        "frames": None,
        "resumed": False,
        "worker": None,
        "worker_peak_rss_mib": None,
        "summary": None,
    }
    base.update(state)
    return base


def write_index(sweep: Sweep, records: list[dict], scheduler: str | None) -> None:
    counts: dict[str, int] = {}
    for r in records:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    index = {
        "sweep": str(sweep.spec_path.resolve()),
        "base": str(sweep.spec.base),
        "combine": sweep.spec.combine,
        "axes": sweep.spec.axes,
        "set": sweep.spec.set,
        "scheduler": scheduler,
        "updated": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "counts": counts,
        "runs": records,
    }
    with atomic_path(sweep.output / "sweep.json") as tmp:
        tmp.write_text(json.dumps(index, indent=2, default=str))


def write_table(sweep: Sweep, records: list[dict]) -> Path:
    """sweep.csv: one row per run (parameters, status, time, analysis summary)."""
    keys = list(sweep.spec.axes)
    summary_keys: list[str] = []
    for r in records:
        for k in r.get("summary") or {}:
            if k not in summary_keys:
                summary_keys.append(k)
    path = sweep.output / "sweep.csv"
    with atomic_path(path) as tmp, tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["run", *keys, "status", "seconds", "frames", *summary_keys, "error"])
        for r in records:
            s = r.get("summary") or {}
            w.writerow(
                [r["name"], *(r["params"][k] for k in keys), r["status"], r["seconds"],
                 r["frames"], *(s.get(k, "") for k in summary_keys), r["error"] or ""]
            )  # fmt: skip
    return path


# --- running ------------------------------------------------------------------------


@dataclass
class Outcome:
    records: list[dict]
    table: Path
    dashboard: str | None
    seconds: float

    def count(self, status: str) -> int:
        return sum(r["status"] == status for r in self.records)


def start_sweep(sweep: Sweep, resume: bool) -> list[dict]:
    """Create or check the sweep's folder and write every run's config.yaml; return
    the records with the runs already done marked complete."""
    index_path = sweep.output / "sweep.json"
    if index_path.is_file() and not resume:
        raise SweepError(
            f"{sweep.output} already holds a sweep; use --resume to continue it, or -o for"
            " another folder."
        )
    if resume and not index_path.is_file():
        raise SweepError(
            f"{sweep.output}: no sweep to resume (no sweep.json); run without --resume."
        )
    changed = [
        run.name
        for run, text in zip(sweep.runs, sweep.texts, strict=True)
        if resume
        and (sweep.run_dir(run) / "config.yaml").is_file()
        and (sweep.run_dir(run) / "config.yaml").read_text() != text
    ]
    if changed:
        raise SweepError(
            f"{sweep.output}: the sweep changed since it was started ({', '.join(changed[:5])}"
            f"{' ...' if len(changed) > 5 else ''} would get another config); resuming would"
            " mix two sweeps. Use the same sweep file and base config, or another -o."
        )
    previous = {}
    if resume:
        try:
            previous = {r["name"]: r for r in json.loads(index_path.read_text())["runs"]}
        except (OSError, ValueError, KeyError):
            previous = {}
    records = []
    for run, text in zip(sweep.runs, sweep.texts, strict=True):
        run_dir = sweep.run_dir(run)
        with atomic_path(run_dir / "config.yaml") as tmp:
            tmp.write_text(text)
        if run_state(run_dir) == "complete":
            old = previous.get(run.name, {})
            summary = old.get("summary")
            if summary is None:
                stats = json.loads((run_dir / "analysis" / "stats.json").read_text())
                summary = summarise(next(v for k, v in stats.items() if k != "comparisons"))
            info = json.loads((run_dir / "run.json").read_text())
            records.append(
                _record(sweep, run, status="complete", summary=summary,
                        seconds=old.get("seconds"), frames=info.get("frames_written"),
                        worker=old.get("worker"))
            )  # fmt: skip
        else:
            records.append(_record(sweep, run))
    return records


def run_sweep(
    sweep: Sweep,
    scheduler: str | None = None,
    workers: int | None = None,
    threads_per_run: int | None = None,
    resume: bool = False,
    report: Callable[[str], None] = print,
) -> Outcome:
    """Run every run not yet done, one Dask task each; keep the index up to date."""
    started = time.perf_counter()
    records = start_sweep(sweep, resume)
    todo = [i for i, r in enumerate(records) if r["status"] != "complete"]
    done_before = len(records) - len(todo)
    if done_before:
        report(f"{done_before} of {len(records)} runs already complete; skipping them")
    write_index(sweep, records, scheduler)
    dashboard = None
    if todo:
        client, cluster, threads = _connect(scheduler, workers, threads_per_run)
        try:
            dashboard = _dashboard(client)
            where = scheduler or (
                f"a LocalCluster of {len(client.scheduler_info()['workers'])} workers x"
                f" {threads} numba thread{'s' if threads > 1 else ''}"
            )
            report(
                f"{len(todo)} runs on {where}" + (f"; dashboard {dashboard}" if dashboard else "")
            )
            _execute(client, sweep, records, todo, threads, scheduler, report)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    table = write_table(sweep, records)
    write_index(sweep, records, scheduler)
    return Outcome(records, table, dashboard, time.perf_counter() - started)


def _connect(scheduler, workers, threads_per_run):
    import logging

    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise SweepError(f"cannot reach the Dask scheduler at {scheduler} ({exc}).") from None
        return client, None, threads_per_run or 1
    n_workers, threads = local_layout(workers, threads_per_run)
    # a run that kills its worker (out of memory) is not worth three more tries
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",  # any free port: two sweeps may run side by side
            silence_logs=logging.ERROR,
        )
    return Client(cluster), cluster, threads


def _has_bokeh() -> bool:
    import importlib.util

    return importlib.util.find_spec("bokeh") is not None


def _dashboard(client) -> str | None:
    """The dashboard's address, if the scheduler serves one: its HTTP server always
    runs, but the dashboard pages need bokeh where the scheduler runs."""
    try:
        if "dashboard" not in client.scheduler_info().get("services", {}):
            return None
        return client.dashboard_link if client.run_on_scheduler(_has_bokeh) else None
    except Exception:  # an old or locked-down scheduler: no address to show
        return None


def _execute(client, sweep, records, todo, threads, scheduler, report) -> None:
    futures = {}
    for i in todo:
        run = sweep.runs[i]
        task = {
            "name": run.name,
            "dir": str(sweep.run_dir(run)),
            "config_text": sweep.texts[i],
            "base_dir": str(sweep.spec.base.parent),
            "analyze": sweep.spec.analyze.model_dump(),
            "numba_threads": threads,
        }
        key = f"treewind-run-{sweep.output.name}-{run.name}-{time.time_ns()}"
        futures[client.submit(run_task, task, key=key, pure=False)] = i
    pending = set(futures)
    total, last_line = len(records), ""
    try:
        while pending:
            finished = {f for f in pending if f.done()}
            if not finished:
                time.sleep(0.5)
            pending -= finished
            for future in finished:
                i = futures[future]
                try:
                    result = future.result()
                except Exception as exc:  # the worker died (memory, signal) or was lost
                    result = {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
                records[i] = _record(sweep, sweep.runs[i], **{
                    k: result.get(k) for k in
                    ("status", "error", "seconds", "frames", "resumed", "worker",
                     "worker_peak_rss_mib", "summary")
                })  # fmt: skip
                r = records[i]
                took = f" in {r['seconds']:.0f} s" if r["seconds"] is not None else ""
                detail = f": {r['error']}" if r["status"] == "failed" else ""
                report(f"{r['name']} {r['status']}{took}{detail}")
            if finished:
                write_index(sweep, records, scheduler)
            running = _running(client, {f.key for f in pending})
            line = _progress(records, total, running)
            if line != last_line:
                report(line)
                last_line = line
    except KeyboardInterrupt:
        for future in pending:
            future.cancel()
        for future in pending:
            records[futures[future]]["status"] = "interrupted"
        write_index(sweep, records, scheduler)
        write_table(sweep, records)
        raise


def _running(client, keys: set) -> int:
    """Runs executing now: the tasks the scheduler has handed to workers, at most one
    per worker thread (a worker may hold more than it runs)."""
    try:
        assigned = sum(1 for tasks in client.processing().values() for k in tasks if k in keys)
        threads = sum(w["nthreads"] for w in client.scheduler_info()["workers"].values())
    except Exception:  # the scheduler is busy or gone: the count is only for display
        return 0
    return min(assigned, threads)


def _progress(records, total, running) -> str:
    done = sum(r["status"] == "complete" for r in records)
    failed = sum(r["status"] == "failed" for r in records)
    waiting = total - done - failed - running
    return f"runs: {done}/{total} done, {failed} failed, {running} running, {waiting} waiting"
