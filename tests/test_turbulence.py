"""The tke budget [Selino 2011, §3.1; issue 6]: the k-epsilon step against the closed-form
decay [3.6-3.8] and against a fine ODE integration of [3.1-3.3]; both strain methods on
a linear shear against the closed-form production; tke carried by the particles;
reseeded particles taking their neighbours' tke; the arboreal sequence of Fig. 3.4;
and tke appearing in the wake of a porous crown and not upstream (Fig. 4.5)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from treewind.kernels.turbulence import advance_k_eps, k_eps_step
from treewind.parameters import default_flip_parameters, default_tke_parameters
from treewind.physics.exchange import StillPorousBody
from treewind.physics.flip import FlipWind
from treewind.physics.particles import neighbour_means
from treewind.physics.turbulence import ArborealTke, particle_strain
from treewind.physics.wind import MeanWind, Profile

C_MU, C1, C2 = 0.09, 1.44, 1.92
N = 1.0 / (C2 - 1.0)  # 1.0870


def step_many(k, eps, q, dt, steps, floors=(1e-300, 1e-300)):
    tke = np.array([[k, eps]])
    out = [tke[0].copy()]
    for _ in range(steps):
        advance_k_eps(tke, np.array([q]), dt, C_MU, C1, C2, floors[0], floors[1], 1e-6)
        out.append(tke[0].copy())
    return np.array(out)


def test_decay_without_production_follows_the_power_law():
    """P = 0: k = k0 (1 + t/t0)^(-n), eps = eps0 (1 + t/t0)^(-(n+1)), t0 = n k0/eps0
    [Selino 2011, eqs. 3.6-3.8] to 1%, and the exponent fitted over 10-100 t0 is
    n = 1/(C_eps2 - 1) = 1.087 +- 0.01 (issue 6). (Measured grid turbulence decays
    with n of about 1.2-1.3; the model is not tuned to it.) Floors far below."""
    k0, eps0 = 0.5, 0.05
    t0 = N * k0 / eps0
    dt = 0.05 * t0
    path = step_many(k0, eps0, 0.0, dt, 2000)
    t = dt * np.arange(len(path))
    np.testing.assert_allclose(path[:, 0], k0 * (1 + t / t0) ** -N, rtol=0.01)
    np.testing.assert_allclose(path[:, 1], eps0 * (1 + t / t0) ** -(N + 1), rtol=0.01)
    window = (t >= 10 * t0) & (t <= 100 * t0)
    slope = np.polyfit(np.log1p(t[window] / t0), np.log(path[window, 0]), 1)[0]
    assert -slope == pytest.approx(1.087, abs=0.01)


@pytest.mark.parametrize("dt", [0.05, 0.5, 5.0])
def test_homogeneous_shear_matches_the_ode(dt):
    """Constant strain Q: (k, eps) after 20 s match [3.1-3.3] integrated finely
    (solve_ivp, rtol 1e-10), at small and large steps: the step is the closed-form
    solution for constant Q, so only round-off separates them (1e-6 allows for the
    ODE solver's own error over the growth)."""
    q = 0.5  # 1/s^2: a shear du/dz = 1 1/s gives Q = 2 (1/2)^2 = 0.5
    k0, eps0 = 0.01, 0.002

    def rhs(_, y):
        k, eps = y
        production = C_MU * k**2 / eps * 2 * q
        return [production - eps, C1 * production * eps / k - C2 * eps**2 / k]

    steps = int(round(20.0 / dt))
    ref = solve_ivp(rhs, (0.0, steps * dt), [k0, eps0], rtol=1e-10, atol=1e-14).y[:, -1]
    ours = step_many(k0, eps0, q, dt, steps)[-1]
    np.testing.assert_allclose(ours, ref, rtol=1e-6)


@pytest.mark.parametrize("ratio", [1e-2, 0.3, 0.999, 1.001, 3.0, 1e4])
def test_one_step_matches_the_ode_on_both_branches(ratio):
    """A single 0.1 s step from tau = k / eps at `ratio` times the equilibrium
    A = sqrt(a / b) (tau < A: the tanh branch; tau > A: the coth branch; near 1 both
    sides of the switch; 1e-2 keeps the production above the step's 1e-6 eps
    threshold, below which it is dropped) against [3.1-3.3] integrated with solve_ivp
    at rtol 1e-12.
    The step is the closed form, written with the addition theorems (no arctanh of a
    ratio near 1); 1e-8 leaves room for the ODE solver's error only (the previous form
    through arctanh erred by up to 3e-11 where tau/A is large)."""
    q, k0 = 0.5, 0.01
    a, b = C2 - 1.0, (C1 - 1.0) * C_MU * 2.0 * q
    eps0 = k0 / (ratio * np.sqrt(a / b))

    def rhs(_, y):
        k, eps = y
        production = C_MU * k**2 / eps * 2 * q
        return [production - eps, C1 * production * eps / k - C2 * eps**2 / k]

    ref = solve_ivp(rhs, (0.0, 0.1), [k0, eps0], method="DOP853", rtol=1e-12, atol=0.0).y[:, -1]
    ours = k_eps_step(k0, eps0, q, 0.1, C_MU, C1, C2, 1e-6)
    np.testing.assert_allclose(ours, ref, rtol=1e-8)


def test_the_step_is_stable_where_eps_over_k_is_large():
    """The stiff corner: eps/k = 1e3 1/s with a 1 s step stays finite and positive and
    equals the closed-form decay."""
    k, eps = k_eps_step(1e-3, 1.0, 0.0, 1.0, C_MU, C1, C2, 1e-6)
    t0 = N * 1e-3 / 1.0
    assert k == pytest.approx(1e-3 * (1 + 1.0 / t0) ** -N, rel=1e-12)
    assert np.isfinite(eps) and eps > 0


def box(tke=None, size=(16.0, 8.0, 8.0), speed=5.0, seed=0, body=None):
    wind = MeanWind([0.0], [speed], Profile.uniform(), direction=0.0, gusts=None)
    params = default_flip_parameters(
        origin=(0.0, -size[1] / 2, 0.0), size=size, cell=1.0, seed=seed,
        tke=tke or default_tke_parameters(),
    )  # fmt: skip
    if body is None:
        return FlipWind(params, wind)
    return FlipWind(params, wind, body.points, body.drag, two_way=True)


def test_both_strain_methods_give_the_closed_form_production_on_a_linear_shear():
    """u = gamma z: S_xz = gamma/2, so Q = 2 S_xz^2 = gamma^2/2 and P = 2 nu_t Q =
    nu_t gamma^2 [Selino 2011, eqs. 3.3-3.5]. Both methods give it (mean over the
    particles away from the walls) within 3% (the particle method's six neighbourhood
    means scatter by ~8% per particle; the mean over ~10^4 particles is much tighter),
    and agree with each other within 10% (issue 6)."""
    gamma = 0.5
    means = {}
    for strain in ("grid", "particles"):
        params = default_tke_parameters(strain=strain)
        flip = box(params)
        flip.velocity[:] = 0.0
        flip.velocity[:, 0] = gamma * flip.position[:, 2]
        flip._to_grid()
        q = particle_strain(flip, params)
        z, x = flip.position[:, 2], flip.position[:, 0]
        inner = (z > 2) & (z < 6) & (x > 2) & (x < 14)
        means[strain] = q[inner].mean()
        assert means[strain] == pytest.approx(gamma**2 / 2, rel=0.03)
    assert means["particles"] == pytest.approx(means["grid"], rel=0.10)


def test_tke_is_carried_by_the_particles():
    """A blob of high-k particles in uniform wind (no strain: pure decay) arrives where
    the flow takes it: its k-weighted centre moves by U t (to a quarter cell)."""
    flip = box(size=(32.0, 8.0, 8.0))
    start = np.array([6.0, 0.0, 4.0])
    blob = np.linalg.norm(flip.position - start, axis=1) < 1.5
    flip.tke[blob] = [1.0, 0.1]
    t = 0.0
    while t < 2.0 - 1e-9:
        dt = min(flip.cfl_dt(0.5), 2.0 - t)
        flip.step(dt, t)
        t += dt
    k = flip.tke[:, 0]
    hot = k > 0.01
    centre = (flip.position[hot] * k[hot, None]).sum(axis=0) / k[hot].sum()
    np.testing.assert_allclose(centre, start + [5.0 * 2.0, 0.0, 0.0], atol=0.25)


def test_reseeded_particles_take_their_neighbours_tke():
    flip = box()
    flip.tke[:] = [0.3, 0.02]
    cells = np.array([(5 * flip.shape[1] + 4) * flip.shape[2] + 4])
    ijk = np.floor((flip.position - flip.origin) / flip.h).astype(np.int64)
    cell_of = (ijk[:, 0] * flip.shape[1] + ijk[:, 1]) * flip.shape[2] + ijk[:, 2]
    floors = (flip.params.tke.k_floor, flip.params.tke.eps_floor)
    near = neighbour_means(flip.tke, cell_of, cells, flip.shape, flip.y_periodic, floors)
    np.testing.assert_allclose(near, [[0.3, 0.02]])


def test_arboreal_tke_replays_fig_3_4():
    """Selino 2011, Fig. 3.4: a gust enters a segment's proxy (aeolian k drives and the
    arboreal k takes it), leaves (the arboreal k drives, decaying), a weaker gust
    enters (the arboreal k still drives while larger), and once it has decayed below
    the weaker gust, the aeolian k drives again."""
    params = default_tke_parameters()
    arb = ArborealTke(1, params, None)
    dt = 4.0  # s per frame of the replay (t0 of the gust: 10.9 s)
    gust, weak = (1.0, 0.1), (0.4, 0.04)
    frames = [gust, (0.0, 0.0), (0.0, 0.0), weak, weak, weak, weak, weak, weak]
    drive = []
    for k, eps in frames:
        drive.append(arb.update(np.array([k]), np.array([eps]), dt)[0])
    drive = np.array(drive)
    assert drive[0] == 1.0  # the gust drives and is held
    t0 = params.decay_exponent * 1.0 / 0.1
    assert drive[1] == pytest.approx((1 + dt / t0) ** -params.decay_exponent)  # [3.6]
    assert drive[2] == pytest.approx((1 + 2 * dt / t0) ** -params.decay_exponent)
    held = drive[3:] > 0.4
    assert held[0] and not held[-1]  # the held gust drives at first, then the weak one
    switch = int(np.argmin(held))
    np.testing.assert_array_less(0.4, drive[3 : 3 + switch])
    np.testing.assert_allclose(drive[3 + switch :], 0.4)
    assert np.all(np.diff(drive[1 : 3 + switch]) < 0)  # decaying while held


def test_tke_appears_in_the_wake_of_a_porous_crown_not_upstream():
    """Selino 2011, Fig. 4.5 (and Fig. 3.5): in constant 10 m/s wind past a porous
    crown (a ball of drag points, du/dt = -2 |u| u inside), the shear at its edges
    produces tke that the
    particles carry downstream; upstream the particles stay at the floor. The mean k
    in the wake exceeds the upstream mean by orders of magnitude (the issue asks for
    the ratio; it is printed). Upstream ends a cell before the crown: the grid's
    diffusion of k (issue 19) reaches the cell in front of it, though against 10 m/s
    the physical reach D / U of nu_t ~ 0.5 m^2/s is 5 cm."""
    centre = np.array([10.0, 0.0, 8.0])
    spacing = 0.5
    axis = np.arange(-2.5, 2.51, spacing)
    lattice = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    lattice = lattice[np.linalg.norm(lattice, axis=1) <= 2.5] + centre
    crown = StillPorousBody(lattice, np.full(len(lattice), 2 * 2.0 * spacing**3), 1.0)
    flip = box(size=(40.0, 16.0, 16.0), speed=10.0, body=crown)
    t = 0.0
    while t < 3.0:
        dt = flip.cfl_dt(1.0)
        crown.step(flip, t, dt)
        t += dt
    x = flip.position[:, 0]
    lateral = np.linalg.norm(flip.position[:, 1:] - centre[1:], axis=1) < 3.5
    kp = flip.tke[:, 0]
    wake = kp[lateral & (x > 13.0) & (x < 25.0)].mean()
    upstream = kp[lateral & (x > 1.0) & (x < 6.0)].mean()
    print(f"wake/upstream mean k: {wake / upstream:.3g} ({wake:.3g} / {upstream:.3g} m2/s2)")
    assert upstream < 10 * default_tke_parameters().k_floor
    assert wake > 100 * upstream


def test_log_layer_inflow_tke_stays_in_equilibrium():
    """With a log-law inflow the approaching wind carries the neutral surface layer's
    tke, k = u*^2/sqrt(C_mu), eps = u*^3/(kappa z) (Pope 2000, §7.1), for which the
    production P = nu_t (dU/dz)^2 equals eps: carried 30 m across the box (6 s), k and
    eps stay within 10% of it from 6 cells up. (Nearer the ground the grid's central
    differences overestimate the log law's shear, dU/dz ~ 1/z, and k grows there: the
    crowns sit higher than a few cells.)"""
    from treewind.physics.turbulence import inflow_tke

    profile = Profile.log(roughness_length=0.05, reference_height=10.0, displacement_height=0.0)
    params = default_tke_parameters(inflow="equilibrium")
    wind = MeanWind([0.0], [5.0], profile, direction=0.0, gusts=None)
    flip = FlipWind(
        default_flip_parameters(
            origin=(0.0, -4.0, 0.0), size=(48.0, 8.0, 16.0), cell=1.0, tke=params
        ),
        wind,
    )
    t = 0.0
    for _ in range(200):
        dt = flip.cfl_dt(1.0)
        flip.step(dt, t)
        t += dt
    z, x = flip.position[:, 2], flip.position[:, 0]
    expected = inflow_tke(z, profile, 5.0, params)
    for level in range(6, 16):
        sel = (z >= level) & (z < level + 1) & (x > 30.0)
        ratio = (flip.tke[sel] / expected[sel]).mean(axis=0)
        np.testing.assert_allclose(ratio, 1.0, atol=0.10, err_msg=f"z = {level} m")


# --- in the coupled simulation -----------------------------------------------------------


def _run(tmp_path, name, frames, **changes):
    """The two-tree FLIP config of test_simulate with changes: (run directory, run)."""
    from test_simulate import FLIP

    from treewind.config import parse_config
    from treewind.io.cache import open_run
    from treewind.simulation import Simulation

    text = FLIP
    for old, new in changes.items():
        text = text.replace(old, new)
    out = tmp_path / name
    Simulation(
        parse_config(text.format(frames=frames, out=out, two_way="true", tke=0.0)), out
    ).run()
    return open_run(out)


def test_the_leeward_tree_is_driven_by_the_windward_trees_wake(tmp_path):
    """Uniform 8 m/s (no tke in the approaching wind): the windward crown makes tke,
    from its own drag (the canopy sources, issue 19) and its edges' shear, and its wake
    carries it to the leeward tree [Selino 2011, Figs. 3.5 and 4.5]. Each crown's own
    drag makes k ~ (beta_p / beta_d) U^2 of its local wind (Sanz 2003), so the sheltered
    leeward crown makes less of its own; what marks the wake is the turbulence
    intensity: sqrt(k) over the local mean wind at the leeward tree's tips exceeds the
    windward's (median over the tips and the last 2/3 of the frames). The cache carries
    the driving tke per segment and the resolved wind at the tips. The crowns are
    leafier than test_simulate's (40 leaves of 0.25 m per stem)."""
    run = _run(tmp_path, "wake", 36, **{"Leaves: 8": "Leaves: 40, LeafScale: 0.25"})
    topo = run.topology
    tips = topo["tip_segments"]
    tree = topo["segment_tree"][tips]
    frames = run.frame_numbers[12:]
    k = np.stack([run[n]["segment_tke"][tips] for n in frames])
    wind = np.stack([np.linalg.norm(run[n]["tip_wind"], axis=1) for n in frames])
    intensity = np.sqrt(k) / wind
    leeward, windward = np.median(intensity[:, tree == 1]), np.median(intensity[:, tree == 0])
    print(f"tips' turbulence intensity, leeward / windward: {leeward:.3g} / {windward:.3g}")
    assert leeward > windward
    assert np.all(run[frames[-1]]["segment_tke"] >= default_tke_parameters().k_floor * (1 - 1e-6))


def _windowed_tortuosity(run, skip=24, window=24):
    """Median over tips and 1 s windows of path length / chord of the tip paths."""
    frames = run.frame_numbers[skip:]
    paths = np.stack([run[n]["tip_position"] for n in frames]).astype(np.float64)
    values = []
    for start in range(0, len(frames) - window, window):
        part = paths[start : start + window + 1]
        length = np.linalg.norm(np.diff(part, axis=0), axis=2).sum(axis=0)
        chord = np.linalg.norm(part[-1] - part[0], axis=1)
        values.append(length / np.maximum(chord, 1e-12))
    return float(np.median(values))


def test_tip_paths_are_more_tortuous_with_turbulence(tmp_path):
    """Thesis Fig. 4.3: in light constant wind (3 m/s) the branch-tip motion paths with
    synthesised turbulence are more tortuous than without. Log profile, so the
    approaching wind carries the surface layer's tke; the same run with
    turbulence.enabled: false has no synthesis. Both numbers are printed: 13.2 with,
    1.9 without since the exchange is on the grid (issue 18). With the first release's
    proxy spheres the run without synthesis was as tortuous (14.0): the particle noise
    of the sampled wind (a 40-50% standard deviation of each segment's force from one
    wind step to the next) shook the tips like turbulence, and this test was an xfail."""
    log = "profile: {{type: log, roughness_length: 0.05, reference_height: 10}}"
    common = {"profile: {{type: uniform}}": log, "speed: 8": "speed: 3"}
    on = _run(tmp_path, "on", 96, **common)
    off = _run(
        tmp_path,
        "off",
        96,
        **common,
        **{"noise: {{size: 64}}": "noise: {{size: 64}}\nturbulence: {{enabled: false}}"},
    )
    with_t, without = _windowed_tortuosity(on), _windowed_tortuosity(off)
    print(f"tip path length / chord over 1 s: {with_t:.3f} with, {without:.3f} without")
    assert with_t > without


# --- Durbin's bound in the production (issue 33) -------------------------------------------


def bounded_rates(y, q, strain_sq):
    """[3.1-3.3] with nu_t = C_mu k min(k / eps, T_b), T_b = 0.6 / (sqrt(6) C_mu |S|)."""
    k, eps = y
    bound = 0.6 / (np.sqrt(6.0) * C_MU * np.sqrt(strain_sq)) if strain_sq > 0 else np.inf
    nu = C_MU * k * min(k / eps, bound)
    production = 2.0 * nu * q
    return [production - eps, (eps / k) * (C1 * production - C2 * eps)]


@pytest.mark.parametrize(
    ("k0", "eps0", "q", "strain_sq"),
    [
        (1.0, 0.1, 4.0, 4.0),  # tau = 10 s above T_b = 0.68 s: bounded from the start
        (1.0, 5.0, 4.0, 4.0),  # tau = 0.2 s: grows toward the Riccati's 1.7 s, crosses T_b
        (1.0, 5.0, 4.0, 64.0),  # a stagnation point's normal strains: T_b = 0.17 s
        (1.0, 5.0, 0.5, 0.5),  # weak shear: crosses later
        (1.0, 5.0, 4.0, 0.0),  # no strain for the bound: the unbounded step
    ],
)
def test_the_bounded_step_is_the_bounded_equations_solved(k0, eps0, q, strain_sq):
    """Issue 33: the budget's production takes the momentum's bounded nu_t. The closed
    form (the Riccati step up to the crossing of T_b, then the bounded regime, linear
    in tau) against a tight numerical solution of the bounded equations over 2 s; 1e-6
    relative (the integrator's tolerance 1e-11; the kink at the crossing resolved by
    the adaptive step)."""
    from treewind.kernels.turbulence import k_eps_step_bounded

    exact = solve_ivp(lambda _, y: bounded_rates(y, q, strain_sq), (0.0, 2.0), [k0, eps0],
                      rtol=1e-11, atol=1e-14, method="DOP853").y[:, -1]  # fmt: skip
    k, eps = k_eps_step_bounded(k0, eps0, q, strain_sq, 2.0, C_MU, C1, C2, 1e-6)
    assert k == pytest.approx(exact[0], rel=1e-6)
    assert eps == pytest.approx(exact[1], rel=1e-6)


def test_the_bound_acts_at_a_stagnation_point():
    """Issue 33: Durbin's bound from the full strain. A stagnation flow u = a x, w = -a
    z has no off-diagonal strain (Q = 0), so a bound from Q alone never acted there,
    the case it exists for: with S_ij S_ij = 2 a^2 it caps the time scale at
    0.6 / (sqrt(6) C_mu sqrt(2) a), and nu_t with it."""
    from treewind.kernels.closure import eddy_viscosity
    from treewind.physics.closure import full_strain_sq

    a, h, n = 2.0, 0.5, 6
    x = np.arange(n + 1) * h
    z = np.arange(n + 1) * h
    u = a * x[:, None, None] + np.zeros((1, n, n))
    v = np.zeros((n, n + 1, n))
    w = -a * z[None, None, :] + np.zeros((n, n, 1))
    strain = full_strain_sq(u, v, w, h, False, 0.0)
    np.testing.assert_allclose(strain, 2.0 * a * a, rtol=1e-12)
    k = np.full((n, n, n), 1.0)
    eps = np.full((n, n, n), 0.1)  # k / eps = 10 s, far above the bound
    out = np.empty((n, n, n))
    eddy_viscosity(k, eps, strain, C_MU, out)
    bound = 0.6 / (np.sqrt(6.0) * C_MU * np.sqrt(2.0) * a)
    np.testing.assert_allclose(out, C_MU * 1.0 * bound, rtol=1e-12)
