"""Issue 34: the tke stage's passes over the particles, fused. Each fused kernel gives the
bits of the kernels it replaces run one after the other, at one and two threads; the
bounded k-epsilon step finds its crossing of Durbin's bound only where the unbounded
step passes it; and the cells' mean tke the wind keeps between steps is what a fresh
count of its particles gives.

Every comparison here is exact (assert_array_equal): a fused pass does the same
floating-point operations in the same order per particle, and within a cell adds the
particles in row order, so nothing but bits can differ."""

import numpy as np
import pytest

from treewind.config.wind import TurbulenceConfig
from treewind.kernels.closure import (
    canopy_tke_sources,
    close_particle_tke,
    close_particle_tke_slabs,
    limit_length_scale,
    scale_particle_tke,
)
from treewind.kernels.threads import forced
from treewind.kernels.turbulence import (
    _riccati_step,
    advance_k_eps_bounded,
    advance_k_eps_bounded_sampled,
    advance_k_eps_bounded_slabs,
    cell_mean_tke,
    cell_mean_tke_sorted,
    durbin_time_scale,
    k_eps_step,
    k_eps_step_bounded,
    sample_cells,
)
from treewind.parameters import closure_parameters, default_flip_parameters, default_tke_parameters
from treewind.physics.flip import FlipWind
from treewind.physics.turbulence import advance_aeolian
from treewind.physics.wind import MeanWind, Profile

C_MU, C1, C2 = 0.09, 1.44, 1.92
K_FLOOR, EPS_FLOOR, THRESHOLD = 1e-6, 1e-8, 1e-6
PROFILE = Profile.log(roughness_length=0.05, reference_height=10.0, displacement_height=0.0)


def sheared_box(seed=3, steps=3, closure=True):
    """A 12 x 6 x 8 m box of 0.5 m cells under a log layer, with the budget and (closure)
    the sub-grid closure, stepped a few times: its particles in cell order, each with its
    own tke."""
    wind = MeanWind([0.0], [6.0], PROFILE, direction=0.0, gusts=None)
    params = default_flip_parameters(
        origin=(0.0, -3.0, 0.0), size=(12.0, 6.0, 8.0), cell=0.5, seed=seed,
        tke=default_tke_parameters(),
        closure=closure_parameters(TurbulenceConfig()) if closure else None,
    )  # fmt: skip
    flip = FlipWind(params, wind)
    t = 0.0
    for _ in range(steps):
        dt = flip.cfl_dt(1.0)
        flip.step(dt, t)
        t += dt
    assert flip.cell_ordered
    return flip


def varied_tke(flip, rng):
    """(n, 2): k in 1e-3..1 m^2/s^2, eps in 1e-3..10 m^2/s^3 at random (log-uniform), so
    that tau = k / eps spans 1e-4..1e3 s: every regime of the bounded step."""
    n = flip.particle_count
    k = 10.0 ** rng.uniform(-3.0, 0.0, n)
    eps = 10.0 ** rng.uniform(-3.0, 1.0, n)
    return np.column_stack([k, eps])


@pytest.mark.parametrize("policy", ["serial", "parallel"])
def test_the_budgets_pass_is_the_sampling_the_step_and_the_cell_means_in_turn(policy):
    """`advance_k_eps_bounded_sampled` = `sample_cells` of both strains then
    `advance_k_eps_bounded`; `advance_k_eps_bounded_slabs` = those, then
    `cell_mean_tke_sorted`: bit for bit, on strains that put particles in every regime
    (bounded from the start, crossing within the step, below the bound throughout)."""
    flip = sheared_box()
    rng = np.random.default_rng(0)
    tke = varied_tke(flip, rng)
    q_cells = 10.0 ** rng.uniform(-2.0, 1.5, flip.shape)
    strain_cells = q_cells * rng.uniform(1.0, 4.0, flip.shape)  # S_ij S_ij >= Q
    dt = 0.05
    constants = (C_MU, C1, C2, K_FLOOR, EPS_FLOOR, THRESHOLD)
    grid = (flip.origin, flip.h, flip.y_periodic)
    with forced(policy):
        q = np.empty(flip.particle_count)
        strain = np.empty(flip.particle_count)
        sample_cells(q_cells, flip.position, *grid, q)
        sample_cells(strain_cells, flip.position, *grid, strain)
        apart = tke.copy()
        advance_k_eps_bounded(apart, q, strain, dt, *constants)
        means_apart = np.empty(flip.shape + (2,))
        cell_mean_tke_sorted(flip.position, apart, flip.slab_start, flip.origin, flip.h,
                             K_FLOOR, EPS_FLOOR, means_apart)  # fmt: skip
        sampled = tke.copy()
        advance_k_eps_bounded_sampled(sampled, q_cells, strain_cells, flip.position, *grid, dt,
                                      *constants)  # fmt: skip
        slabs = tke.copy()
        means = np.empty(flip.shape + (2,))
        advance_k_eps_bounded_slabs(slabs, q_cells, strain_cells, flip.position,
                                    flip.slab_start, *grid, dt, *constants, means)  # fmt: skip
    np.testing.assert_array_equal(sampled, apart)
    np.testing.assert_array_equal(slabs, apart)
    np.testing.assert_array_equal(means, means_apart)
    assert not np.array_equal(apart, tke)  # the step did something


@pytest.mark.parametrize("policy", ["serial", "parallel"])
@pytest.mark.parametrize("canopy", [True, False])
def test_the_closing_pass_is_the_scaling_the_canopy_and_the_limit_in_turn(policy, canopy):
    """`close_particle_tke` = `scale_particle_tke`, `canopy_tke_sources`,
    `limit_length_scale` in turn; `close_particle_tke_slabs` = those then
    `cell_mean_tke_sorted`: bit for bit. With a canopy its cells are sparse (most have no
    drag: zeros, and an infinite mixing length); without, the (1, 1, 1) fields the
    closure passes then."""
    flip = sheared_box()
    rng = np.random.default_rng(1)
    tke = varied_tke(flip, rng)
    ratio = rng.uniform(0.5, 1.5, flip.shape + (2,))
    if canopy:
        reached = rng.random(flip.shape) < 0.2
        wake = np.where(reached, rng.uniform(0.0, 5.0, flip.shape), 0.0)
        sink = np.where(reached, rng.uniform(0.0, 2.0, flip.shape), 0.0)
        length = np.where(reached, rng.uniform(0.01, 1.0, flip.shape), np.inf)
    else:
        wake = sink = np.zeros((1, 1, 1))
        length = np.full((1, 1, 1), np.inf)
    dt, c4, c5, z0, l_max, kappa = 0.05, 0.78, 0.78, 0.05, 6.0, 0.41
    ground = float(flip.origin[2])
    with forced(policy):
        apart = tke.copy()
        scale_particle_tke(flip.position, apart, flip.origin, flip.h, ratio, K_FLOOR, EPS_FLOOR)
        canopy_tke_sources(flip.position, apart, flip.origin, flip.h, wake, sink, dt, c4, c5)
        limit_length_scale(flip.position, apart, flip.origin, flip.h, ground, z0, l_max, C_MU,
                           kappa, length)  # fmt: skip
        means_apart = np.empty(flip.shape + (2,))
        cell_mean_tke_sorted(flip.position, apart, flip.slab_start, flip.origin, flip.h,
                             K_FLOOR, EPS_FLOOR, means_apart)  # fmt: skip
        constants = (K_FLOOR, EPS_FLOOR, wake, sink, dt, c4, c5, ground, z0, l_max, C_MU,
                     kappa, length)  # fmt: skip
        fused = tke.copy()
        close_particle_tke(flip.position, fused, flip.origin, flip.h, ratio, *constants)
        slabs = tke.copy()
        means = np.empty(flip.shape + (2,))
        close_particle_tke_slabs(flip.position, slabs, flip.slab_start, flip.origin, flip.h,
                                 ratio, *constants, means)  # fmt: skip
    np.testing.assert_array_equal(fused, apart)
    np.testing.assert_array_equal(slabs, apart)
    np.testing.assert_array_equal(means, means_apart)


def test_the_bound_is_crossed_only_where_the_unbounded_step_passes_it():
    """The bounded step decides whether tau reaches Durbin's T_b within dt from the
    unbounded step's own tau1 (tau rises monotonically towards the Riccati's fixed point
    A > T_b), not from t* = (artanh(T_b / A) - artanh(tau0 / A)) / c. Before t* the step
    is the unbounded one, bit for bit; after it, the unbounded step to t* then the
    bounded regime (`test_the_bounded_step_is_the_bounded_equations_solved` checks that
    against the equations). tau0 = 0.2 s, T_b = 0.68 s, A = 1.7 s."""
    k0, eps0, q, strain_sq = 1.0, 5.0, 4.0, 4.0
    a, b = C2 - 1.0, (C1 - 1.0) * C_MU * 2.0 * q
    big, t_bound = np.sqrt(a / b), durbin_time_scale(strain_sq, C_MU)
    assert k0 / eps0 < t_bound < big
    crossing = (np.arctanh(t_bound / big) - np.arctanh(k0 / eps0 / big)) / np.sqrt(a * b)
    for dt in (0.5 * crossing, crossing * (1.0 - 1e-9)):
        unbounded = k_eps_step(k0, eps0, q, dt, C_MU, C1, C2, THRESHOLD)
        assert k_eps_step_bounded(k0, eps0, q, strain_sq, dt, C_MU, C1, C2, THRESHOLD) == (
            unbounded
        )
    for dt in (crossing * (1.0 + 1e-6), 2.0 * crossing):
        k1, eps1 = k_eps_step_bounded(k0, eps0, q, strain_sq, dt, C_MU, C1, C2, THRESHOLD)
        unbounded = k_eps_step(k0, eps0, q, dt, C_MU, C1, C2, THRESHOLD)
        assert unbounded[0] / unbounded[1] > t_bound  # the unbounded tau1 passes T_b
        assert k1 / eps1 > t_bound * (1.0 - 1e-12)
        # the same Riccati part as a step of t* alone
        kc, ec = _riccati_step(k0, k0 / eps0, q, crossing, a, b, big, C_MU, C1)
        assert (kc, ec) == k_eps_step(k0, eps0, q, crossing, C_MU, C1, C2, THRESHOLD)
    # continuity across t*: the two sides within the step's change over 2e-6 t*
    below = k_eps_step_bounded(k0, eps0, q, strain_sq, crossing * (1 - 1e-6), C_MU, C1, C2,
                               THRESHOLD)  # fmt: skip
    above = k_eps_step_bounded(k0, eps0, q, strain_sq, crossing * (1 + 1e-6), C_MU, C1, C2,
                               THRESHOLD)  # fmt: skip
    np.testing.assert_allclose(above, below, rtol=1e-5)


def fresh_cell_tke(flip):
    """The cells' mean tke counted again from the particles (the serial kernel)."""
    p = flip.params.tke
    out = np.empty(flip.shape + (2,))
    cell_mean_tke(flip.position, flip.tke, flip.origin, flip.h, p.k_floor, p.eps_floor, out)
    return out


@pytest.mark.parametrize("closure", [True, False])
def test_the_kept_cell_tke_is_a_fresh_count_until_the_particles_change(closure):
    """`FlipWind.cell_tke` keeps its cells from the end of a step (the closing pass's
    means, or its first count, issue 34) for the segments' samples, the slices and the
    next step's viscosity; after a step, after the budget run outside a step and after
    `load_state` it is what counting the particles again gives, and a caller changing
    its copy changes nothing."""
    flip = sheared_box(closure=closure)
    np.testing.assert_array_equal(flip.cell_tke(), fresh_cell_tke(flip))
    copy = flip.cell_tke()
    copy[:] = -1.0
    np.testing.assert_array_equal(flip.cell_tke(), fresh_cell_tke(flip))
    state = flip.state()
    advance_aeolian(flip, flip.params.tke, 0.2)
    np.testing.assert_array_equal(flip.cell_tke(), fresh_cell_tke(flip))
    flip.step(flip.cfl_dt(1.0), 1.0)
    kept = flip.cell_tke()
    np.testing.assert_array_equal(kept, fresh_cell_tke(flip))
    flip.load_state(state)
    after_load = flip.cell_tke()
    np.testing.assert_array_equal(after_load, fresh_cell_tke(flip))
    assert not np.array_equal(after_load, kept)  # not the cells of the stepped particles


def numpy_face_laplacian(q, between, c, y_periodic):
    """The momentum diffusion's operator as whole-array numpy flux differences (what the
    step ran before issue 34; kept here as the reference the kernel must match)."""
    out = np.zeros_like(q)
    for d in range(3):
        periodic = y_periodic and d == 1
        if periodic and c == 1:  # v with its duplicate face ny = face 0
            inner = q[:, :-1]
            flux = between[d] * (np.roll(inner, -1, axis=1) - inner)
            out[:, :-1] += flux - np.roll(flux, 1, axis=1)
        elif periodic:
            flux = between[d] * (np.roll(q, -1, axis=1) - q)
            out += flux - np.roll(flux, 1, axis=1)
        else:
            flux = between[d] * np.diff(q, axis=d)
            lo = [slice(None)] * 3
            hi = [slice(None)] * 3
            lo[d], hi[d] = slice(None, -1), slice(1, None)
            out[tuple(lo)] += flux
            out[tuple(hi)] -= flux
    if c == 0:
        out[0] = 0.0
    elif c == 1:
        out[:, -1] = 0.0
        if not y_periodic:
            out[:, 0] = 0.0
    else:
        out[:, :, 0] = 0.0
        out[:, :, -1] = 0.0
    return out


@pytest.mark.parametrize("policy", ["serial", "parallel"])
@pytest.mark.parametrize("y_periodic", [True, False])
@pytest.mark.parametrize("log_wall", [True, False])
def test_the_momentum_diffusion_kernel_is_the_numpy_flux_differences(policy, y_periodic, log_wall):
    """`kernels.closure.diffuse_faces` (three substeps in one kernel) = three substeps
    of q += scale `numpy_face_laplacian`, bit for bit, for u, v and w on a random
    viscosity, periodic and slip in y, with and without the log wall's factor."""
    from treewind.kernels.closure import diffuse_faces
    from treewind.physics.closure import pair_viscosity

    rng = np.random.default_rng(2)
    nx, ny, nz = 7, 5, 6
    nu = rng.uniform(0.01, 0.3, (nx, ny, nz))
    shapes = ((nx + 1, ny, nz), (nx, ny + 1, nz), (nx, ny, nz + 1))
    scale = 0.15 / 0.3
    for c, shape in enumerate(shapes):
        q = rng.normal(size=shape)
        between = [
            np.ascontiguousarray(pair_viscosity(nu, c, d, y_periodic, log_wall)) for d in range(3)
        ]
        want = q.copy()
        for _ in range(3):
            want += scale * numpy_face_laplacian(want, between, c, y_periodic)
        got = q.copy()
        with forced(policy):
            diffuse_faces(got, *between, c, y_periodic, scale, 3, np.empty_like(got))
        np.testing.assert_array_equal(got, want)
        assert not np.array_equal(got, q)
