"""`treewind sweep`: expansion of axes at dotted keys, a 2 x 2 sweep on a Dask
LocalCluster, a failing run contained, and resume after the sweep is killed."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from treewind.cli import cli
from treewind.io.cache import open_run
from treewind.sweep.engine import prepare, run_sweep
from treewind.sweep.spec import SweepError, axis_values, parse_key, set_key

# A tiny coupled run: a two-level aspen in a 12 x 6 x 8 m FLIP box of 1 m cells, 12 frames.
BASE = """
seed: 3
time: {fps: 24, frames: 12, max_substeps: 4}
domain: {size: [12.0, 6.0, 8.0], cell: 1.0, particles_per_cell: 4}
wind:
  model: flip
  event: [{t: 0, speed: 4.0}]
noise: {size: 32}
trees:
  - source: weberpenn
    species: quaking_aspen
    params: {Levels: 2, 1Branches: 8, Leaves: 4, Scale: 4, ScaleV: 0}
    position: [4.0, 0.0, 0.0]
    seed: 1
output:
  dir: out/ignored
  gltf: {enabled: false}
  usd: {enabled: false}
"""


def write_sweep(folder: Path, axes: str, extra: str = "", plots: bool = False) -> Path:
    """A sweep over BASE; each run's analysis without its plots (3 s a run) unless asked."""
    (folder / "base.yaml").write_text(BASE)
    path = folder / "sweep.yaml"
    analyze = f"{{start: 0.1, plots: {str(plots).lower()}}}"
    path.write_text(f"base: base.yaml\naxes:\n{axes}\nanalyze: {analyze}\n{extra}")
    return path


def test_dotted_keys_and_axis_values():
    assert parse_key("wind.event[1].speed") == ["wind", "event", 1, "speed"]
    assert parse_key("trees[0].params.Levels") == ["trees", 0, "params", "Levels"]
    for bad in ("wind..speed", "[0].x", "wind.event[x]", "wind.ev ent"):
        with pytest.raises(SweepError):
            parse_key(bad)
    data = {"wind": {"event": [{"t": 0, "speed": 2}]}, "trees": [{"seed": 0}]}
    set_key(data, "wind.event[0].speed", 9.0)
    set_key(data, "turbulence.enabled", False)  # a section the base leaves out
    assert data["wind"]["event"][0]["speed"] == 9.0 and data["turbulence"] == {"enabled": False}
    with pytest.raises(SweepError, match="1 item"):
        set_key(data, "trees[2].seed", 1)
    assert axis_values("a", "range(3)") == [0, 1, 2]
    assert axis_values("a", "range(2, 10, 4)") == [2, 6]
    assert axis_values("a", "linspace(0, 1, 5)") == [0.0, 0.25, 0.5, 0.75, 1.0]
    for bad in ([], "range()", "range(1.5)", "linspace(0, 1)", "geomspace(1, 2, 3)", 7):
        with pytest.raises(ValueError):
            axis_values("a", bad)


def test_product_and_zip_expansion(tmp_path):
    axes = "  wind.event[0].speed: [3.0, 5.0, 7.0]\n  trees[0].seed: range(2)"
    sweep = prepare(write_sweep(tmp_path, axes), tmp_path / "out")
    assert [r.params for r in sweep.runs][:3] == [
        {"wind.event[0].speed": 3.0, "trees[0].seed": 0},
        {"wind.event[0].speed": 3.0, "trees[0].seed": 1},
        {"wind.event[0].speed": 5.0, "trees[0].seed": 0},
    ]
    assert len(sweep.runs) == 6 and sweep.runs[5].name == "run-0005"
    assert (
        "speed: 7.0" in sweep.texts[5]
        and f"dir: {tmp_path / 'out' / 'runs' / 'run-0005'}" in sweep.texts[5]
    )
    zipped = prepare(write_sweep(tmp_path, axes.replace("range(2)", "range(3)"), "combine: zip\n"))
    assert [r.params["trees[0].seed"] for r in zipped.runs] == [0, 1, 2]
    with pytest.raises(SweepError, match="one length"):
        prepare(write_sweep(tmp_path, axes, "combine: zip\n"))


def test_bad_sweep_files_are_refused_before_anything_runs(tmp_path):
    runner = CliRunner()
    cases = [
        ("  wind.evnt.speed: [1]", "unknown key (did you mean 'event'?)"),
        ("  wind.event[0].speed: [4.0, -1.0]", "greater than or equal to 0"),
        ("  trees[4].seed: [1]", "trees has 1 item"),
        ("  seed: range(x)", "range(stop)"),
    ]
    for axes, message in cases:
        result = runner.invoke(
            cli, ["sweep", str(write_sweep(tmp_path, axes)), "-o", str(tmp_path / "o")]
        )
        assert result.exit_code == 2, result.output
        assert message in result.output and "Traceback" not in result.output
        assert not (tmp_path / "o" / "sweep.json").exists()


@pytest.fixture(scope="module")
def two_by_two(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sweep")
    path = write_sweep(folder, "  wind.event[0].speed: [3.0, 6.0]\n  trees[0].seed: range(1, 3)")
    sweep = prepare(path, folder / "out")
    outcome = run_sweep(sweep, workers=2, threads_per_run=1, report=lambda line: None)
    return folder, sweep, outcome


def test_two_by_two_sweep_on_a_local_cluster(two_by_two):
    folder, sweep, outcome = two_by_two
    assert outcome.count("complete") == 4
    index = json.loads((sweep.output / "sweep.json").read_text())
    assert index["counts"] == {"complete": 4}
    assert {r["worker"] for r in index["runs"]} and all(r["worker"] for r in index["runs"])
    with (sweep.output / "sweep.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [(float(r["wind.event[0].speed"]), int(r["trees[0].seed"])) for r in rows] == [
        (3.0, 1), (3.0, 2), (6.0, 1), (6.0, 2)
    ]  # fmt: skip
    assert all(r["status"] == "complete" and float(r["tip_rms_m_tree_mean"]) > 0 for r in rows)
    # the stronger wind moves the same tree more
    tip = {
        (r["wind.event[0].speed"], r["trees[0].seed"]): float(r["tip_rms_m_tree_mean"])
        for r in rows
    }
    assert tip[("6.0", "1")] > tip[("3.0", "1")] and tip[("6.0", "2")] > tip[("3.0", "2")]
    for r in index["runs"]:
        run = open_run(sweep.output / r["dir"])
        assert len(run) == 12 and run.info["status"] == "complete"
    assert not list(sweep.output.rglob("*.png"))  # the sweep asked for no plots


def test_a_sweep_run_is_the_run_of_its_config(two_by_two, tmp_path):
    """Same config and seed, same output: run-0003 against `treewind simulate` of its
    own config.yaml (the worker's one numba thread against this process's)."""
    folder, sweep, _ = two_by_two
    run_dir = sweep.output / "runs" / "run-0003"
    result = CliRunner().invoke(
        cli, ["simulate", str(run_dir / "config.yaml"), "-o", str(tmp_path / "direct")]
    )
    assert result.exit_code == 0, result.output
    a, b = open_run(run_dir), open_run(tmp_path / "direct")
    for n in (1, 6, 12):
        assert (a[n]["joint_rotation"] == b[n]["joint_rotation"]).all()


def test_a_failing_run_is_recorded_and_the_others_go_on(tmp_path):
    # a tree outside the wind box is refused when its run is set up, not before
    path = write_sweep(
        tmp_path, "  trees[0].position: [[4.0, 0.0, 0.0], [40.0, 0.0, 0.0]]", plots=True
    )
    result = CliRunner().invoke(
        cli, ["sweep", str(path), "-o", str(tmp_path / "out"), "--workers", "1"]
    )
    assert result.exit_code == 1, result.output
    index = json.loads((tmp_path / "out" / "sweep.json").read_text())
    ok, bad = index["runs"]
    assert ok["status"] == "complete" and bad["status"] == "failed"
    assert "outside" in bad["error"]
    assert "Traceback" in (tmp_path / "out" / "runs" / "run-0001" / "error.txt").read_text()
    assert (tmp_path / "out" / "runs" / "run-0000" / "analysis" / "tip_spectrum.png").is_file()
    assert "run-0001 failed" in result.output
    with (tmp_path / "out" / "sweep.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["status"] for r in rows] == ["complete", "failed"] and "outside" in rows[1]["error"]


def test_resume_after_the_sweep_is_killed(tmp_path):
    """Kill the whole sweep (driver and workers) once its first run is done: --resume
    keeps that run as it is and completes the rest."""
    path = write_sweep(tmp_path, "  wind.event[0].speed: [3.0, 4.0]")
    out = tmp_path / "out"
    cmd = [
        sys.executable,
        "-m",
        "treewind.cli",
        "sweep",
        str(path),
        "-o",
        str(out),
        "--workers",
        "1",
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
    )
    first = out / "runs" / "run-0000" / "run.json"
    deadline = time.time() + 240
    while time.time() < deadline:
        if first.is_file() and json.loads(first.read_text()).get("status") == "complete":
            if (first.parent / "analysis" / "stats.json").is_file():
                break
        assert proc.poll() is None, proc.stderr.read().decode()
        time.sleep(0.2)
    else:
        pytest.fail("the first run did not complete")
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    kept = first.stat().st_mtime_ns
    result = CliRunner().invoke(
        cli, ["sweep", str(path), "-o", str(out), "--resume", "--workers", "1"]
    )
    assert result.exit_code == 0, result.output
    assert "1 of 2 runs already complete" in result.output
    assert first.stat().st_mtime_ns == kept
    index = json.loads((out / "sweep.json").read_text())
    assert index["counts"] == {"complete": 2}
    # and resuming a finished sweep runs nothing
    again = CliRunner().invoke(cli, ["sweep", str(path), "-o", str(out), "--resume"])
    assert again.exit_code == 0 and "2 of 2 runs already complete" in again.output
    # without --resume an existing sweep is not overwritten
    fresh = CliRunner().invoke(cli, ["sweep", str(path), "-o", str(out)])
    assert fresh.exit_code == 2 and "--resume" in fresh.output
    # a sweep edited into an invalid one is refused, and its runs' configs stay as they ran
    ran = (out / "runs" / "run-0000" / "config.yaml").read_text()
    path.write_text(path.read_text().replace("[3.0, 4.0]", "[-3.0, 4.0]"))
    edited = CliRunner().invoke(cli, ["sweep", str(path), "-o", str(out), "--resume"])
    assert edited.exit_code == 2 and "greater than or equal to 0" in edited.output
    assert (out / "runs" / "run-0000" / "config.yaml").read_text() == ran
    assert (out / "invalid" / "run-0000.yaml").is_file()


def test_a_sweep_on_an_existing_scheduler(tmp_path):
    """--scheduler: the runs go to a cluster this process did not start (here a
    LocalCluster standing in for a remote one); its workers write the same folders."""
    import logging

    from distributed import LocalCluster

    path = write_sweep(tmp_path, "  wind.event[0].speed: [3.0, 5.0]")
    with LocalCluster(n_workers=1, threads_per_worker=2, silence_logs=logging.ERROR) as cluster:
        result = CliRunner().invoke(
            cli, ["sweep", str(path), "-o", str(tmp_path / "out"), "--scheduler",
                  cluster.scheduler_address],
        )  # fmt: skip
        workers = set(cluster.scheduler_info["workers"])
    assert result.exit_code == 0, result.output
    assert f"2 runs on {cluster.scheduler_address}" in result.output
    index = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert index["counts"] == {"complete": 2} and index["scheduler"] == cluster.scheduler_address
    assert {r["worker"] for r in index["runs"]} <= workers
    bad = CliRunner().invoke(cli, ["sweep", str(path), "-o", str(tmp_path / "o2"),
                                   "--scheduler", "tcp://127.0.0.1:9", "--resume"])  # fmt: skip
    assert bad.exit_code == 2 and "Traceback" not in bad.output
