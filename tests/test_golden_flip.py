"""The outputs of a coupled FLIP run against its record: a refactor of the wind changes no
result (issue 34).

`tests/test_golden_run.py` records a prescribed run, which steps no FLIP wind, no
particles' k-epsilon budget and no closure. This record is `configs/demo.yaml` (one
aspen two-way coupled with the FLIP wind, the budget on the particles, the sub-grid
closure) for its first 4 frames: every cache array and the two EXR slices of frame 4
(wind velocity, k and eps on the vertical plane through the tree and across the crown),
without the glTF and the USD (the prescribed record covers their writers). Compared as
that record is (`tests/golden.py`): bit for bit on a host with the recorded numeric
signature, within `golden.TOLERANCE` of each array's scale elsewhere.

Made for issue 34, whose fused passes had been checked against runs' hashes by hand.
A bit-for-bit mismatch after a change of numpy, numba or the compiler is not a bug in
itself: look at what changed, then record again with
`python tests/test_golden_flip.py --record` and say why in the commit.
"""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import golden  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "demo.yaml"
RECORD = Path(__file__).resolve().parent / "data" / "golden_flip_demo.json"
FRAMES = 4


def simulate(out: Path) -> Path:
    """FRAMES frames of CONFIG into out: the cache and its EXR slices every FRAMES
    frames, no glTF or USD."""
    from treewind.config import load_config
    from treewind.simulation import Simulation

    config = load_config(CONFIG)
    output = config.output.model_copy(
        update={
            "exr": config.output.exr.model_copy(update={"every": FRAMES}),
            "gltf": config.output.gltf.model_copy(update={"enabled": False}),
            "usd": config.output.usd.model_copy(update={"enabled": False}),
        }
    )
    Simulation(config.model_copy(update={"output": output}), out).run(frames=FRAMES)
    return out


@pytest.fixture(scope="module")
def flip_run(tmp_path_factory) -> Path:
    return simulate(tmp_path_factory.mktemp("golden_flip"))


def test_the_coupled_flip_run_matches_the_record(flip_run):
    verdict = golden.compare(flip_run, RECORD)
    assert not verdict.failures, verdict.message


def test_the_record_holds_the_wind(flip_run):
    """The record is of a coupled wind: its slices carry the budget's k and eps, and the
    cache the wind and tke each segment met."""
    arrays = golden.output_arrays(flip_run)
    slices = [name for name in arrays if name.startswith("exr/")]
    assert any(name.endswith(":k") for name in slices), slices
    assert any(name.endswith(":eps") for name in slices), slices
    meta, _ = golden.read_record(RECORD)
    assert set(meta["hashes"]) == set(golden.output_hashes(flip_run))


if __name__ == "__main__" and sys.argv[1:] == ["--record"]:
    from tempfile import TemporaryDirectory

    with TemporaryDirectory() as tmp:
        golden.write_record(simulate(Path(tmp)), RECORD)
    print(f"recorded {RECORD} and {RECORD.with_suffix('.npz')}")
