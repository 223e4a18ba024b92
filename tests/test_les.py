"""The LES sub-grid closure (issue 33, step 2): Deardorff's (1980) one-equation model of
the sub-grid tke e [VALIDATION.md "Turbulent wind"; `treewind.physics.les`]."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from treewind.kernels.les import (
    EPS_BASE,
    EPS_SLOPE,
    KM_FACTOR,
    subgrid_energy_step,
)
from treewind.kernels.turbulence import cell_strain, normal_strain_squared
from treewind.parameters import default_tke_parameters
from treewind.physics.closure import friction_velocity
from treewind.physics.les import inflow_subgrid_energy, level_mixing_length
from treewind.physics.wind import Profile
from treewind.units import VON_KARMAN


def deardorff_rate(e, s2, rate, length, delta):
    """de/dt of the module equation, written out as Deardorff's terms."""
    k_m = KM_FACTOR * length * np.sqrt(max(e, 0.0))
    c_eps = EPS_BASE + EPS_SLOPE * length / delta
    return k_m * s2 - c_eps * max(e, 0.0) ** 1.5 / length - 2.0 * rate * e


@pytest.mark.parametrize(
    ("e0", "s2", "rate"),
    [
        (0.01, 4.0, 0.0),  # below its equilibrium with the shear: grows
        (2.0, 4.0, 0.0),  # above: decays toward it
        (0.3, 0.0, 0.0),  # no shear: Deardorff's decay
        (0.3, 0.0, 0.8),  # decay and the canopy's drag
        (0.05, 9.0, 1.5),  # all three
    ],
)
def test_the_step_is_the_equation_solved(e0, s2, rate):
    """The closed-form step against a tight numerical solution of de/dt = K_m S2 -
    C_eps e^(3/2) / l - 2 R e over 3 s (many time scales l / sqrt(e)); 1e-6 relative:
    the integrator's tolerance is 1e-10, and the closed form is exact, so what remains
    is round-off."""
    length, delta, t = 0.45, 0.5, 3.0
    exact = solve_ivp(
        lambda _, y: [deardorff_rate(y[0], s2, rate, length, delta)],
        (0.0, t), [e0], rtol=1e-10, atol=1e-14, method="LSODA",
    ).y[0, -1]  # fmt: skip
    assert subgrid_energy_step(e0, s2, rate, length, delta, t) == pytest.approx(exact, rel=1e-6)


def test_the_step_composes_and_holds_its_equilibrium():
    """Exact for coefficients frozen over the step: two half steps are one step (to
    round-off), so the result does not depend on how many wind steps a frame takes;
    and the balance e = 0.1 l^2 S2 / C_eps of production and dissipation is a fixed
    point."""
    length, delta, s2 = 0.5, 0.5, 2.5
    one = subgrid_energy_step(0.02, s2, 0.3, length, delta, 0.8)
    half = subgrid_energy_step(0.02, s2, 0.3, length, delta, 0.4)
    two = subgrid_energy_step(half, s2, 0.3, length, delta, 0.4)
    assert two == pytest.approx(one, rel=1e-12)
    balance = KM_FACTOR * length**2 * s2 / (EPS_BASE + EPS_SLOPE)
    assert subgrid_energy_step(balance, s2, 0.0, length, delta, 10.0) == pytest.approx(
        balance, rel=1e-12
    )


def test_the_strain_includes_the_normal_strains():
    """2 S_ij S_ij of a linear field u = (a x + b z, c y, -(a + c) z) (divergence-free):
    S_xx = a, S_yy = c, S_zz = -(a + c), S_xz = b / 2, so 2 S_ij S_ij = 2 (a^2 + c^2 +
    (a + c)^2) + b^2; exact on the MAC grid (central differences of a linear field).
    The off-diagonal sum alone (RANS's Q) misses the stagnation point's strain."""
    a, b, c, h = 0.7, 1.3, -0.4, 0.5
    nx, ny, nz = 6, 5, 7
    x = np.arange(nx + 1) * h
    yc = (np.arange(ny) + 0.5) * h
    zc = (np.arange(nz) + 0.5) * h
    u = a * x[:, None, None] + b * zc[None, None, :] + 0.0 * yc[None, :, None]
    v = c * (np.arange(ny + 1) * h)[None, :, None] + np.zeros((nx, 1, nz))
    w = -(a + c) * (np.arange(nz + 1) * h)[None, None, :] + np.zeros((nx, ny, 1))
    q = np.empty((nx, ny, nz))
    cell_strain(u, v, w, 1, False, h, 0.0, q)
    out = np.empty((nx, ny, nz))
    normal_strain_squared(u, v, w, h, q, out)
    expected = 2.0 * (a * a + c * c + (a + c) ** 2) + b * b
    np.testing.assert_allclose(out[:, :, 1:-1], expected, rtol=1e-12)


def test_the_inflow_energy_balances_the_log_layer_shear():
    """The approaching wind's e is the local equilibrium in the log layer's shear
    S = u* / (kappa z) (production = dissipation): one step of the budget in that shear
    leaves it; its K_m is a small part of the RANS nu_t = kappa u* z (the grid carries
    the rest of the turbulence), so it cannot damp the resolved eddies as RANS does."""
    profile = Profile.log(0.05, 10.0, 0.0)
    params = default_tke_parameters()
    delta = 0.5
    z = np.array([0.25, 2.25, 8.25])
    e = inflow_subgrid_energy(z, profile, 8.0, params, delta)[:, 0]
    ustar = friction_velocity(profile, 8.0)
    length = level_mixing_length(z, delta)
    s2 = (ustar / (VON_KARMAN * z)) ** 2
    for i in range(3):
        stepped = subgrid_energy_step(e[i], s2[i], 0.0, length[i], delta, 5.0)
        assert stepped == pytest.approx(e[i], rel=1e-9)
    k_m = KM_FACTOR * length * np.sqrt(e)
    assert np.all(k_m[1:] < 0.1 * VON_KARMAN * ustar * z[1:])
