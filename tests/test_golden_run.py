"""The outputs of a prescribed run against its record: a refactor changes no result.

`configs/aspen_light_wind_prescribed.yaml` for its first 4 frames (every cache array, the
animated glTF and the EXR slice of frame 4, written every 4 frames) against
tests/data/golden_prescribed.json and .npz (`tests/golden.py`): bit for bit on a host
with the recorded numeric signature (numpy, numba, the C library, numpy's SIMD targets,
numba's CPU), and within the round-off
between hosts elsewhere (`golden.TOLERANCE`, 1e-9 of each array's scale, plus one ulp
of a float32 array's dtype).

Where two hosts part (issue 31). The record of issue 21, made on an Intel Xeon with
AVX-512 (numpy's X86_V4 loops, numba for skylake-avx512), failed on an AMD EPYC (X86_V3,
znver3) in 19 of 71 outputs. They parted in the tree's build, in numpy's float64 math
loops, which numpy dispatches per CPU (X86_V4 runs SVML-derived kernels, the others
the C library's or numpy's own AVX2 ones; `numpy.lib.introspect.opt_func_info`):
- topology `segment_radius_base`/`_tip`: `np.power` in the Weber-Penn taper, flare and
  child radii (X86_V4: SVML's pow);
- topology `leaf_rotation`: `np.arctan2` in the leaves' frames (X86_V4: SVML's atan2);
- frames 1-4 `base_moment`, `base_shear`, `peak_base_moment` from the first frame's
  substeps, and `joint_rotation` (float32, so a frame later), through the radii's
  masses and the joint stiffness `r**4` (`np.power` again).
tests/native/perturb_numpy_math.c stands in for such a host here (numpy's float64 math
nudged by an ulp): it parted the same outputs, and OpenBLAS's other kernels
(OPENBLAS_CORETYPE) parted the rest positions too (the child stems' frames were batched
3x3 matrix products through BLAS). Issue 31 moved these onto the C library's functions
through numba (`treewind.kernels.libm`) and products summed in one fixed order, which
are the same on every host of one C library: both stand-ins now give the record's bits
(the last test). The bits still depend on numpy's and numba's versions and on the CPU
numba compiles for, so those are the signature; a host that differs in it takes the
tolerance path.

History of the record: made before the frame loop was restructured (issue 16) and held
after it. Issue 18 changed the motion on purpose (implicit drag, one substep a frame)
and added `tip_wind`; issue 19 made the noise coherent; issue 20 wrote the glTF with its
own serialiser (same JSON and binary) and grew the stems through numba (points moved by
< 1e-12 m); issue 21 stored skin weights and joints as bytes. Issue 31 made the record
hold values and the host's signature, and made it again for the host-independent build
(the same trees to 1e-15 relative; the BLAS products had fused multiply-adds). Issue
33 made it again on purpose: the coherent noise is carried by one convection velocity
(the event's wind), no longer by each segment's own.

A bit-for-bit mismatch on the recorded host after a change of numpy, numba, the compiler
or the C library is not a bug in itself: look at what changed, then record again with
`python tests/test_golden_run.py --record` and say why in the commit.
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import golden  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "aspen_light_wind_prescribed.yaml"
RECORD = Path(__file__).resolve().parent / "data" / "golden_prescribed.json"
FRAMES = 4
SHIM = Path(__file__).resolve().parent / "native" / "perturb_numpy_math.c"


def simulate(out: Path, frames: int = FRAMES) -> Path:
    """`frames` frames of CONFIG into out, its EXR slices every FRAMES frames: a run
    stopped early keeps the config's schedule (issue 35), and the record holds frame
    FRAMES's slice (the config's every 12 would write none in 4 frames)."""
    from treewind.config import load_config
    from treewind.simulation import Simulation

    config = load_config(CONFIG)
    exr = config.output.exr.model_copy(update={"every": FRAMES})
    config = config.model_copy(update={"output": config.output.model_copy(update={"exr": exr})})
    Simulation(config, out).run(frames=frames)
    return out


@pytest.fixture(scope="module")
def golden_run(tmp_path_factory) -> Path:
    return simulate(tmp_path_factory.mktemp("golden"))


def _other_host(signature: dict) -> dict:
    return dict(signature, numpy_simd=signature["numpy_simd"] + " X86_V9", llvm_cpu="another-cpu")


def test_prescribed_run_matches_the_record(golden_run):
    verdict = golden.compare(golden_run, RECORD)
    assert not verdict.failures, verdict.message


def test_on_another_host_the_record_is_compared_within_round_off(golden_run):
    """A record whose signature is not this host's: the tolerance path, which this run
    passes, and passes with an output nudged by far less than the tolerance."""
    meta, _ = golden.read_record(RECORD)
    other = _other_host(meta["signature"])
    verdict = golden.compare(golden_run, RECORD, signature=other)
    assert verdict.path == "tolerance"
    assert not verdict.failures, verdict.message
    # 1e-12 relative: a thousandth of the tolerance, a few hundred ulps
    got = golden.output_arrays(golden_run)
    meta, values = golden.read_record(RECORD)
    name = "frame.0002.npz:base_moment"
    got[name] = got[name] * (1.0 + 1e-12)
    assert golden.compare_values(got, values, meta["exact"]) == []


def test_a_change_of_one_output_by_1e_6_fails_it_on_every_path(golden_run, tmp_path):
    """Each float output scaled by 1 + 1e-6 fails the tolerance path, named; one such
    change in a cache file fails the bit-for-bit path and the tolerance path."""
    meta, values = golden.read_record(RECORD)
    got = golden.output_arrays(golden_run)
    checked = 0
    for name, a in got.items():
        if a.dtype.kind != "f" or not np.any(a):
            continue  # an array of zeros has nothing to scale
        changed = dict(got)
        changed[name] = (a * (1.0 + 1e-6)).astype(a.dtype)
        failures = golden.compare_values(changed, values, meta["exact"])
        assert [f.split(":")[:-1] for f in failures] == [name.split(":")], (name, failures)
        checked += 1
    assert checked > 40  # the cache's float arrays, the glTF's views, the EXR's channels
    # the same change written into a copy of the run
    run = tmp_path / "run"
    shutil.copytree(golden_run, run)
    frame = run / "cache" / "frame.0003.npz"
    with np.load(frame) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["base_moment"] = arrays["base_moment"] * (1.0 + 1e-6)
    np.savez(frame, **arrays)
    for signature in (None, _other_host(meta["signature"])):
        verdict = golden.compare(run, RECORD, signature=signature)
        assert [f.split(":")[:2] for f in verdict.failures] == [["frame.0003.npz", "base_moment"]]
        assert "frame.0003.npz:base_moment" in verdict.message


def test_the_run_does_not_depend_on_numpy_dispatch_or_blas(golden_run, tmp_path):
    """The run's first 2 frames on a stand-in for another host: numpy's float64 math
    loops without their SIMD targets, each result nudged by an ulp
    (tests/native/perturb_numpy_math.c), and OpenBLAS on another kernel. Every cache
    array must be bit for bit this host's: nothing on the run's path goes through a
    computation whose bits depend on the CPU's SIMD (issue 31)."""
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None or not sys.platform.startswith("linux"):
        pytest.skip("needs a C compiler and LD_PRELOAD (Linux)")
    library = tmp_path / "perturb_numpy_math.so"
    subprocess.run(
        [compiler, "-O2", "-shared", "-fPIC", "-o", str(library), str(SHIM), "-ldl", "-lm"],
        check=True,
    )
    umath = np._core._multiarray_umath
    out = tmp_path / "run"
    env = dict(
        os.environ,
        LD_PRELOAD=str(library),
        NPY_DISABLE_CPU_FEATURES=" ".join(umath.__cpu_dispatch__),
        OPENBLAS_CORETYPE="Prescott",
    )
    script = (
        "import sys; sys.path.insert(0, sys.argv[1]); import test_golden_run as g;"
        " g.simulate(__import__('pathlib').Path(sys.argv[2]), frames=2)"
    )
    subprocess.run(
        [sys.executable, "-c", script, str(Path(__file__).parent), str(out)], check=True, env=env
    )
    # the stand-in is a different host: numpy's loops are nudged, treewind's libm is not
    probe = (
        "import numpy as np; from treewind.kernels import libm; x = np.array([0.3]);"
        " print(float(np.power(x, 1.7)[0]).hex(), float(libm.power(x, 1.7)[0]).hex())"
    )
    printed = subprocess.run(
        [sys.executable, "-c", probe], env=env, check=True, capture_output=True, text=True
    )
    numpy_power, libm_power = (float.fromhex(v) for v in printed.stdout.split())
    assert numpy_power == np.nextafter(0.3**1.7, np.inf)
    assert libm_power == 0.3**1.7
    here, there = golden.output_hashes(golden_run), golden.output_hashes(out)
    cache = sorted(k for k in there if k.startswith(("topology.npz", "frame.0001", "frame.0002")))
    assert len(cache) > 30
    differ = [k for k in cache if here[k] != there[k]]
    assert not differ, f"{len(differ)} outputs depend on the host's SIMD or BLAS: {differ}"


if __name__ == "__main__" and sys.argv[1:] == ["--record"]:
    from tempfile import TemporaryDirectory

    with TemporaryDirectory() as tmp:
        golden.write_record(simulate(Path(tmp)), RECORD)
    print(f"recorded {RECORD} and {RECORD.with_suffix('.npz')}")
