"""FLIP wind solver: ms per step and per stage on empty wind boxes (uniform inflow, open
outflow, 8 particles per cell) at three sizes, after warm-up, medians over steps; peak
memory per particle; and seconds per frame of the coupled 18-tree stand.

Reference peer (issue 5): mantaflow at ~75 ms/step for 64 x 32 x 32 and ~690 ms/step
for 128 x 64 x 64 (390 MB) on these 2 cores; the thesis's stand took 4 s per frame in
Houdini. Each box runs in its own process so that its peak resident memory is its own.
"""

import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from tempfile import TemporaryDirectory

ROOT = Path(__file__).resolve().parents[1]
SIZES = (((32, 16, 16), 20), ((64, 32, 32), 10), ((128, 64, 64), 5))

STAND_CONFIG = ROOT / "configs" / "stand18.yaml"
#: The stages the FLIP wind laps on the run's clock (the rest are the frame loop's).
WIND_STAGES = ("p2g", "forces", "projection", "g2p+advection", "reseeding", "tke")


def _stand_config():
    """configs/stand18.yaml, 2 s, no cache written."""
    import yaml

    from treewind.config import parse_config

    data = yaml.safe_load(STAND_CONFIG.read_text())
    data["time"]["duration"] = 2.0
    data["output"] = {"cache": {"enabled": False}}
    return parse_config(yaml.safe_dump(data), source=str(STAND_CONFIG))


def _peak_rss() -> int:
    """This process's peak resident memory in bytes (VmHWM: getrusage's maxrss carries
    the parent's peak across exec on Linux)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _box(shape, steps) -> dict:
    """One empty box, in this process: medians per step and per stage, peak memory."""
    import numpy as np

    from treewind.parameters import default_flip_parameters
    from treewind.physics.flip import FlipWind
    from treewind.physics.wind import MeanWind, Profile

    before = _peak_rss()
    wind = MeanWind([0.0], [5.0], Profile.uniform(), direction=0.0, gusts=None)
    params = default_flip_parameters(origin=(0.0, -shape[1] / 2, 0.0), size=shape, cell=1.0, seed=0)
    flip = FlipWind(params, wind)
    t = 0.0
    for _ in range(3):  # warm-up: compilation or cache load
        dt = flip.cfl_dt(1.0)
        flip.step(dt, t)
        t += dt
    times, stages = [], []
    for _ in range(steps):
        dt = flip.cfl_dt(1.0)
        flip.clock.totals.clear()
        t0 = time.perf_counter()
        flip.clock.restart()
        flip.step(dt, t)
        times.append(time.perf_counter() - t0)
        stages.append(dict(flip.clock.totals))
        t += dt
    peak = _peak_rss() - before
    n = flip.particle_count
    median = statistics.median(times)
    return {
        "benchmark": f"FLIP step {shape[0]}x{shape[1]}x{shape[2]}, {n:,} particles",
        "median_s": median,
        "min_s": min(times),
        "repeats": steps,
        "rate": f"{n / median / 1e6:.2f} M particle-steps/s;"
        f" peak memory {peak / n:.0f} B/particle ({peak / 2**20:.0f} MiB);"
        f" PCG {flip.projection.last_iterations} iterations",
        "stages_ms": {k: 1e3 * statistics.median(s[k] for s in stages) for k in stages[0]},
        "particles": n,
        "peak_bytes": peak,
        "persistent_bytes_per_particle": flip.particles.nbytes,
        "pcg_iterations": int(np.int64(flip.projection.last_iterations)),
    }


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


def _stand() -> dict:
    from treewind.simulation import Simulation

    config = _stand_config()
    with TemporaryDirectory() as tmp:
        sim = Simulation(config, Path(tmp) / "warm")
        sim.run(frames=1)  # warm-up
        sim = Simulation(config, Path(tmp) / "timed")
        t0 = time.perf_counter()
        frames = sim.run()
        elapsed = time.perf_counter() - t0
    totals = sim.clock.totals
    wind_stages = {k: v / frames for k, v in totals.items() if k in WIND_STAGES}
    per_frame = {k: v / frames for k, v in totals.items() if k not in WIND_STAGES and v > 0}
    per_frame["flip"] = sum(wind_stages.values())  # the wind's step, its stages below
    return {
        "benchmark": f"coupled 18-tree aspen stand, 1.6 m grid, 12-15 m/s ({frames} frames,"
        f" {sim.steps.substeps} substeps/frame, {sim.forest.segment_count:,} segments,"
        f" {sim.wind.particle_count:,} particles)",
        "median_s": elapsed / frames,
        "min_s": elapsed / frames,
        "repeats": frames,
        "rate": f"{elapsed / frames:.2f} s/frame (issue 18's target <= 0.3 s at <= 2"
        " substeps; the first release's bench: 1.51 s at 19 substeps; the thesis: 4 s in"
        " Houdini); per frame: "
        + ", ".join(f"{k} {v:.2f} s" for k, v in per_frame.items())
        + "; inside the wind: "
        + ", ".join(f"{k} {v:.3f} s" for k, v in wind_stages.items()),
        "stages_s_per_frame": per_frame,
        "wind_stages_s_per_frame": wind_stages,
    }


def run() -> list[dict]:
    rows = []
    for shape, steps in SIZES:
        out = subprocess.run(
            [sys.executable, __file__, "box", json.dumps([shape, steps])],
            capture_output=True,
            text=True,
            check=True,
        )
        row = json.loads(out.stdout.strip().splitlines()[-1])
        row["rate"] += "; stages ms: " + ", ".join(
            f"{k} {v:.1f}" for k, v in row["stages_ms"].items()
        )
        rows.append(row)
    small, large = rows[0], rows[-1]
    growth = (large["median_s"] / small["median_s"]) / (large["particles"] / small["particles"])
    rows[-1]["rate"] += f"; cost/particle vs 32x16x16: {growth:.2f}x"
    rows += _tke_cost()
    rows.append(_stand())
    return rows


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "box":
        shape, steps = json.loads(sys.argv[2])
        print(json.dumps(_box(tuple(shape), steps)))
    else:
        for row in run():
            print(row)
