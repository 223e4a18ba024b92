"""FLIP wind solver (issue 20): ms per step and per stage on empty wind boxes (uniform
inflow, open outflow, 8 particles per cell) at three sizes, each with treewind's path
(multigrid-preconditioned projection to 1e-3, sorted float32 particles) and the first
release's (MIC(0) projection to 1e-5, chunked float64 particles) kept as options, at 1 and 2 numba
threads; the peer reference (a plain numba P2G + G2P + RK2 loop, no pressure:
`reference_transfers.py`) timed in the same process as each box, so that the transfers'
ratio to it does not depend on the machine's speed that day; peak memory per particle;
the aeolian tke step; and the coupled stand at three sizes.

Reference peer (issue 20): mantaflow (C++, OpenMP, float32) at 68.7 ms/step for
64 x 32 x 32 and 661 ms for 128 x 64 x 64 on these 2 cores, about 100 B a particle. Each
box runs in its own process, so that its peak resident memory is its own: the peak
(VmHWM, reset through /proc/self/clear_refs after the imports and a warm-up of the
compiled code) minus the resident memory before the box is made.
"""

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from tempfile import TemporaryDirectory

ROOT = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
SIZES = (((32, 16, 16), 20), ((64, 32, 32), 10), ((128, 64, 64), 5))
#: (label, FlipParameters changes): treewind's path and the first release's
PATHS = (
    ("treewind", {}),
    (
        "first release",
        {"pressure_solver": "mic0", "particle_layout": "chunked", "pressure_rtol": 1e-5},
    ),
)

STAND_CONFIG = ROOT / "configs" / "stand18.yaml"
#: The stages the FLIP wind laps on the run's clock (the rest are the frame loop's).
WIND_STAGES = ("p2g", "forces", "projection", "g2p+advection", "reseeding", "tke")
#: The coupled stand's sizes: rows x columns of configs/stand18.yaml's jittered stand.
STAND_SIZES = ((1, 2), (2, 3), (3, 6))


def _status(key: str) -> int:
    """A /proc/self/status figure in bytes (VmRSS, VmHWM)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) * 1024
    raise KeyError(key)


def _reset_peak() -> None:
    """Make VmHWM the current resident size (Linux: clear_refs 5)."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        pass


def _flip(shape, changes, profile=None, speed=5.0):
    """An empty box of 1 m cells, `changes` to the FlipParameters; a uniform inflow of
    `speed` m/s, or that `profile`'s."""
    from treewind.parameters import default_flip_parameters
    from treewind.physics.flip import FlipWind
    from treewind.physics.wind import MeanWind, Profile

    profile = Profile.uniform() if profile is None else profile
    wind = MeanWind([0.0], [speed], profile, direction=0.0, gusts=None)
    params = default_flip_parameters(
        origin=(0.0, -shape[1] / 2, 0.0), size=shape, cell=1.0, seed=0, **changes
    )
    return FlipWind(params, wind)


def _box(shape, steps, changes, profile=None, speed=5.0) -> dict:
    """One empty box, in this process: medians per step and per stage, the reference
    loop's step on the same particles, peak memory (`_flip`'s arguments)."""
    import numpy as np
    from reference_transfers import ReferenceTransfers

    warm = _flip(
        (8, 4, 4), changes, profile, speed
    )  # compiled code loaded before the memory is measured
    for _ in range(2):
        warm.step(warm.cfl_dt(1.0), 0.0)
    del warm
    _reset_peak()
    before = _status("VmRSS")
    flip = _flip(shape, changes, profile, speed)
    t = 0.0
    for _ in range(3):  # warm-up
        dt = flip.cfl_dt(1.0)
        flip.step(dt, t)
        t += dt
    peak = _status("VmHWM") - before
    reference = ReferenceTransfers(flip)
    reference.step(0.1)  # warm-up
    times, stages, ref_times = [], [], []
    for _ in range(steps):  # interleaved with the reference, so both see the same machine
        dt = flip.cfl_dt(1.0)
        flip.clock.totals.clear()
        t0 = time.perf_counter()
        flip.clock.restart()
        flip.step(dt, t)
        times.append(time.perf_counter() - t0)
        stages.append(dict(flip.clock.totals))
        t += dt
        t0 = time.perf_counter()
        reference.step(dt)
        ref_times.append(time.perf_counter() - t0)
    n = flip.particle_count
    median = statistics.median(times)
    stage_ms = {k: 1e3 * statistics.median(s[k] for s in stages) for k in stages[0]}
    reference_ms = 1e3 * statistics.median(ref_times)
    return {
        "median_s": median,
        "min_s": min(times),
        "repeats": steps,
        "particles": n,
        "ns_per_particle_step": median / n * 1e9,
        "stages_ms": stage_ms,
        "transfers_ms": stage_ms["p2g"] + stage_ms["g2p+advection"],
        "reference_ms": reference_ms,
        # each step over the reference step timed right after it: both see the same
        # machine, so a slow minute moves neither this median nor the ratio's
        "step_over_reference": statistics.median(
            a / b for a, b in zip(times, ref_times, strict=True)
        ),
        "peak_bytes": peak,
        "peak_bytes_per_particle": peak / n,
        "iterations": int(np.int64(flip.projection.last_iterations)),
    }


def run_in_process(script: str, kind: str, args: list, threads: int) -> dict:
    """`script`'s `kind` with `args` (JSON), in its own process with
    NUMBA_NUM_THREADS=threads; the JSON result it prints last."""
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    out = subprocess.run(
        [sys.executable, script, kind, json.dumps(args)],
        capture_output=True, text=True, check=True, env=env,
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def _in_process(kind: str, args: list, threads: int) -> dict:
    """This file's `kind` ("box" or "stand") with `args` (`run_in_process`)."""
    return run_in_process(__file__, kind, args, threads)


def boxes() -> list[dict]:
    """Every box, path and thread count: the table rows and the scaling table."""
    rows, results = [], {}
    for shape, steps in SIZES:
        for label, changes in PATHS:
            for threads in (1, 2):
                r = _in_process("box", [shape, steps, changes], threads)
                results[shape, label, threads] = r
    for shape, _ in SIZES:
        new, old = results[shape, "treewind", 2], results[shape, "first release", 2]
        name = "x".join(map(str, shape))
        stages = ", ".join(f"{k} {v:.1f}" for k, v in new["stages_ms"].items())
        old_stages = ", ".join(f"{k} {v:.1f}" for k, v in old["stages_ms"].items())
        rows.append(
            {
                "benchmark": f"FLIP step {name}, {new['particles']:,} particles",
                "median_s": new["median_s"],
                "min_s": new["min_s"],
                "repeats": new["repeats"],
                "rate": f"{new['ns_per_particle_step']:.0f} ns/particle-step"
                f" (first release {old['ns_per_particle_step']:.0f}: "
                f"{old['median_s'] / new['median_s']:.2f}x faster);"
                f" projection {new['stages_ms']['projection']:.1f} ms, {new['iterations']} it."
                f" (first release {old['stages_ms']['projection']:.1f} ms,"
                f" {old['iterations']} it.);"
                f" transfers {new['transfers_ms']:.1f} ms = "
                f"{new['transfers_ms'] / new['reference_ms']:.2f}x the plain-numba reference"
                f" ({new['reference_ms']:.1f} ms; first release"
                f" {old['transfers_ms'] / old['reference_ms']:.2f}x);"
                f" peak memory {new['peak_bytes_per_particle']:.0f} B/particle (first release"
                f" {old['peak_bytes_per_particle']:.0f}); stages ms: {stages};"
                f" first release: {old_stages}",
                "treewind": new,
                "first_release": old,
            }
        )
    small, large = SIZES[0][0], SIZES[-1][0]
    growth = (
        results[large, "treewind", 2]["ns_per_particle_step"]
        / results[small, "treewind", 2]["ns_per_particle_step"]
    )
    rows[-1]["rate"] += f"; cost/particle vs {'x'.join(map(str, small))}: {growth:.2f}x"
    for label, _ in PATHS:
        cells = []
        for shape, _ in SIZES:
            one, two = results[shape, label, 1], results[shape, label, 2]
            cells.append(
                f"{'x'.join(map(str, shape))}: {one['median_s'] * 1e3:.0f} / "
                f"{two['median_s'] * 1e3:.0f} ms ({one['median_s'] / two['median_s']:.2f}x)"
            )
        rows.append(
            {
                "benchmark": f"scaling, FLIP step, {label}, 1 / 2 threads",
                "median_s": results[large, label, 2]["median_s"],
                "min_s": results[large, label, 2]["min_s"],
                "repeats": 0,
                "rate": "; ".join(cells),
            }
        )
    return rows


def _tke_cost() -> list[dict]:
    """The aeolian tke step (strain + k-epsilon) per particle, both strain methods, on the
    32 x 16 x 16 box (the particle method is ~250x the grid's)."""
    from treewind.parameters import default_flip_parameters, default_tke_parameters
    from treewind.physics.flip import FlipWind
    from treewind.physics.turbulence import advance_aeolian
    from treewind.physics.wind import MeanWind, Profile

    rows = []
    # the log profile of the former defaults: z0 = 0.1 m, 10 m reference, no displacement
    profile = Profile.log(roughness_length=0.1, reference_height=10.0, displacement_height=0.0)
    for strain, repeats in (("grid", 20), ("particles", 3)):
        params = default_tke_parameters(strain=strain)
        wind = MeanWind([0.0], [5.0], profile, direction=0.0, gusts=None)
        flip = FlipWind(
            default_flip_parameters(
                origin=(0.0, -8.0, 0.0), size=(32, 16, 16), cell=1.0, tke=params
            ),
            wind,
        )
        advance_aeolian(flip, params, 0.1)  # warm-up
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            advance_aeolian(flip, params, 0.1)
            times.append(time.perf_counter() - t0)
        median = statistics.median(times)
        n = flip.particle_count
        rows.append(
            {
                "benchmark": f"aeolian tke step, strain: {strain}, 32x16x16 ({n:,} particles)",
                "median_s": median,
                "min_s": min(times),
                "repeats": repeats,
                "rate": f"{median / n * 1e9:.0f} ns/particle;"
                f" {n / median / 1e6:.2f} M particle-steps/s",
            }
        )
    return rows


def _stand_config(rows: int, cols: int, duration: float):
    """configs/stand18.yaml with rows x cols trees, `duration` s, no cache written."""
    import yaml

    from treewind.config import parse_config

    data = yaml.safe_load(STAND_CONFIG.read_text())
    data["time"]["duration"] = duration
    data["stand"]["rows"], data["stand"]["cols"] = rows, cols
    data["output"] = {"cache": {"enabled": False}}
    return parse_config(yaml.safe_dump(data), source=str(STAND_CONFIG))


def _stand(rows: int, cols: int, duration: float) -> dict:
    """The coupled stand, in this process: build time and seconds per frame."""
    from treewind.simulation import Simulation

    config = _stand_config(rows, cols, duration)
    with TemporaryDirectory() as tmp:
        sim = Simulation(config, Path(tmp) / "warm")
        sim.run(frames=1)  # warm-up
        t0 = time.perf_counter()
        sim = Simulation(config, Path(tmp) / "timed")
        setup = time.perf_counter() - t0
        t0 = time.perf_counter()
        frames = sim.run()
        elapsed = time.perf_counter() - t0
    totals = sim.clock.totals
    wind_stages = {k: v / frames for k, v in totals.items() if k in WIND_STAGES}
    per_frame = {k: v / frames for k, v in totals.items() if k not in WIND_STAGES and v > 0}
    per_frame["flip"] = sum(wind_stages.values())
    return {
        "trees": rows * cols,
        "frames": frames,
        "substeps": sim.steps.substeps,
        "segments": sim.forest.segment_count,
        "particles": sim.wind.particle_count,
        "setup_s": setup,
        "s_per_frame": elapsed / frames,
        "stages_s_per_frame": per_frame,
        "wind_stages_s_per_frame": wind_stages,
    }


def stands() -> list[dict]:
    """The coupled stand at three sizes and 1 and 2 threads; the full stand's row."""
    results = {}
    for rows, cols in STAND_SIZES:
        for threads in (1, 2):
            results[rows, cols, threads] = _in_process("stand", [rows, cols, 1.0], threads)
    full = results[STAND_SIZES[-1] + (2,)]
    out = [
        {
            "benchmark": f"coupled 18-tree aspen stand, 1.6 m grid, 12-15 m/s ({full['frames']}"
            f" frames, {full['substeps']} substeps/frame, {full['segments']:,} segments,"
            f" {full['particles']:,} particles)",
            "median_s": full["s_per_frame"],
            "min_s": full["s_per_frame"],
            "repeats": full["frames"],
            "rate": f"{full['s_per_frame']:.2f} s/frame (issue 20's target <= 0.15 s; the"
            f" first release's bench: 1.51 s at 19 substeps); set-up {full['setup_s']:.1f} s;"
            " per frame: "
            + ", ".join(f"{k} {v:.3f} s" for k, v in full["stages_s_per_frame"].items())
            + "; inside the wind: "
            + ", ".join(f"{k} {v:.3f} s" for k, v in full["wind_stages_s_per_frame"].items()),
            "result": full,
        }
    ]
    cells = []
    for rows, cols in STAND_SIZES:
        one, two = results[rows, cols, 1], results[rows, cols, 2]
        cells.append(
            f"{rows * cols} trees ({two['segments']:,} segments): {one['s_per_frame']:.2f} /"
            f" {two['s_per_frame']:.2f} s/frame ({one['s_per_frame'] / two['s_per_frame']:.2f}x)"
        )
    out.append(
        {
            "benchmark": "scaling, coupled stand, 1 / 2 threads",
            "median_s": full["s_per_frame"],
            "min_s": full["s_per_frame"],
            "repeats": 0,
            "rate": "; ".join(cells),
        }
    )
    return out


def run() -> list[dict]:
    return boxes() + _tke_cost() + stands()


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    if len(sys.argv) == 3 and sys.argv[1] == "box":
        shape, steps, changes = json.loads(sys.argv[2])
        print(json.dumps(_box(tuple(shape), steps, changes)))
    elif len(sys.argv) == 3 and sys.argv[1] == "stand":
        rows, cols, duration = json.loads(sys.argv[2])
        print(json.dumps(_stand(rows, cols, duration)))
    else:
        for row in run():
            print(row["benchmark"], "|", row["rate"])
