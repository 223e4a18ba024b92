"""k-epsilon as the sub-grid model of the resolved wind (issue 19; physics/closure.py,
kernels/closure.py): the diffusion operators against their exact discrete and
continuous solutions, the canopy sources' equilibrium (Sanz 2003), the length-scale
limiter, the realizability bound, and the empty box holding the neutral surface layer
(Richards & Hoxey 1993)."""

import numpy as np
import pytest

from treewind.kernels.closure import (
    canopy_tke_sources,
    cell_diffusion,
    eddy_viscosity,
    face_laplacian_into,
    limit_length_scale,
)
from treewind.physics.closure import (
    friction_velocity,
    log_layer_sigma_eps,
    pair_viscosity,
    substeps,
)
from treewind.physics.wind import Profile


def face_diffusion(q, nu, c, y_periodic, scale, out):
    """scale div(nu grad q) on the faces of component c, into out."""
    between = [np.ascontiguousarray(pair_viscosity(nu, c, d, y_periodic)) for d in range(3)]
    laplacian = np.empty_like(q)
    face_laplacian_into(q, *between, c, y_periodic, laplacian)
    out[:] = scale * laplacian


def test_cell_diffusion_conserves_and_spreads_as_the_heat_kernel():
    """No flux through any wall (top_ratio 1): the sum is kept to round-off. A narrow
    bump in a large box spreads with variance 2 D t per axis (the heat kernel)."""
    n, h, diffusivity, dt = 41, 0.1, 0.02, 0.05
    scale = dt / h**2  # D dt / h^2 = 0.1 < 1/6
    f = np.zeros((n, n, n))
    f[n // 2, n // 2, n // 2] = 1.0
    d = np.full_like(f, diffusivity)
    change = np.empty_like(f)
    steps = 100  # sigma = 0.45 m: the walls, 2 m off, hold < 1e-4 of the mass
    for _ in range(steps):
        cell_diffusion(f, d, False, 1.0, scale, change)
        f += change
    assert f.sum() == pytest.approx(1.0, rel=1e-12)
    x = (np.arange(n) - n // 2) * h
    variance = np.sum(f.sum(axis=(1, 2)) * x**2)
    # forward Euler's lattice walk adds exactly 2 D dt to the variance a step
    assert variance == pytest.approx(2 * diffusivity * steps * dt, rel=1e-4)


def test_face_diffusion_decays_a_shear_mode_at_its_discrete_and_continuous_rates():
    """u(z) = cos(pi (k + 1/2) / nz) on the u faces (no flux at the ground and sky
    along z, nothing along x, y: uniform): forward Euler decays it by exactly
    1 - scale nu (2 - 2 cos(pi / nz)) a step, i.e. at nu (pi / H)^2 to O(h^2)."""
    nx, ny, nz, h, nu_value = 4, 3, 32, 0.25, 0.3
    z = (np.arange(nz) + 0.5) / nz
    u = np.broadcast_to(np.cos(np.pi * z), (nx + 1, ny, nz)).copy()
    nu = np.full((nx, ny, nz), nu_value)
    dt = 0.1 * h**2 / nu_value
    scale = dt / h**2
    change = np.empty_like(u)
    face_diffusion(u, nu, 0, True, scale, change)
    free = change[1:]  # the inflow face is fixed
    factor = 1.0 - scale * nu_value * (2.0 - 2.0 * np.cos(np.pi / nz))
    np.testing.assert_allclose(u[1:] + free, factor * u[1:], rtol=1e-12, atol=1e-14)
    assert np.all(change[0] == 0.0)
    rate = -np.log(factor) / dt
    height = nz * h
    assert rate == pytest.approx(nu_value * (np.pi / height) ** 2, rel=2e-3)


def test_face_diffusion_keeps_fixed_faces_and_conserves_inside_a_closed_box():
    """w: the ground and sky faces are fixed (no change); the sum of the free faces'
    changes is the flux through the fixed ones only; with w = 0 there, a bump in w at
    the box's middle is conserved while it is far from them."""
    rng = np.random.default_rng(0)
    nx, ny, nz = 6, 5, 8
    nu = rng.uniform(0.1, 0.5, (nx, ny, nz))
    w = np.zeros((nx, ny, nz + 1))
    w[3, 2, 4] = 1.0
    change = np.empty_like(w)
    face_diffusion(w, nu, 2, True, 0.1, change)
    assert np.all(change[:, :, 0] == 0.0) and np.all(change[:, :, nz] == 0.0)
    assert change.sum() == pytest.approx(0.0, abs=1e-14)
    assert change[3, 2, 4] < 0 and change[2, 2, 4] > 0 and change[3, 2, 5] > 0


def test_explicit_substeps_keep_the_diffusion_number():
    assert substeps(0.1, 0.5, 0.0) == 1
    n = substeps(0.1, 0.5, 10.0)
    assert 0.1 / n * 10.0 / 0.25 <= 0.15 < 0.1 / (n - 1) * 10.0 / 0.25


def test_sigma_eps_holds_the_log_layer():
    """Richards & Hoxey 1993: kappa^2 / ((C_eps2 - C_eps1) sqrt(C_mu)) = 1.167 for the
    standard constants (0.41, 1.92, 1.44, 0.09)."""
    assert log_layer_sigma_eps(0.09, 1.44, 1.92) == pytest.approx(0.41**2 / (0.48 * 0.3))
    assert log_layer_sigma_eps(0.09, 1.44, 1.92) == pytest.approx(1.167, abs=1e-3)


def test_realizability_bounds_the_eddy_viscosity_in_strong_strain():
    """nu_t = C_mu k min(k / eps, 0.6 / (sqrt 6 C_mu S)), S = sqrt(S_ij S_ij) (Durbin
    1996): plain k^2/eps in weak strain and in a log layer's shear (S k / eps =
    1 / sqrt(2 C_mu) = 2.36 < 2.72), bounded by 0.6 k / (sqrt 6 S) in strong strain."""
    c_mu = 0.09
    k = np.full((3, 1, 1), 1.0)
    eps = np.full((3, 1, 1), 0.01)
    shear = 1.0 / np.sqrt(c_mu) * 0.01 / 1.0  # a log layer's du/dz: du/dz k / eps = 1/sqrt(C_mu)
    # a simple shear has Q = 2 S_13^2 = (du/dz)^2 / 2; the third cell S = sqrt(Q) = 100 1/s
    q = np.array([1e-6, 0.5 * shear**2, 1e4]).reshape(3, 1, 1)
    out = np.empty((3, 1, 1))
    eddy_viscosity(k, eps, q, c_mu, out)
    assert out[0, 0, 0] == pytest.approx(c_mu * 1.0 / 0.01)
    assert out[1, 0, 0] == pytest.approx(c_mu * 1.0 / 0.01)  # the log layer: unbounded
    assert out[2, 0, 0] == pytest.approx(0.6 / (np.sqrt(6.0) * 100.0))


def test_canopy_sources_reach_the_sanz_equilibrium():
    """In a steady wind U through foliage, S_k = beta_p C_d a U^3 - beta_d C_d a U k
    vanishes at k = (beta_p / beta_d) U^2 [Sanz 2003, eq. 14: the in-canopy limit of
    k / U^2]; the implicit update reaches it from above and below, at any dt."""
    beta_p, beta_d, drag, speed = 1.0, 5.03, 0.4, 3.0  # C_d a = 0.4 1/m
    wake = np.full((1, 1, 1), beta_p * drag * speed**3)
    sink = np.full((1, 1, 1), beta_d * drag * speed)
    position = np.full((2, 3), 0.5)
    tke = np.array([[0.01, 0.001], [20.0, 5.0]])
    for dt in (0.05, 5.0):
        state = tke.copy()
        for _ in range(400):
            canopy_tke_sources(position, state, np.zeros(3), 1.0, wake, sink, dt, 0.78, 0.78)
        np.testing.assert_allclose(state[:, 0], beta_p / beta_d * speed**2, rtol=1e-6)
        assert np.all(state > 0)


def test_length_scale_limiter_caps_only_what_outgrows_the_flow():
    """l = C_mu^(3/4) k^(3/2) / eps is kept <= min(kappa (z + z0), l_max, the cell's
    canopy mixing length); a particle in a log layer (l = kappa z exactly) is left
    alone. In foliage of C_d a = 2 1/m the bound is Harman & Finnigan's 2 beta^3 L_c =
    0.054 / 2 m."""
    from treewind.physics.closure import canopy_mixing_length

    c_mu, kappa, z0 = 0.09, 0.41, 0.05
    ustar, z = 0.4, 3.0
    k_log, eps_log = ustar**2 / np.sqrt(c_mu), ustar**3 / (kappa * (z + z0))
    position = np.array([[0.5, 0.0, z], [0.5, 0.0, z], [0.5, 0.0, 50.0], [1.5, 0.0, 50.0]])
    tke = np.array([[k_log, eps_log], [k_log, 1e-6], [1.0, 1e-6], [1.0, 1e-6]])
    cells = np.full((2, 1, 1), np.inf)
    cells[1] = canopy_mixing_length(np.array([2.0]))[0]  # the second cell holds foliage
    limit_length_scale(position, tke, np.array([0.0, -0.5, 0.0]), 1.0, 0.0, z0, 8.0, c_mu,
                       kappa, cells)  # fmt: skip
    assert tke[0, 1] == eps_log
    length = c_mu**0.75 * tke[:, 0] ** 1.5 / tke[:, 1]
    assert length[1] == pytest.approx(kappa * (z + z0))
    assert length[2] == pytest.approx(8.0)
    assert length[3] == pytest.approx(2 * 0.3**3 / 2.0)


def test_the_empty_box_holds_the_neutral_surface_layer():
    """Richards & Hoxey 1993: with the log inflow, its k = u*^2 / sqrt(C_mu) and eps =
    u*^3 / (kappa z), the ground's wall stress and u*^2 through the sky, the box keeps
    u and k within 10% of the log layer from two cells up (the issue's band; the
    validation runs the full 60 s). 20 s here: the air crosses the 32 m box 2.5 times,
    so the profile at the box's end is the closure's, not the inflow's."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "validation"))
    from surface_layer import surface_layer

    z, u, k, u_log, k_log, _ = surface_layer(duration=20.0, size=(32.0, 4.0, 12.0), cell=1.0)
    above = z >= 2.0
    np.testing.assert_array_less(np.abs(u[above] / u_log[above] - 1), 0.10)
    np.testing.assert_array_less(np.abs(k[above] / k_log[above] - 1), 0.10)


def test_friction_velocity_of_the_log_profile():
    profile = Profile.log(roughness_length=0.05, reference_height=10.0, displacement_height=0.0)
    assert friction_velocity(profile, 4.0) == pytest.approx(0.41 * 4.0 / np.log(200.0))
    assert friction_velocity(Profile.uniform(), 4.0) == 0.0
