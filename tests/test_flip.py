"""The FLIP wind solver on its own [Zhu & Bridson 2005; Bridson 2015, ch. 5 and 7]:
projection, free stream, a sheared inflow, particle counts, determinism.
A still porous block exchanged on the grid (`physics.exchange.StillPorousBody`) slows
the flow inside it; the exchange itself is tested in test_exchange.py."""

import numpy as np
import pytest

from treewind.kernels.pressure import apply_laplacian
from treewind.parameters import default_flip_parameters, default_tke_parameters
from treewind.physics.exchange import StillPorousBody
from treewind.physics.flip import FlipWind
from treewind.physics.wind import MeanWind, Profile

U0 = 5.0


def box(lateral="periodic", profile=None, size=(16.0, 8.0, 8.0), seed=1, body=None, **kw):
    wind = MeanWind([0.0], [U0], profile or Profile.uniform(), direction=0.0, gusts=None)
    params = default_flip_parameters(
        origin=(0.0, -size[1] / 2, 0.0), size=size, cell=1.0, lateral=lateral, seed=seed, **kw
    )
    if body is None:
        return FlipWind(params, wind)
    return FlipWind(params, wind, body.points, body.drag, two_way=True)


def run(flip, steps, cfl=1.0):
    t = 0.0
    for _ in range(steps):
        dt = flip.cfl_dt(cfl)
        flip.step(dt, t)
        t += dt
    return flip


@pytest.mark.parametrize("solver", ["multigrid", "mic0"])
@pytest.mark.parametrize("lateral", ["periodic", "slip"])
def test_projection_makes_a_random_field_divergence_free(lateral, solver):
    """After projection to a relative residual of 1e-6, max |div u| < 1e-4 U / h
    [Bridson 2015, §5] (the default 1e-3 is chosen by its effect on the validation
    cases, not on a random field); the CG residual meets its tolerance and the solution
    solves the Poisson system, with either preconditioner."""
    flip = box(lateral, pressure_rtol=1e-6, pressure_solver=solver)
    rng = np.random.default_rng(0)
    for grid in (flip.u, flip.v, flip.w):
        grid[:] = U0 * rng.normal(size=grid.shape)
    flip._boundaries(0.0)
    from treewind.kernels.pressure import divergence

    b = np.empty(flip.shape)
    divergence(flip.u, flip.v, flip.w, b)
    flip.project()
    assert np.abs(flip.divergence()).max() * flip.h / U0 < 1e-4
    assert flip.projection.last_residual <= flip.params.pressure_rtol
    As = np.empty(flip.shape)
    apply_laplacian(flip.projection.pressure, True, flip.y_periodic, As)
    # the solver's own stopping rule, |A s - b| <= rtol |b| (b = -div here), recomputed
    residual = np.linalg.norm(As + b) / np.linalg.norm(b)
    assert residual <= flip.params.pressure_rtol * (1 + 1e-9)


@pytest.mark.parametrize("lateral", ["periodic", "slip"])
def test_free_stream_stays_uniform(lateral):
    """A uniform inflow through an empty box stays uniform to 1% after 200 steps."""
    flip = run(box(lateral), 200)
    assert np.abs(flip.u / U0 - 1.0).max() < 0.01
    assert np.abs(flip.v).max() < 0.01 * U0 and np.abs(flip.w).max() < 0.01 * U0


@pytest.mark.parametrize("transfer", ["flip", "apic"])
def test_log_law_inflow_holds_across_the_box(transfer):
    """A log-law inflow (z0 = 0.05 m, 10 m reference) with the surface layer's stresses
    on (the ground's wall stress, u*^2 through the sky, the eddy viscosity of the
    approaching layer, kappa u* z: the closure without the budget) stays within 5% of
    itself across the box after 200 steps from the second layer up (issue 5; issue 19):
    at every x station the mean profile (the lateral mean at each height, as a wind
    profile is defined) is compared with the inflow face's. The first layer is held
    within 10%: the FLIP/PIC blend's numerical diffusion there, a P2G-G2P round trip
    pulling the first face a sixth of the way to the second at the PIC share 1 - r
    each step, is (1 - r) h^2 / (6 dt) ~ 0.07 m^2/s, 40% of the physical kappa u* z
    between the two layers (APIC has none: 3% there). Without the stresses the slip
    ground lets the first layer run away."""
    profile = Profile.log(roughness_length=0.05, reference_height=10.0, displacement_height=0.0)
    flip = run(box(profile=profile, size=(48.0, 8.0, 16.0), transfer=transfer), 200)
    inflow = flip.u[0].mean(axis=0)  # (nz,)
    mean_profiles = flip.u[1:].mean(axis=1)  # (nx, nz)
    assert np.abs(mean_profiles[:, 1:] / inflow[1:] - 1.0).max() < 0.05
    assert np.abs(mean_profiles[:, 0] / inflow[0] - 1.0).max() < 0.10
    # the drag is what holds it: off, the first layer runs away from the log law
    loose = run(
        box(profile=profile, size=(48.0, 8.0, 16.0), transfer=transfer, ground_drag=False), 200
    )
    assert np.abs(loose.u[1:].mean(axis=1) / loose.u[0].mean(axis=0) - 1.0).max() > 0.05


def test_particle_count_stays_in_band():
    """With inflow and outflow the particle count stays within 10% of the target over
    500 steps (reseeding sparse cells, thinning crowded ones)."""
    flip = box(size=(12.0, 6.0, 6.0))
    target = flip.shape[0] * flip.shape[1] * flip.shape[2] * flip.params.particles_per_cell
    counts = []
    t = 0.0
    for _ in range(500):
        dt = flip.cfl_dt(1.0)
        flip.step(dt, t)
        t += dt
        counts.append(flip.particle_count)
    counts = np.array(counts)
    assert np.abs(counts / target - 1.0).max() < 0.10


def test_same_seed_same_particles():
    a, b = run(box(seed=4), 20), run(box(seed=4), 20)
    assert a.position.tobytes() == b.position.tobytes()
    assert a.velocity.tobytes() == b.velocity.tobytes()
    c = run(box(seed=5), 20)
    assert a.position.tobytes() != c.position.tobytes()


def porous_block(centre=(6.0, 0.0, 4.0), half=1.5, rate=8.0, spacing=0.5):
    """A still cube of foliage: drag points on a lattice, du/dt = -rate |u| u inside
    (rate 1/m, the drag constant per unit volume: C_d A = 2 rate spacing^3 a point)."""
    axis = np.arange(-half + spacing / 2, half, spacing)
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    points = grid + np.array(centre)
    return StillPorousBody(points, np.full(len(points), 2 * rate * spacing**3), 1.0)


def test_porous_block_slows_the_flow_inside_and_keeps_mass():
    """With the block's drag every step, the flow slows inside it and speeds up around
    it, and mass is conserved: the volume flux through every x plane is the inflow's.

    The bound 1e-4 of the inflow's flux: at the default pressure tolerance (1e-3 of the
    step's divergence, chosen by its effect on the validation cases) the residual
    divergence moves a plane's flux by 4e-5 of the inflow's here (1.3e-7 at 1e-5): the
    bound holds that with a margin of 2.5 and fails a projection ten times looser."""
    block = porous_block()
    flip = box(size=(16.0, 8.0, 8.0), body=block)
    t = 0.0
    for _ in range(60):
        dt = flip.cfl_dt(1.0)
        block.step(flip, t, dt)
        t += dt
    inside = flip.grid_velocity(np.array([[6.0, 0.0, 4.0]]))[0, 0]
    beside = flip.grid_velocity(np.array([[6.0, 3.5, 4.0]]))[0, 0]
    assert inside < 0.8 * U0
    assert beside > U0
    flux = flip.u.sum(axis=(1, 2)) * flip.h**2  # m^3/s through each x plane of faces
    assert np.abs(flux / flux[0] - 1.0).max() < 1e-4


def _affine_round_trip(transfer, layout="sorted"):
    """Grid -> particles -> grid for a linear shear u = a z; returns the largest error on
    interior faces (m/s)."""
    flip = box(transfer=transfer, particle_layout=layout)
    z = flip.origin[2] + (np.arange(flip.shape[2]) + 0.5) * flip.h
    flip.u[:] = 0.7 * z[None, None, :]
    flip.v[:] = 0.0
    flip.w[:] = 0.0
    exact = flip.u.copy()
    from treewind.kernels.transfer import grid_to_particles_apic, sample_velocity

    if transfer == "apic":
        grid_to_particles_apic(
            flip.u,
            flip.v,
            flip.w,
            flip.position,
            flip.velocity,
            flip.affine,
            flip.origin,
            flip.h,
            flip.y_periodic,
        )
    else:
        sample_velocity(
            flip.u,
            flip.v,
            flip.w,
            flip.position,
            flip.origin,
            flip.h,
            flip.y_periodic,
            flip.velocity,
        )
    flip._to_grid()
    return np.abs(flip.u - exact)[:, :, 1:-1].max()


@pytest.mark.parametrize("layout", ["sorted", "chunked"])
def test_apic_transfers_an_affine_field_exactly(layout):
    """APIC [Jiang et al. 2015] carries each particle's velocity gradient, so a linear
    field survives grid -> particles -> grid exactly (to round-off); the plain
    trilinear (PIC) average of the same particles does not.

    Round-off: float64 particles (chunked) 1e-12 m/s; the sorted layout stores
    velocities as float32, each rounded by at most half an ulp, and a face is a weighted
    mean of them, so its error is below eps32 x max |u| (5.25 m/s here: 6e-7 m/s)."""
    tolerance = 1e-12 if layout == "chunked" else np.finfo(np.float32).eps * 0.7 * 7.5
    assert _affine_round_trip("apic", layout) < tolerance
    assert _affine_round_trip("flip", layout) > 1e-3


def test_apic_free_stream():
    flip = run(box(transfer="apic"), 100)
    assert np.abs(flip.u / U0 - 1.0).max() < 0.01
    assert np.abs(flip.divergence()).max() * flip.h / U0 < 1e-4


def test_the_sorted_layout_keeps_cell_order_and_its_p2g_is_the_chunked_one():
    """After steps (particles leaving, reseeded and thinned), the sorted layout's
    particles are in cell order and slab_start gives each x slab's rows; its P2G (three
    passes of slabs three apart) gives the chunked P2G's faces on the same particles to
    round-off (the sums only change order), with no private copies of the grids."""
    from treewind.kernels.transfer import P2G_CHUNKS, particles_to_grid

    flip = run(box(), 12)
    assert flip.particles["position"].dtype == np.float32
    g = np.floor((flip.position.astype(np.float64) - flip.origin) / flip.h).astype(np.int64)
    nx, ny, nz = flip.shape
    cell = (g[:, 0] * ny + g[:, 1]) * nz + g[:, 2]
    assert np.all(np.diff(cell) >= 0)
    np.testing.assert_array_equal(flip.slab_start, np.searchsorted(g[:, 0], np.arange(nx + 1)))
    flip._to_grid()
    sorted_faces = [grid.copy() for grid in (flip.u, flip.v, flip.w)]
    grids = [np.zeros_like(grid) for grid in sorted_faces]
    weights = [np.zeros_like(grid) for grid in sorted_faces]
    faces = sum(grid.size for grid in grids)
    particles_to_grid(
        flip.position.astype(np.float64), flip.velocity.astype(np.float64), flip.origin,
        flip.h, flip.y_periodic, *grids, *weights, np.zeros((P2G_CHUNKS, 2 * faces)),
        np.zeros((0, 3, 3)),
    )  # fmt: skip
    for got, want, weight in zip(sorted_faces, grids, weights, strict=True):
        reached = weight > 0
        np.testing.assert_allclose(got[reached], want[reached], rtol=0, atol=1e-12 * U0)


def test_the_sorted_layouts_cell_means_of_tke_are_the_serial_kernels_bits():
    """`cell_mean_tke_sorted` (parallel over the x slabs of the sorted rows) gives the
    serial `cell_mean_tke`'s cell means bit for bit, on one and two threads: within a
    cell both add the particles in row order."""
    from treewind.kernels.threads import forced
    from treewind.kernels.turbulence import cell_mean_tke

    flip = run(box(tke=default_tke_parameters()), 12)
    p = flip.params.tke
    serial = np.empty(flip.shape + (2,))
    cell_mean_tke(flip.position, flip.tke, flip.origin, flip.h, p.k_floor, p.eps_floor, serial)
    assert flip._cell_ordered
    for policy in ("serial", "parallel"):
        with forced(policy):
            flip.forget_cell_tke()  # counted again, not the cells kept since the step
            np.testing.assert_array_equal(flip.cell_tke(), serial)


@pytest.mark.parametrize("layout", ["sorted", "chunked"])
def test_both_layouts_hold_the_free_stream(layout):
    """A uniform inflow stays uniform (1%) and divergence-free in either particle layout
    (the first release's is kept for comparison: `wind.particle_layout`)."""
    flip = run(box(particle_layout=layout, pressure_solver="mic0" if layout == "chunked"
                   else "multigrid"), 40)  # fmt: skip
    assert np.abs(flip.u / U0 - 1.0).max() < 0.01
    assert np.abs(flip.divergence()).max() * flip.h / U0 < 1e-4


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_thinning_by_marks_keeps_the_particles_thin_crowded_keeps(seed):
    """The sorted layout thins crowded cells by marking rows (`mark_thinned`) where the
    chunked layout drops them (`thin_crowded`): with the same random numbers both must
    keep the same particles, so that the two layouts make the same choices. Cells of 2-40
    particles, a target of 8, some rows already leaving (-1); ties in the draws (the
    draws rounded to 1/16) are broken by row order in both."""
    from treewind.physics.particles import mark_thinned, thin_crowded

    rng = np.random.default_rng(seed)
    cells, target = 60, 8
    cell_of = rng.integers(0, cells, 1500).astype(np.int32)
    cell_of[rng.random(1500) < 0.1] = -1
    flat = np.bincount(cell_of[cell_of >= 0], minlength=cells)
    crowded = flat > 1.5 * target
    assert crowded.sum() > 10

    class RoundedDraws:
        """A generator whose draws tie often (both functions call random(n) once)."""

        def __init__(self, seed):
            self.rng = np.random.default_rng(seed)

        def random(self, n):
            return np.floor(self.rng.random(n) * 16) / 16

    kept_rows = np.flatnonzero(cell_of >= 0)
    keep = thin_crowded(cell_of[kept_rows], np.flatnonzero(crowded), cells, target, RoundedDraws(7))
    expected = cell_of.copy()
    expected[kept_rows[~keep]] = -1
    marked = cell_of.copy()
    draws = RoundedDraws(7).random(int(flat[crowded].sum()))
    mark_thinned(marked, crowded, draws, target)
    np.testing.assert_array_equal(marked, expected)
    after = np.bincount(marked[marked >= 0], minlength=cells)
    np.testing.assert_array_equal(after[crowded], target)
    np.testing.assert_array_equal(after[~crowded], flat[~crowded])


def test_the_ground_stress_acts_on_the_horizontal_speed():
    """The ground's wall stress on the first layer, tau = C |U_h| u with C = (kappa /
    ln(z1 / z0))^2 [the log law's drag; Richards & Hoxey 1993], for a uniform wind at
    45 degrees (u = v = 5 m/s): each component loses dt C sqrt(2) 5 / h of itself over a
    step, implicitly, u / (1 + dt C |U_h| / h). With |u| and |v| apart (the old rule) it
    lost dt C 5 / h: sqrt(2) too little stress [issue 33's review]. A wind along x alone
    is unchanged by the new rule to the bit (v = 0)."""
    import math

    from treewind.physics.closure import VON_KARMAN

    profile = Profile.log(roughness_length=0.05, reference_height=10.0, displacement_height=0.0)
    flip = box(profile=profile, size=(8.0, 8.0, 8.0), ground_drag=True)
    flip.u[:] = 5.0
    flip.v[:] = 5.0
    dt = 0.1
    z1 = float(flip._cell_z[0] - flip.origin[2])
    c = (VON_KARMAN / math.log(z1 / 0.05)) ** 2
    flip.closure.surface_stresses(flip, 0.0, dt)
    expected = 5.0 / (1.0 + dt * c * math.hypot(5.0, 5.0) / flip.h)
    np.testing.assert_allclose(flip.u[:, :, 0], expected, rtol=1e-12)
    np.testing.assert_allclose(flip.v[:, :, 0], expected, rtol=1e-12)
    along = box(profile=profile, size=(8.0, 8.0, 8.0), ground_drag=True)
    along.u[:] = 5.0
    along.v[:] = 0.0
    along.closure.surface_stresses(along, 0.0, dt)
    assert np.array_equal(
        along.u[:, :, 0], np.full_like(along.u[:, :, 0], 5.0 / (1.0 + dt * c * 5.0 / along.h))
    )
