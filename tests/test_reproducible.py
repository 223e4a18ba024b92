"""Same config and seed, same bits: at any thread count, run after run, and killed and
resumed [DESIGN §6; `treewind.kernels.threads`].

Every parallel loop is over fixed blocks whose results are combined in block order, so
one thread and two give the same output to the last bit. The runs here are small, so
`auto` would run them on one thread; the `parallel` policy gives every kernel numba's
two threads, so that the parallel branches are the ones compared.
"""

import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numba
import numpy as np
import pytest
from click.testing import CliRunner

from treewind.cli import cli
from treewind.config import parse_config
from treewind.errors import TreewindInputError
from treewind.io.cache import frames_on_disk
from treewind.kernels import threads
from treewind.parameters import (
    default_branch_parameters,
    default_flip_parameters,
    default_tke_parameters,
)
from treewind.physics.branches import BranchDynamics, build_forest
from treewind.physics.flip import FlipWind
from treewind.physics.wind import MeanWind, Profile
from treewind.scene import build_stand
from treewind.simulation import Simulation

pytestmark = pytest.mark.skipif(
    numba.config.NUMBA_NUM_THREADS < 2, reason="needs numba with two threads or more"
)


def on_threads(count: int, fn, *args):
    """fn(*args) with `count` numba threads, every kernel allowed to use them."""
    previous = numba.get_num_threads()
    numba.set_num_threads(count)
    try:
        with threads.forced("parallel"):
            return fn(*args)
    finally:
        numba.set_num_threads(previous)


# --- the stages, one thread against two ------------------------------------------------


def flip_state(transfer: str, strain: str) -> dict:
    """A FLIP box with the k-epsilon budget after 6 steps (P2G, projection, G2P and
    advection, reseeding, strain, k-epsilon), as a dict of its arrays."""
    profile = Profile.log(roughness_length=0.1, reference_height=4.0, displacement_height=0.0)
    wind = MeanWind([0.0], [5.0], profile, direction=0.0, gusts=None)
    params = default_flip_parameters(
        origin=(0.0, -2.0, 0.0), size=(12.0, 4.0, 6.0), cell=0.5, transfer=transfer, seed=3,
        tke=default_tke_parameters(strain=strain),
    )  # fmt: skip
    flip = FlipWind(params, wind)
    # an obstacle's wake: slow the middle of the box so that there is shear and tke
    flip.particles["velocity"][np.abs(flip.position[:, 1]) < 0.7] *= 0.3
    t = 0.0
    for _ in range(6):
        dt = flip.cfl_dt(1.0)
        flip.step(dt, t)
        t += dt
    out = {k: np.array(v) for k, v in asdict(flip.state()).items()}
    out["iterations"] = np.array(flip.projection.last_iterations)
    out["residual"] = np.array(flip.projection.last_residual)
    out["divergence"] = flip.divergence()
    return out


@pytest.mark.parametrize(
    "transfer, strain", [("flip", "grid"), ("apic", "grid"), ("flip", "particles")]
)
def test_wind_stages_give_the_same_bits_on_one_and_two_threads(transfer, strain):
    one = on_threads(1, flip_state, transfer, strain)
    two = on_threads(2, flip_state, transfer, strain)
    assert one["iterations"] > 0 and one["tke"][:, 0].max() > 1e-3
    assert one.keys() == two.keys()
    for key in one:
        assert np.array_equal(one[key], two[key]), key


def branch_state(model: str) -> dict:
    """Three trees (the parallel blocks of the articulated model) after 20 steps under
    random forces."""
    config = parse_config(
        """
trees:
  - {source: weberpenn, species: quaking_aspen, params: {Levels: 2, 1Branches: 10}, seed: 1}
  - {source: weberpenn, species: quaking_aspen, params: {Levels: 2, 1Branches: 14}, seed: 2,
     position: [3, 0, 0]}
  - {source: weberpenn, species: quaking_aspen, params: {Levels: 2, 1Branches: 8}, seed: 3,
     position: [6, 0, 0]}
"""
    )
    forest = build_forest(build_stand(config), default_branch_parameters(model=model))
    dyn = BranchDynamics(forest, model)
    rng = np.random.default_rng(0)
    for _ in range(20):
        force = rng.normal(scale=0.02, size=(forest.segment_count, 3))  # N: a breeze
        dyn.step(force, dyn.base + 0.5 * dyn.axis() * forest.length[:, None], 1 / 96)
    return asdict(dyn.state) | {"base": dyn.base, "rotation": dyn.rotation, "load": dyn.base_load}


@pytest.mark.parametrize("model", ["articulated", "independent"])
def test_branch_step_gives_the_same_bits_on_one_and_two_threads(model):
    one = on_threads(1, branch_state, model)
    two = on_threads(2, branch_state, model)
    assert np.isfinite(one["joint_velocity"]).all() and np.abs(one["joint_velocity"]).max() > 0
    for key in one:
        assert np.array_equal(one[key], two[key]), key


# --- whole runs ------------------------------------------------------------------------

PRESCRIBED = """
seed: 5
time: {{fps: 24, frames: {frames}}}
wind:
  model: prescribed
  event: [{{t: 0, speed: 2}}, {{t: 0.3, speed: 6}}]
  prescribed_tke: 0.5
  gusts: {{mean_interval: 0.3, duration: 0.2, amplitude: 0.3}}
noise: {{size: 64}}
trees:
  - {{source: weberpenn, species: quaking_aspen, params: {{Levels: 2, 1Branches: 12}}, seed: 2}}
  - {{source: weberpenn, species: quaking_aspen, params: {{Levels: 2, 1Branches: 9}}, seed: 3,
     position: [4, 0, 0]}}
output: {{dir: {out}}}
"""

FLIP = """
seed: 0
time: {{fps: 24, frames: {frames}}}
domain: {{size: [16, 8, 10], cell: 0.5}}
wind:
  model: flip
  profile: {{type: log, roughness_length: 0.05, reference_height: 6}}
  event: [{{t: 0, speed: 8}}]
turbulence: {{enabled: true}}
noise: {{size: 64}}
coupling: {{two_way: true}}
trees:
  - source: weberpenn
    species: quaking_aspen
    params: {{Levels: 2, 1Branches: 16, Leaves: 6, Scale: 5, ScaleV: 0}}
    position: [4, 0, 0]
    seed: 1
  - source: weberpenn
    species: quaking_aspen
    params: {{Levels: 2, 1Branches: 16, Leaves: 6, Scale: 5, ScaleV: 0}}
    position: [9, 0, 0]
    seed: 4
output:
  dir: {out}
  exr: {{every: 2, slices: {{xz: {{axis: y, at: 0.0}}}}}}
"""

#: the prescribed run in a turbulent inflow (issue 33): its Mann box is made again from
#: its seed on resume, and sampled at the same times
INFLOW = PRESCRIBED.replace(
    "  prescribed_tke: 0.5\n", "  prescribed_tke: 0.5\n  inflow: {{model: mann}}\n"
).replace("noise: {{size: 64}}\n", "noise: {{size: 64}}\ndomain: {{size: [8, 4, 6], cell: 0.5}}\n")

#: the FLIP run in a turbulent inflow, with the LES closure (its default there): the
#: inflow face and the entering particles sample the box made again on resume
FLIP_INFLOW = FLIP.replace(
    "  event: [{{t: 0, speed: 8}}]\n", "  event: [{{t: 0, speed: 8}}]\n  inflow: {{model: mann}}\n"
)

CONFIGS = {"prescribed": PRESCRIBED, "flip": FLIP, "inflow": INFLOW, "flip_inflow": FLIP_INFLOW}
FRAMES = 6


def run_arrays(run_dir: Path) -> dict:
    """Every array of every cache file of a run, and the bytes of its EXR slices."""
    out = {}
    for path in sorted((run_dir / "cache").glob("*.npz")):
        if path.name == "checkpoint.npz":
            continue
        with np.load(path) as data:
            out.update({f"{path.name}:{key}": data[key] for key in data.files})
    for path in sorted((run_dir / "exr").glob("*.exr")):
        out[f"exr/{path.name}"] = np.frombuffer(path.read_bytes(), dtype=np.uint8)
    return out


def simulate(kind: str, out: Path, frames: int | None = None, resume: bool = False) -> None:
    config = parse_config(CONFIGS[kind].format(frames=FRAMES, out=out))
    Simulation(config, out).run(frames=frames, resume=resume)


def assert_same_run(a: Path, b: Path, extra=()) -> None:
    """Every array of run a equal in run b, which has no others but `extra`."""
    x, y = run_arrays(a), run_arrays(b)
    assert len(x) > 0 and set(y) - set(x) <= set(extra) and set(x) <= set(y)
    for key in x:
        assert np.array_equal(x[key], y[key]), key


@pytest.mark.parametrize("kind", ["prescribed", "flip", "inflow", "flip_inflow"])
def test_a_run_is_the_same_bits_twice_on_one_and_two_threads_and_resumed(kind, tmp_path):
    first, second, single, resumed = (tmp_path / n for n in ("first", "second", "one", "resumed"))
    on_threads(2, simulate, kind, first)
    on_threads(2, simulate, kind, second)
    on_threads(1, simulate, kind, single)
    on_threads(2, simulate, kind, resumed, FRAMES // 2)
    on_threads(2, simulate, kind, resumed, None, True)
    assert frames_on_disk(first) == list(range(1, FRAMES + 1))
    for other in (second, single):
        assert_same_run(first, other)
    # a run stopped early writes its outputs on the config's schedule only (issue 35):
    # stopped at frame 3 of slices every 2 frames, it wrote none of frame 3's
    assert_same_run(first, resumed)


def test_a_flip_run_killed_and_resumed_is_the_same_bits(tmp_path):
    """SIGKILL (no clean-up at all) of a two-thread FLIP run, resumed on one thread."""
    reference, killed = tmp_path / "reference", tmp_path / "killed"
    on_threads(2, simulate, "flip", reference)
    config = tmp_path / "run.yaml"
    config.write_text(CONFIGS["flip"].format(frames=400, out=killed))
    env = dict(os.environ, TREEWIND_THREADS="parallel", NUMBA_NUM_THREADS="2")
    proc = subprocess.Popen(
        [sys.executable, "-m", "treewind.cli", "simulate", str(config)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
    )  # fmt: skip
    deadline = time.time() + 300
    while time.time() < deadline and len(frames_on_disk(killed)) < 3 and proc.poll() is None:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = frames_on_disk(killed)
    assert 3 <= len(done) < 400
    longer = parse_config(CONFIGS["flip"].format(frames=400, out=killed))
    on_threads(1, Simulation(longer, killed).run, max(FRAMES, len(done)), True)
    x, y = run_arrays(reference), run_arrays(killed)
    for key in x:  # the first FRAMES frames of the killed run, and its slices of them
        if key.startswith("frame.") or key.startswith("topology") or key in y:
            assert np.array_equal(x[key], y[key]), key


# --- the policy ------------------------------------------------------------------------


def test_threads_for_gives_one_thread_below_the_crossover_and_restores():
    start = numba.get_num_threads()
    with threads.forced("auto"):
        with threads.threads_for("pcg", 1000):  # 4 us of work
            assert numba.get_num_threads() == 1
        assert numba.get_num_threads() == start
        big = int(10 * threads.PARALLEL_MIN_SECONDS / threads.SERIAL_SECONDS_PER_ITEM["pcg"])
        with threads.threads_for("pcg", big):
            assert numba.get_num_threads() == start
    with threads.forced("serial"), threads.threads_for("pcg", 10**9):
        assert numba.get_num_threads() == 1
    with threads.forced("parallel"), threads.threads_for("pcg", 1):
        assert numba.get_num_threads() == start
    with pytest.raises(RuntimeError), threads.forced("auto"), threads.threads_for("g2p", 1):
        raise RuntimeError("a kernel failed")
    assert numba.get_num_threads() == start


def test_threads_policy_from_the_environment(monkeypatch):
    monkeypatch.setenv("TREEWIND_THREADS", "serial")
    assert threads.policy() == "serial"
    monkeypatch.setenv("TREEWIND_THREADS", "sometimes")
    with pytest.raises(TreewindInputError, match="TREEWIND_THREADS='sometimes'.*auto, serial"):
        threads.policy()
    # the command line says so in one paragraph, exit status 2, before any work
    result = CliRunner().invoke(cli, ["tree", "quaking_aspen", "--stats"])
    assert result.exit_code == 2 and "TREEWIND_THREADS" in result.output
    assert "Traceback" not in result.output
