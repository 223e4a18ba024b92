"""`treewind simulate` with the prescribed wind: cache layout and reader, determinism,
resume after an interruption or a crash, the NaN guard, and bad input."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from treewind.cli import cli
from treewind.config import parse_config
from treewind.io.cache import FRAME_KEYS, TOPOLOGY_KEYS, frames_on_disk, open_run
from treewind.machine import numeric_signature
from treewind.simulation import Simulation, SimulationError

SMALL = """
seed: 5
time: {{fps: 24, frames: {frames}}}
wind:
  model: prescribed
  event: [{{t: 0, speed: 2}}, {{t: 0.5, speed: 6}}]
  prescribed_tke: 0.5
  gusts: {{mean_interval: 0.3, duration: 0.2, amplitude: 0.3}}
noise: {{size: 64}}
trees:
  - source: weberpenn
    species: quaking_aspen
    params: {{Levels: 2, 1Branches: 12, Leaves: 6}}
    seed: 2
output: {{dir: {out}}}
"""


def small_config(out, frames=12):
    return parse_config(SMALL.format(frames=frames, out=out))


def frames_of(run_dir):
    run = open_run(run_dir)
    return [run[n] for n in run.frame_numbers]


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference")
    written = Simulation(small_config(out), out).run()
    assert written == 12
    return out


def test_cache_layout_and_reader(reference_run):
    run = open_run(reference_run)
    assert len(run) == 12 and run.frame_numbers == list(range(1, 13))
    assert set(TOPOLOGY_KEYS) <= set(run.topology)
    frame = run[12]
    assert set(FRAME_KEYS) <= set(frame)
    m = len(run.topology["segment_parent"])
    assert frame["joint_rotation"].shape == (m, 4)
    assert frame["time"] == pytest.approx(0.5)
    assert run.info["status"] == "complete" and run.info["frames_written"] == 12
    # what sets the run's last bits (issue 31): numpy, numba, their SIMD and CPU
    assert run.info["host"] == numeric_signature()
    # the wind moved the tips, and the base moment points across the wind (+x wind
    # bends the tree about +y)
    rest = run.topology["segment_rest_tip"][run.topology["tip_segments"]]
    assert np.abs(frame["tip_position"] - rest).max() > 1e-3
    assert frame["base_moment"][0, 1] > 0
    assert (Path(reference_run) / "config.resolved.yaml").is_file()


def test_same_config_same_bytes(reference_run, tmp_path):
    Simulation(small_config(tmp_path), tmp_path).run()
    for a, b in zip(frames_of(reference_run), frames_of(tmp_path), strict=True):
        for key in FRAME_KEYS:
            assert np.array_equal(a[key], b[key]), key


def test_resume_gives_the_uninterrupted_result(reference_run, tmp_path):
    Simulation(small_config(tmp_path), tmp_path).run(frames=5)
    assert frames_on_disk(tmp_path) == [1, 2, 3, 4, 5]
    Simulation(small_config(tmp_path), tmp_path).run(resume=True)
    for a, b in zip(frames_of(reference_run), frames_of(tmp_path), strict=True):
        for key in FRAME_KEYS:
            assert np.array_equal(a[key], b[key]), key


@pytest.mark.parametrize("interval", [0.0, 1e9])
def test_checkpoints_follow_their_interval_and_resume_redoes_the_frames_after(
    interval, reference_run, tmp_path
):
    """output.checkpoint_interval: 0 writes the state after every frame, a long one only
    after the run's last. A run stopped by Ctrl-C after frame 5 keeps frames 1-5; its
    checkpoint is frame 5's (interval 0) or absent (the state was never written), and
    --resume then redoes the frames from the last checkpoint: the uninterrupted run's
    bits either way."""
    from treewind.io.cache import read_checkpoint

    def config():
        text = SMALL.format(frames=12, out=tmp_path)
        return parse_config(
            text.replace("output: {", f"output: {{checkpoint_interval: {interval}, ")
        )

    def stop_after_five(frame, last, t):
        if frame == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        Simulation(config(), tmp_path).run(progress=stop_after_five)
    assert frames_on_disk(tmp_path) == [1, 2, 3, 4, 5]
    checkpoint = read_checkpoint(tmp_path)
    assert (checkpoint[0] if checkpoint else None) == (5 if interval == 0.0 else None)
    Simulation(config(), tmp_path).run(resume=True)
    assert read_checkpoint(tmp_path)[0] == 12
    for a, b in zip(frames_of(reference_run), frames_of(tmp_path), strict=True):
        for key in FRAME_KEYS:
            assert np.array_equal(a[key], b[key]), key


def test_killed_run_keeps_its_frames_and_resumes(reference_run, tmp_path):
    """SIGKILL mid-run (a crash: no clean-up at all), then --resume."""
    config = tmp_path / "run.yaml"
    out = tmp_path / "out"
    config.write_text(SMALL.format(frames=400, out=out))
    proc = subprocess.Popen(
        [sys.executable, "-m", "treewind.cli", "simulate", str(config)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 120
    while time.time() < deadline and len(frames_on_disk(out)) < 8:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = frames_on_disk(out)
    assert len(done) >= 8
    assert done == list(range(1, len(done) + 1))
    for frame in frames_of(out):  # every frame on disk is complete
        assert set(FRAME_KEYS) <= set(frame)
    # a hard kill may leave the hidden temporary of the frame being written; it is never
    # taken for a frame, and the resumed run removes it
    partial = [p for p in (out / "cache").iterdir() if ".partial" in p.name]
    assert all(p.name.startswith(".") for p in partial)
    # resume the crashed run to frame 12 and compare with the uninterrupted reference
    resumed = small_config(out, frames=400)
    Simulation(resumed, out).run(frames=max(12, len(done)), resume=True)
    for a, b in zip(frames_of(reference_run), frames_of(out)[:12], strict=True):
        for key in FRAME_KEYS:
            assert np.array_equal(a[key], b[key]), key
    assert not [p for p in (out / "cache").iterdir() if ".partial" in p.name]


@pytest.mark.parametrize("poison", ["nan", "runaway"])
def test_nan_guard_names_frame_stage_and_segment(poison, tmp_path, monkeypatch):
    """A NaN joint rate, or a joint turned 170 degrees (past RUNAWAY_ANGLE, 162), in
    frame 3 stops the run there, naming the segment and what is wrong with it."""
    sim = Simulation(small_config(tmp_path), tmp_path)
    original = sim.branches.step
    calls = {"n": 0}

    def poisoned(force, point, dt, jacobian=None):
        applied = original(force, point, dt, jacobian)
        calls["n"] += 1
        if calls["n"] == 3 * sim.steps.substeps:  # during frame 3
            if poison == "nan":
                sim.branches.joint_velocity[7, 1] = np.nan
            else:
                half = np.radians(85.0)
                sim.branches.joint_rotation[7] = [np.cos(half), np.sin(half), 0.0, 0.0]
        return applied

    monkeypatch.setattr(sim.branches, "step", poisoned)
    what = "is not a finite number" if poison == "nan" else "turned 170 degrees from rest"
    pattern = rf"frame 3, stage 'branch dynamics': segment 7 \(tree 0\) {what}"
    with pytest.raises(SimulationError, match=pattern):
        sim.run()
    assert frames_on_disk(tmp_path) == [1, 2]
    assert open_run(tmp_path).info["status"] == "failed"


def test_cli_dry_run_and_guards(tmp_path):
    config = tmp_path / "run.yaml"
    out = tmp_path / "out"
    config.write_text(SMALL.format(frames=3, out=out))
    runner = CliRunner()
    dry = runner.invoke(cli, ["simulate", str(config), "--dry-run"])
    assert dry.exit_code == 0, dry.output
    assert "substeps per frame" in dry.output and "segments" in dry.output
    assert not out.exists()
    first = runner.invoke(cli, ["simulate", str(config)])
    assert first.exit_code == 0, first.output
    assert len(open_run(out)) == 3
    again = runner.invoke(cli, ["simulate", str(config)])
    assert again.exit_code == 2 and "--resume" in again.output
    assert runner.invoke(cli, ["simulate", str(config), "--overwrite"]).exit_code == 0
    done = runner.invoke(cli, ["simulate", str(config), "--resume"])
    assert done.exit_code == 0 and "already complete" in done.output


@pytest.mark.parametrize(
    "text,fragment",
    [
        ("wind: {model: prescribed}\n", "no trees"),
    ],
)
def test_cli_refuses_what_it_cannot_run(tmp_path, text, fragment):
    config = tmp_path / "run.yaml"
    config.write_text(text + f"output: {{dir: {tmp_path / 'out'}}}\n")
    result = CliRunner().invoke(cli, ["simulate", str(config)])
    assert result.exit_code == 2
    assert fragment in result.output


def test_resume_refuses_another_config(tmp_path):
    Simulation(small_config(tmp_path, frames=2), tmp_path).run()
    other = parse_config(SMALL.format(frames=2, out=tmp_path).replace("seed: 5", "seed: 6"))
    from treewind.errors import TreewindInputError

    with pytest.raises(TreewindInputError, match="config differs"):
        Simulation(other, tmp_path).run(resume=True)


def test_resume_names_the_first_key_that_differs(tmp_path):
    Simulation(small_config(tmp_path, frames=2), tmp_path).run()
    faster = SMALL.format(frames=2, out=tmp_path).replace("speed: 6", "speed: 7")
    from treewind.errors import TreewindInputError

    with pytest.raises(TreewindInputError, match=r"first at wind\.event\[1\]\.speed"):
        Simulation(parse_config(faster), tmp_path).run(resume=True)


@pytest.mark.parametrize("how", ["moved", "copied"])
def test_a_moved_or_copied_run_folder_resumes(reference_run, tmp_path, how):
    """Issue 35, item 2: output.dir places a run, it does not define it. A run stopped
    after frame 5, its folder moved (or copied) elsewhere, resumes there with -o to the
    uninterrupted run's bits; its config.resolved.yaml then names the new folder.
    Before, the resolved config's output.dir made --resume refuse: "config differs"."""
    import shutil

    first, there = tmp_path / "first", tmp_path / "elsewhere" / "run"
    config = tmp_path / "run.yaml"
    config.write_text(SMALL.format(frames=12, out=first))
    runner = CliRunner()
    started = runner.invoke(cli, ["simulate", str(config), "--frames", "5"])
    assert started.exit_code == 0, started.output
    there.parent.mkdir()
    (shutil.move if how == "moved" else shutil.copytree)(first, there)
    resumed = runner.invoke(cli, ["simulate", str(config), "-o", str(there), "--resume"])
    assert resumed.exit_code == 0, resumed.output
    assert "differs" not in resumed.output
    for a, b in zip(frames_of(reference_run), frames_of(there), strict=True):
        for key in FRAME_KEYS:
            assert np.array_equal(a[key], b[key]), key
    assert str(there) in (there / "config.resolved.yaml").read_text()


def test_a_run_stopped_early_keeps_the_configs_schedule(reference_run, tmp_path):
    """Issue 35, item 5: `--frames 7` of a 12-frame run written every 5 frames writes
    the cache and the EXR slices of frame 5 only (before, frame 7's too, off schedule);
    resumed, the run has the uninterrupted run's frames 5, 10 and 12."""
    config = tmp_path / "run.yaml"
    schedule = "cache: {every: 5}, exr: {every: 5, slices: {side: {axis: y, at: 0.0}}}"
    config.write_text(
        SMALL.format(frames=12, out=tmp_path / "run").replace(
            "output: {dir: ", f"output: {{{schedule}, dir: "
        )
    )
    runner = CliRunner()
    out = tmp_path / "run"
    stopped = runner.invoke(cli, ["simulate", str(config), "--frames", "7"])
    assert stopped.exit_code == 0, stopped.output
    assert frames_on_disk(out) == [5]
    assert sorted(p.name for p in (out / "exr").glob("*.exr")) == ["side.0005.exr"]
    resumed = runner.invoke(cli, ["simulate", str(config), "--resume"])
    assert resumed.exit_code == 0, resumed.output
    assert frames_on_disk(out) == [5, 10, 12]
    exr = sorted(p.name for p in (out / "exr").glob("*.exr"))
    assert exr == ["side.0005.exr", "side.0010.exr", "side.0012.exr"]
    run, reference = open_run(out), open_run(reference_run)
    for n in run.frame_numbers:
        assert np.array_equal(run[n]["joint_rotation"], reference[n]["joint_rotation"])


def test_cache_every_n_frames(reference_run, tmp_path):
    """output.cache.every: frames written on schedule (and the last), same values."""
    text = SMALL.format(frames=12, out=tmp_path).replace(
        f"output: {{dir: {tmp_path}}}", f"output: {{dir: {tmp_path}, cache: {{every: 5}}}}"
    )
    Simulation(parse_config(text), tmp_path).run()
    run, reference = open_run(tmp_path), open_run(reference_run)
    assert run.frame_numbers == [5, 10, 12]
    for n in run.frame_numbers:
        assert np.array_equal(run[n]["joint_rotation"], reference[n]["joint_rotation"])


FLIP = """
seed: 0
time: {{fps: 24, frames: {frames}}}
domain: {{size: [20, 8, 10], cell: 0.5}}
wind:
  model: flip
  profile: {{type: uniform}}
  event: [{{t: 0, speed: 8}}]
  prescribed_tke: {tke}
noise: {{size: 64}}
coupling: {{two_way: {two_way}}}
trees:
  - source: weberpenn
    species: quaking_aspen
    params: {{Levels: 2, 1Branches: 20, Leaves: 8, Scale: 5, ScaleV: 0}}
    position: [4, 0, 0]
    seed: 1
  - source: weberpenn
    species: quaking_aspen
    params: {{Levels: 2, 1Branches: 20, Leaves: 8, Scale: 5, ScaleV: 0}}
    position: [9, 0, 0]
    seed: 1
output: {{dir: {out}}}
"""


def flip_config(out, frames=36, two_way="true", tke=0.0):
    return parse_config(FLIP.format(frames=frames, out=out, two_way=two_way, tke=tke))


def test_flip_run_resumes_bit_for_bit(tmp_path):
    """wind.model: flip end to end; the checkpoint holds the particles, grid, pressure
    and random state, so a resumed run equals an uninterrupted one."""
    a, b = tmp_path / "a", tmp_path / "b"
    Simulation(flip_config(a, frames=6, tke=0.3), a).run()
    Simulation(flip_config(b, frames=6, tke=0.3), b).run(frames=3)
    Simulation(flip_config(b, frames=6, tke=0.3), b).run(resume=True)
    for fa, fb in zip(frames_of(a), frames_of(b), strict=True):
        for key in FRAME_KEYS:
            assert np.array_equal(fa[key], fb[key]), key
    assert open_run(a).info["plan"]["particles"] > 0


def _leeward_over_windward(run_dir):
    run = open_run(run_dir)
    topo = run.topology
    rest = topo["segment_rest_tip"][topo["tip_segments"]]
    tree = topo["segment_tree"][topo["tip_segments"]]
    excursion = np.mean(
        [
            np.linalg.norm(run[n]["tip_position"] - rest, axis=1)
            for n in run.frame_numbers[len(run) // 3 :]
        ],
        axis=0,
    )
    return excursion[tree == 1].mean() / excursion[tree == 0].mean()


def test_two_way_coupling_shelters_the_leeward_tree(tmp_path):
    """Two identical trees in a row, 8 m/s: with two-way coupling the windward crown
    slows the air and the leeward tree's tips move less than the windward tree's; with
    one-way coupling (the trees do not slow the air) they move alike [Selino 2011,
    §3.3, Fig. 4.2]."""
    two, one = tmp_path / "two", tmp_path / "one"
    Simulation(flip_config(two), two).run()
    Simulation(flip_config(one, two_way="false"), one).run()
    sheltered, alike = _leeward_over_windward(two), _leeward_over_windward(one)
    assert alike == pytest.approx(1.0, abs=0.01)
    assert sheltered < 0.99
    assert sheltered < alike
