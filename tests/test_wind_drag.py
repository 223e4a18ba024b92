"""The mean wind (event x profile, gusts) and the segment drag law."""

import numpy as np
import pytest

from treewind.kernels.drag import segment_drag
from treewind.physics.wind import Gusts, MeanWind, Profile

RHO = 1.225


def drag(
    wind,
    velocity=(0, 0, 0),
    axis=(0, 0, 1),
    length=1.0,
    radius=0.05,
    leaf_area=0.0,
    cd_wood=1.2,
    cd_leaf=0.3,
    vogel=0.0,
    reference=5.0,
    with_jacobian=False,
):
    out = np.empty((1, 3))
    jacobian = np.empty((1, 3, 3))
    segment_drag(
        np.array([wind], float),
        np.array([velocity], float),
        np.array([axis], float),
        np.array([length]),
        np.array([radius]),
        np.array([leaf_area]),
        cd_wood,
        cd_leaf,
        RHO,
        0.5,
        vogel,
        reference,
        out,
        jacobian,
    )
    return (out[0], jacobian[0]) if with_jacobian else out[0]


@pytest.mark.parametrize(
    "case",
    [
        dict(wind=(7.0, 1.0, -2.0), axis=(0.6, 0.0, 0.8)),  # wood, oblique
        dict(wind=(3.0, -1.0, 0.5), radius=0.0, leaf_area=0.4),  # leaves below u_ref
        dict(wind=(12.0, 4.0, 1.0), radius=0.0, leaf_area=0.4, vogel=-0.6),  # streamlined
        dict(wind=(9.0, 2.0, 1.0), velocity=(1.0, -2.0, 0.5), leaf_area=0.2, vogel=-0.3),
    ],
)
def test_drag_jacobian_is_the_derivative_and_a_damping(case):
    """The implicit drag's J = dF/dw (kernels/drag.py) against central differences of F
    in the relative velocity (step 1e-6 m/s: truncation ~1e-12, round-off ~1e-10 of
    |F| ~ 10 N, so 1e-6 relative holds both), and symmetric positive semi-definite: the
    damping -J it puts on the segment never adds energy."""
    force, jac = drag(**case, with_jacobian=True)
    wind = np.array(case["wind"], float)
    fd = np.empty((3, 3))
    for c in range(3):
        step = np.zeros(3)
        step[c] = 1e-6
        plus = drag(**{**case, "wind": tuple(wind + step)})
        minus = drag(**{**case, "wind": tuple(wind - step)})
        fd[:, c] = (plus - minus) / 2e-6
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-6 * np.abs(force).max())
    np.testing.assert_allclose(jac, jac.T, atol=1e-12)
    assert np.linalg.eigvalsh(jac).min() >= -1e-12


def test_cylinder_in_cross_flow():
    """F = 1/2 rho C_d (2 r L) U^2 on a cylinder normal to the flow [Hoerner 1965]."""
    f = drag((10.0, 0, 0))
    assert f[0] == pytest.approx(0.5 * RHO * 1.2 * 0.1 * 1.0 * 100.0)
    assert f[1] == 0.0 and f[2] == 0.0


def test_cross_flow_principle_and_relative_velocity():
    """Flow along the axis does not drag the wood; a segment moving with the wind feels
    none; the drag follows the relative velocity U - v."""
    assert np.allclose(drag((0, 0, 10.0)), 0.0)
    assert np.allclose(drag((10.0, 0, 0), velocity=(10.0, 0, 0)), 0.0)
    oblique = drag((10.0, 0, 10.0))
    normal = drag((10.0, 0, 0))
    assert oblique[2] == pytest.approx(0.0)
    assert oblique[0] == pytest.approx(normal[0])


def test_leaf_drag_and_streamlining():
    """Leaves: 1/2 rho C_l (0.5 A) |U| U; with streamlining the area reconfigures as
    (U / U_ref)^b above U_ref (Vogel exponent b; b = -1 makes drag linear in U,
    as measured for crowns at high speed [Vollsinger et al. 2005])."""
    plain = drag((20.0, 0, 0), radius=1e-9, leaf_area=2.0)
    assert plain[0] == pytest.approx(0.5 * RHO * 0.3 * 1.0 * 400.0, rel=1e-6)
    streamlined = drag((20.0, 0, 0), radius=1e-9, leaf_area=2.0, vogel=-1.0, reference=5.0)
    assert streamlined[0] == pytest.approx(plain[0] * 5.0 / 20.0, rel=1e-6)
    f10 = drag((10.0, 0, 0), radius=1e-9, leaf_area=2.0, vogel=-1.0)[0]
    assert streamlined[0] / f10 == pytest.approx(2.0, rel=1e-6)  # linear in U


def test_log_profile():
    """u(z)/u(z_ref) = ln((z - d)/z0) / ln((z_ref - d)/z0) [neutral surface layer]."""
    p = Profile.log(roughness_length=0.1, reference_height=10.0, displacement_height=0.0)
    assert p.factor(np.array([10.0]))[0] == pytest.approx(1.0)
    assert p.factor(np.array([0.05]))[0] == 0.0  # below z0
    assert p.factor(np.array([1.0]))[0] == pytest.approx(np.log(10) / np.log(100))


def test_power_and_uniform_profiles():
    power = Profile.power(exponent=0.2, reference_height=10.0)
    assert power.factor(np.array([20.0]))[0] == pytest.approx(2**0.2)
    assert Profile.uniform().factor(np.array([0.0, 3.0])).tolist() == [0.0, 1.0]


def test_event_keys_and_gusts():
    wind = MeanWind([0.0, 2.0], [0.0, 10.0], Profile.uniform(), direction=90.0, gusts=None)
    assert wind.speed(1.0) == pytest.approx(5.0)
    assert wind.speed(5.0) == pytest.approx(10.0)  # held after the last key
    u = wind.velocity(np.array([[0.0, 0.0, 5.0]]), 1.0)[0]
    np.testing.assert_allclose(u, [0.0, 5.0, 0.0], atol=1e-12)  # blowing toward +y
    gusts = Gusts.draw(2.0, 1.0, 0.5, until=100.0, seed=3)
    assert gusts.onsets.size > 20
    again = Gusts.draw(2.0, 1.0, 0.5, until=100.0, seed=3)
    np.testing.assert_array_equal(gusts.onsets, again.onsets)
    peak = gusts.onsets[0] + 0.5  # the middle of the first gust
    assert gusts.factor(peak) >= 1.5 - 1e-12
