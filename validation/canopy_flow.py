"""Validation case: wind inside a homogeneous canopy, the exponential profile of the
upper canopy [VALIDATION.md, Canopies]. `make validate-slow` runs it (validation/run.py,
`canopy_profile`: the attenuation coefficient against the Harman & Finnigan band); it
takes ~100 s, too long for every commit's test suite.

Cionco (1965, 1972) found the mean wind in the upper part of a dense, horizontally
homogeneous canopy of height h to fall off as u(z) = u_h exp(a (z / h - 1)), with the
attenuation coefficient a typically 1-4. Harman & Finnigan 2007 (Boundary-Layer
Meteorol. 123:339, eqs. 3-6) tie a to the canopy: with the mixing length l = 2 beta^3
L_c (L_c = 1 / (c_d a_f) the canopy drag length, a_f the frontal area density) the
profile is u_h exp(beta (z - h) / l), i.e. a = c_d LAI / (2 beta^2), LAI = a_f h, with
beta = u* / u_h about 0.3 across canopies (0.25-0.35 over their data sets).

The canopy here: h = 4 m, LAI = 2, c_d = 0.2 (so a = 2.2 at beta = 0.3). Its drag is
the canopy literature's rho c_d a_f |u| u per unit volume (Harman & Finnigan's momentum
balance d tau / dz = c_d a u^2, from which l = 2 beta^3 / (c_d a); Shaw & Schumann
1992), without the factor 1/2 of a single body's drag law: the drag points, on a
lattice of spacing s = h/2, each carry C_d A = 2 c_d a_f s^3 in treewind's
1/2 rho C_d A |u| u. (The first release gave them c_d a_f s^3, half the drag of the
reference's canopy.) They are exchanged on the grid as the trees are
(`physics.exchange.StillPorousBody`). The inflow is a log
profile over the canopy (z0 = 0.1 h, d = 2/3 h); the profile is read, time-averaged and
averaged across the box, over the last 12 h of a 24 h long canopy.
"""

import numpy as np

from treewind.parameters import default_flip_parameters, default_tke_parameters
from treewind.physics.closure import friction_velocity
from treewind.physics.exchange import StillPorousBody
from treewind.physics.flip import FlipWind
from treewind.physics.wind import MeanWind, Profile

HEIGHT, LAI, DRAG_COEFFICIENT, CELL = 4.0, 2.0, 0.2, 0.5
X_CANOPY, CANOPY_LENGTH, TOP, WIDTH, U_REF = 16.0, 24 * HEIGHT, 4 * HEIGHT, 2.0, 5.0
BETA_BAND = (0.25, 0.35)  # Harman & Finnigan 2007, Table 1


def turbulent_inflow(profile, wind, width: float):
    """The Mann box of a FLIP canopy run (walls, cut at four cells, `physics.mann`):
    sigma_u = 2.4 u* of the log profile over the canopy, IEC's L at the box's top."""
    from treewind.physics.inflow import (
        INFLOW_LENGTH,
        SIGMA_U_PER_USTAR,
        InflowBox,
        TurbulentInflow,
        fft_size,
    )
    from treewind.physics.mann import iec_length_scale

    shape = (fft_size(INFLOW_LENGTH / CELL), round(width / CELL), round(TOP / CELL))
    intensity = SIGMA_U_PER_USTAR * friction_velocity(profile, 1.0)
    box = InflowBox(shape, CELL, iec_length_scale(TOP), 3.9, intensity, CELL, True)
    return TurbulentInflow(box, wind, 11)


def canopy_profile(steps=700, restoring_time=None, turbulent=False, width=WIDTH):
    """Mean u(z) / u_h in the canopy's downstream half; returns (z / h, u / u_h, u_h,
    turbulence), turbulence a dict of the canopy top's k / u*^2 and sigma_u / u*
    (resolved variance plus the sub-grid 2k/3), u* the inflow's (the stress the sky
    carries in, which the canopy top holds in equilibrium).

    The wind has the run's default closure (k-epsilon as the sub-grid model with the
    canopy sources, the surface layer's stresses; `physics.closure`). restoring_time
    None: no restorative force (the default); a time (s): the thesis's restorative force
    [Selino 2011, §3.4] pulls slow air towards the inflow profile. turbulent: a Mann
    inflow (`turbulent_inflow`) with the LES closure and flip_ratio 0.99 (the defaults
    with `wind.inflow.model: mann`), in a box `width` m across; the canopy top's k /
    u*^2 is then the resolved k (half the three variances) plus the sub-grid e."""
    profile = Profile.log(
        roughness_length=0.1 * HEIGHT, reference_height=TOP, displacement_height=2 / 3 * HEIGHT
    )
    wind = MeanWind([0.0], [U_REF], profile, direction=0.0, gusts=None)
    length = X_CANOPY + CANOPY_LENGTH + 4 * HEIGHT
    les = {"closure_model": "les", "flip_ratio": 0.99} if turbulent else {}
    params = default_flip_parameters(
        origin=(0.0, 0.0, 0.0), size=(length, width, TOP), cell=CELL, seed=0,
        restoring_time=restoring_time or np.inf, tke=default_tke_parameters(), **les,
    )  # fmt: skip
    inflow = turbulent_inflow(profile, wind, width) if turbulent else None
    spacing = CELL / 2
    xs = np.arange(X_CANOPY + spacing / 2, X_CANOPY + CANOPY_LENGTH, spacing)
    ys = np.arange(spacing / 2, width, spacing)
    zs = np.arange(spacing / 2, HEIGHT, spacing)
    centres = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(-1, 3)
    frontal_density = LAI / HEIGHT
    # 1/2 rho (C_d A) |u| u per point = rho c_d a_f |u| u s^3 (the module docstring)
    area = np.full(len(centres), 2.0 * DRAG_COEFFICIENT * frontal_density * spacing**3)
    canopy = StillPorousBody(centres, area, CELL)
    flip = FlipWind(params, wind, canopy.points, canopy.drag, two_way=True, inflow=inflow)
    px = np.arange(X_CANOPY + CANOPY_LENGTH / 2, X_CANOPY + CANOPY_LENGTH, CELL)
    py = np.arange(CELL / 2, width, CELL)
    pz = np.arange(CELL / 2, 1.5 * HEIGHT, CELL)
    grid = np.stack(np.meshgrid(px, py, pz, indexing="ij"), -1).reshape(-1, 3)
    top = np.column_stack([grid[:, :2], np.full(len(grid), HEIGHT)])[:: pz.size]
    t, samples, at_top, k_top = 0.0, [], [], []
    for step in range(steps):
        dt = flip.cfl_dt(1.0)
        canopy.step(flip, t, dt)
        t += dt
        if step >= steps // 2:
            u = flip.grid_velocity(grid)[:, 0].reshape(px.size, py.size, pz.size)
            samples.append(u.mean(axis=(0, 1)))
            at_top.append(flip.grid_velocity(top))
            k_top.append(flip._sample_tke(top)[:, 0].mean())
    u = np.mean(samples, axis=0)
    u_h = float(np.interp(HEIGHT, pz, u))
    ustar = friction_velocity(profile, U_REF)
    k = float(np.mean(k_top))
    top_wind = np.array(at_top)  # (T, points, 3)
    variances = np.var(top_wind - top_wind.mean(axis=0), axis=(0, 1))  # (3,)
    resolved = float(variances[0])
    total_k = k + (0.5 * float(variances.sum()) if turbulent else 0.0)
    turbulence = {
        "k": total_k / ustar**2,
        "sigma_u": float(np.sqrt(resolved + 2.0 * k / 3.0)) / ustar,
        "ustar": ustar,
    }
    return pz / HEIGHT, u / u_h, u_h, turbulence


def attenuation_coefficient(z, u):
    """Least-squares a of ln(u / u_h) = a (z / h - 1) over the upper canopy, 0.5 < z/h < 1."""
    upper = (z > 0.5) & (z < 1.0)
    zz = z[upper] - 1.0
    return float(np.sum(zz * np.log(u[upper])) / np.sum(zz * zz))


def reference_band():
    return tuple(DRAG_COEFFICIENT * LAI / (2 * b**2) for b in BETA_BAND[::-1])
