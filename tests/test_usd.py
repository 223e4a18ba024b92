"""The USD cache of a run (issue 7, §3), read back with usd-core: stage metadata, one
linear BasisCurves per tree with a curve per branch chain, and points at several frames
equal to the cache's segment bases and tips and branch tips."""

import numpy as np
import pytest

pxr = pytest.importorskip("pxr")

from test_gltf_anim import run  # noqa: E402

from treewind.io.cache import open_run  # noqa: E402
from treewind.io.usd import branch_chains  # noqa: E402


def test_branch_chains_cover_every_segment_once():
    parent = np.array([-1, 0, 1, 1, 3, 3, 5])  # a trunk of 2, a fork, a fork again
    chains = branch_chains(parent)
    assert [c.tolist() for c in chains] == [[0, 1], [2], [3], [4], [5, 6]]


@pytest.fixture(scope="module")
def usd_run(tmp_path_factory):
    return run(tmp_path_factory.mktemp("usd"))


@pytest.mark.parametrize("frame", [1, 4, 10])
def test_points_equal_the_cache(usd_run, frame):
    from pxr import Usd, UsdGeom

    out = usd_run
    stage = Usd.Stage.Open(str(out / "usd" / "stand.usdc"))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == 24.0
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1.0, 10.0)
    r = open_run(out)
    topology, arrays = r.topology, r[frame]
    for t in range(2):
        curves = UsdGeom.BasisCurves(stage.GetPrimAtPath(f"/stand/tree{t:03d}"))
        assert curves.GetTypeAttr().Get() == UsdGeom.Tokens.linear
        counts = np.array(curves.GetCurveVertexCountsAttr().Get())
        points = np.array(curves.GetPointsAttr().Get(Usd.TimeCode(frame)))
        a, b = topology["tree_first"][t : t + 2]
        parent = np.where(
            topology["segment_parent"][a:b] >= 0, topology["segment_parent"][a:b] - a, -1
        )
        chains = branch_chains(parent)
        assert counts.tolist() == [len(c) + 1 for c in chains]
        expected = np.concatenate(
            [
                np.vstack([arrays["segment_base"][c[0] + a], arrays["segment_tip"][c + a]])
                for c in chains
            ]
        )
        assert np.array_equal(points, expected)
    tips = UsdGeom.Points(stage.GetPrimAtPath("/stand/tips"))
    assert np.array_equal(
        np.array(tips.GetPointsAttr().Get(Usd.TimeCode(frame))), arrays["tip_position"]
    )


def test_frame_range_and_every(tmp_path):
    from pxr import Usd, UsdGeom

    out = run(tmp_path, gltf="{enabled: false}")
    from treewind.io.usd import write_usd

    path = write_usd(tmp_path / "part.usdc", open_run(out), every=3, first=2, last=9)
    stage = Usd.Stage.Open(str(path))
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/stand/tree000"))
    assert curves.GetPointsAttr().GetTimeSamples() == [2.0, 5.0, 8.0, 9.0]
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (2.0, 9.0)
