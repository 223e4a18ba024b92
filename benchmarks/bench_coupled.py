"""Issue 34's table: the coupled frame against the empty box, in one run.

Each figure is a ratio of two timings taken minutes apart in the same run, so that a
noisy machine (its speed moved 4x between days in earlier notes, and 1.3x within an
hour) moves both sides together:

- the wind step per particle-step, the demo's and the 18-tree stand's, over the empty
  64 x 32 x 32 box's (uniform inflow, no tke: `bench_flip._box`), the quicker of the
  boxes timed just before and just after the runs;
  and, without a target, the demo's over the same box with the demo's wind physics (its
  log layer, the tke budget and the closure), which leaves what the trees add;
- 2 threads over 1, the demo and the stand (each in its own process,
  NUMBA_NUM_THREADS);
- the stand's coupled frame over its wind step plus its branch step (what the frame
  adds around the two: coupling, noise, drag, kinematics, output);
- the demo's frames per second without output (no cache, glTF, USD or EXR);
- the empty box's whole step over the plain-numba transfer loop's
  (`reference_transfers.py`, P2G + G2P + RK2 without pressure, timed on the same
  particles in the same process, right after each step: the median of the steps'
  ratios, in each of the four boxes).

Each run is timed after a one-frame warm-up in the same process (the compiled kernels
loaded), from the run's own stage clock: the wind's stages (`bench_flip.WIND_STAGES`)
and the frame loop's (branches, coupling, ...), each the median over the run's frames.
A frame is the frame loop's time (its stages' laps partition it); the run's head and
tail (the resolved config, the cache's topology, the run record) are reported apart,
once per run.
"""

import json
import sys
import time
from pathlib import Path
from tempfile import TemporaryDirectory

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
DEMO_CONFIG = ROOT / "configs" / "demo.yaml"
STAND_CONFIG = ROOT / "configs" / "stand18.yaml"
#: seconds of simulated time per run: 48 demo frames, 24 stand frames
DEMO_SECONDS, STAND_SECONDS = 2.0, 1.0
BOX = (64, 32, 32)
REAL_TIME_FPS = 24.0


def _config(path: Path, duration: float):
    """A shipped config for `duration` s with no output written: the cache, the glTF
    and the USD off, no EXR slices (the run's head still writes its resolved config and
    the cache's topology, reported apart)."""
    import yaml

    from treewind.config import parse_config

    data = yaml.safe_load(path.read_text())
    data["time"]["duration"] = duration
    data["time"].pop("frames", None)
    data["output"] = {
        "cache": {"enabled": False},
        "gltf": {"enabled": False},
        "usd": {"enabled": False},
    }
    return parse_config(yaml.safe_dump(data), source=str(path))


def _budget_box() -> tuple:
    """The empty box with the demo's wind physics: its log layer (z0 = 0.05 m, 4 m/s at
    10 m), the tke budget and the sub-grid closure at the config's defaults; (changes,
    profile, speed) for `bench_flip._box`."""
    from treewind.config.wind import TurbulenceConfig
    from treewind.parameters import closure_parameters, default_tke_parameters
    from treewind.physics.wind import Profile

    profile = Profile.log(roughness_length=0.05, reference_height=10.0, displacement_height=0.0)
    changes = {
        "tke": default_tke_parameters(),
        "closure": closure_parameters(TurbulenceConfig()),
    }
    return changes, profile, 4.0


def _frame(path: str, duration: float) -> dict:
    """One coupled run, in this process: the medians over its frames of the frame loop's
    time, its wind stages' and its branches' (robust to a burst of load on the host, which
    moved a run's mean by 1.2x), and each stage's per-frame median."""
    import statistics

    sys.path.insert(0, str(HERE))
    from bench_flip import WIND_STAGES

    from treewind.simulation import Simulation

    config = _config(Path(path), duration)
    with TemporaryDirectory() as tmp:
        Simulation(config, Path(tmp) / "warm").run(frames=1)
        sim = Simulation(config, Path(tmp) / "timed")
        snapshots = [{}]  # the clock's totals after each frame

        def after_frame(frame, last, t):
            snapshots.append(dict(sim.clock.totals))

        t0 = time.perf_counter()
        frames = sim.run(progress=after_frame)
        elapsed = time.perf_counter() - t0
    per_frame = [
        {k: v - before.get(k, 0.0) for k, v in after.items()}
        for before, after in zip(snapshots[:-1], snapshots[1:], strict=True)
    ]
    stages = sorted({k for frame in per_frame for k in frame})

    def median(values):
        return statistics.median(values)

    loop = [sum(frame.values()) for frame in per_frame]
    return {
        "frames": frames,
        # the frame loop (its stages' laps partition it); the run's head (the resolved
        # config, the topology: 0.27 s for the stand) and tail apart
        "s_per_frame": median(loop),
        "head_and_tail_s": elapsed - sum(loop),
        "wind_s_per_frame": median(
            [sum(v for k, v in frame.items() if k in WIND_STAGES) for frame in per_frame]
        ),
        "branches_s_per_frame": median([frame.get("branches", 0.0) for frame in per_frame]),
        "wind_steps_per_frame": sim.steps.wind_steps,
        "particles": sim.wind.particle_count,
        "segments": sim.forest.segment_count,
        "stages_s_per_frame": {
            k: median([frame.get(k, 0.0) for frame in per_frame]) for k in stages
        },
    }


def _in_process(kind: str, args: list, threads: int) -> dict:
    """This file's `kind` with `args` at `threads` numba threads (`run_in_process`)."""
    sys.path.insert(0, str(HERE))
    from bench_flip import run_in_process

    return run_in_process(__file__, kind, args, threads)


def _per_particle_step(run: dict) -> float:
    """ns of the wind step per particle-step of a coupled run."""
    return run["wind_s_per_frame"] / run["wind_steps_per_frame"] / run["particles"] * 1e9


def _stages(run: dict) -> str:
    return ", ".join(f"{k} {v * 1e3:.1f}" for k, v in run["stages_s_per_frame"].items())


def measure() -> dict:
    """Every run of the table: for the demo, then the stand, an empty box, the run on 2
    and on 1 thread, and another empty box; the demo's box with its wind physics too.
    Each coupled run is compared with the quicker of the boxes around it (the host's
    speed moved a box's median by 1.5x between two boxes of one run)."""
    runs = {}
    box = [list(BOX), 20]
    for name, path, seconds in (
        ("demo", DEMO_CONFIG, DEMO_SECONDS),
        ("stand18", STAND_CONFIG, STAND_SECONDS),
    ):
        before = _in_process("box", box, 2)
        if name == "demo":
            runs["budget box"] = _in_process("budget_box", box, 2)
        for threads in (2, 1):
            runs[name, threads] = _in_process("frame", [str(path), seconds], threads)
        after = _in_process("box", box, 2)
        runs["box", name] = min(before, after, key=lambda r: r["ns_per_particle_step"])
        runs["boxes", name] = (before, after)
    return runs


def table(runs: dict) -> list[dict]:
    """The issue's rows from `measure`'s runs: (figure, value(s), target, holds). The
    empty box's step over the reference is the median of its steps' ratios, in each of
    its four runs (all must hold)."""
    demo, demo1 = runs["demo", 2], runs["demo", 1]
    stand, stand1 = runs["stand18", 2], runs["stand18", 1]

    def wind_ratio(name):
        return _per_particle_step(runs[name, 2]) / runs["box", name]["ns_per_particle_step"]

    boxes = [*runs["boxes", "demo"], *runs["boxes", "stand18"]]
    rows = [
        ("stand18 wind step per particle-step / empty box's", [wind_ratio("stand18")],
         "<= 1.3", lambda v: v <= 1.3),
        ("demo wind step per particle-step / empty box's", [wind_ratio("demo")],
         "<= 1.3", lambda v: v <= 1.3),
        ("demo wind step per particle-step / the box's with the demo's budget and closure"
         " (no target)", [_per_particle_step(demo) / runs["budget box"]["ns_per_particle_step"]],
         "none", lambda v: True),
        ("stand18, 2 threads / 1 thread speed-up", [stand1["s_per_frame"] / stand["s_per_frame"]],
         ">= 1.5", lambda v: v >= 1.5),
        ("demo, 2 threads / 1 thread speed-up", [demo1["s_per_frame"] / demo["s_per_frame"]],
         ">= 1.5", lambda v: v >= 1.5),
        ("stand18 coupled frame / (its wind step + its branch step)",
         [stand["s_per_frame"] / (stand["wind_s_per_frame"] + stand["branches_s_per_frame"])],
         "<= 1.2", lambda v: v <= 1.2),
        ("demo, frames per second without output", [1.0 / demo["s_per_frame"]],
         f">= {REAL_TIME_FPS:.0f} (real time)", lambda v: v >= REAL_TIME_FPS),
        ("empty FLIP step / plain-numba transfer reference",
         [b["step_over_reference"] for b in boxes], "<= 1.1", lambda v: v <= 1.1),
    ]  # fmt: skip
    return [
        {"figure": name, "values": values, "target": target,
         "holds": all(bool(test(v)) for v in values)}
        for name, values, target, test in rows
    ]  # fmt: skip


def run() -> list[dict]:
    """`make bench`'s rows: the table, then each run's stage breakdown."""
    runs = measure()
    out = []
    for row in table(runs):
        out.append(
            {
                "benchmark": f"issue 34: {row['figure']}",
                "median_s": 0.0,
                "min_s": 0.0,
                "repeats": 0,
                "rate": " / ".join(f"{v:.2f}" for v in row["values"])
                + f" (target {row['target']}: {'holds' if row['holds'] else 'does not hold'})",
                "row": row,
            }
        )
    for name, box in (
        ("before the demo runs", runs["boxes", "demo"][0]),
        ("after the demo runs", runs["boxes", "demo"][1]),
        ("before the stand18 runs", runs["boxes", "stand18"][0]),
        ("after the stand18 runs", runs["boxes", "stand18"][1]),
        ("with the demo's budget and closure", runs["budget box"]),
    ):
        out.append(
            {
                "benchmark": f"issue 34: empty box {'x'.join(map(str, BOX))}, {name},"
                f" {box['particles']:,} particles, 2 threads",
                "median_s": box["median_s"],
                "min_s": box["min_s"],
                "repeats": box["repeats"],
                "rate": f"{box['ns_per_particle_step']:.0f} ns/particle-step; reference"
                f" {box['reference_ms']:.1f} ms (steps over it: median"
                f" {box['step_over_reference']:.2f}); stages ms: "
                + ", ".join(f"{k} {v:.1f}" for k, v in box["stages_ms"].items()),
                "result": box,
            }
        )
    for key in (("demo", 2), ("demo", 1), ("stand18", 2), ("stand18", 1)):
        r = runs[key]
        out.append(
            {
                "benchmark": f"issue 34: {key[0]}, {key[1]} thread{'s' if key[1] > 1 else ''}"
                f" ({r['frames']} frames, {r['segments']:,} segments,"
                f" {r['particles']:,} particles)",
                "median_s": r["s_per_frame"],
                "min_s": r["s_per_frame"],
                "repeats": r["frames"],
                "rate": f"{r['s_per_frame'] * 1e3:.1f} ms/frame (the run's head and tail"
                f" {r['head_and_tail_s']:.2f} s once); wind"
                f" {_per_particle_step(r):.0f} ns/particle-step; stages ms/frame: {_stages(r)}",
                "result": r,
            }
        )
    return out


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    if len(sys.argv) == 3 and sys.argv[1] == "box":
        from bench_flip import _box

        shape, steps = json.loads(sys.argv[2])
        print(json.dumps(_box(tuple(shape), steps, {})))
    elif len(sys.argv) == 3 and sys.argv[1] == "budget_box":
        from bench_flip import _box

        shape, steps = json.loads(sys.argv[2])
        print(json.dumps(_box(tuple(shape), steps, *_budget_box())))
    elif len(sys.argv) == 3 and sys.argv[1] == "frame":
        path, seconds = json.loads(sys.argv[2])
        print(json.dumps(_frame(path, seconds)))
    else:
        for row in run():
            print(row["benchmark"], "|", row["rate"])
