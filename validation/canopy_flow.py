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

The canopy here: h = 4 m, LAI = 2, c_d = 0.2 (so a = 2.2 at beta = 0.3), its drag
1/2 rho c_d a_f |u| u per unit volume carried by drag points on a lattice of spacing
s = h/2, each with C_d A = c_d a_f s^3, exchanged on the grid as the trees are
(`physics.exchange.StillPorousBody`). The inflow is a log
profile over the canopy (z0 = 0.1 h, d = 2/3 h); the profile is read, time-averaged and
averaged across the box, over the last 12 h of a 24 h long canopy.
"""

import numpy as np

from treewind.parameters import default_flip_parameters
from treewind.physics.exchange import StillPorousBody
from treewind.physics.flip import FlipWind
from treewind.physics.wind import MeanWind, Profile

HEIGHT, LAI, DRAG_COEFFICIENT, CELL = 4.0, 2.0, 0.2, 0.5
X_CANOPY, CANOPY_LENGTH, TOP, WIDTH, U_REF = 16.0, 24 * HEIGHT, 4 * HEIGHT, 2.0, 5.0
BETA_BAND = (0.25, 0.35)  # Harman & Finnigan 2007, Table 1


def canopy_profile(steps=700, restoring_time=None):
    """Mean u(z) / u_h in the canopy's downstream half; returns (z / h, u / u_h, u_h).

    restoring_time None: no restorative force, the canopy flow is the inflow's, slowed
    by the drag and turned by the pressure; a time (s): the restorative force
    [Selino 2011, §3.4] pulls slow air towards the inflow profile as in a run."""
    profile = Profile.log(
        roughness_length=0.1 * HEIGHT, reference_height=TOP, displacement_height=2 / 3 * HEIGHT
    )
    wind = MeanWind([0.0], [U_REF], profile, direction=0.0, gusts=None)
    length = X_CANOPY + CANOPY_LENGTH + 4 * HEIGHT
    params = default_flip_parameters(
        origin=(0.0, 0.0, 0.0), size=(length, WIDTH, TOP), cell=CELL, seed=0,
        restoring_time=restoring_time or np.inf, ground_drag=False,
    )  # fmt: skip
    spacing = CELL / 2
    xs = np.arange(X_CANOPY + spacing / 2, X_CANOPY + CANOPY_LENGTH, spacing)
    ys = np.arange(spacing / 2, WIDTH, spacing)
    zs = np.arange(spacing / 2, HEIGHT, spacing)
    centres = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(-1, 3)
    frontal_density = LAI / HEIGHT
    area = np.full(len(centres), DRAG_COEFFICIENT * frontal_density * spacing**3)
    canopy = StillPorousBody(centres, area, CELL)
    flip = FlipWind(params, wind, canopy.points, canopy.drag, two_way=True)
    px = np.arange(X_CANOPY + CANOPY_LENGTH / 2, X_CANOPY + CANOPY_LENGTH, CELL)
    py = np.arange(CELL / 2, WIDTH, CELL)
    pz = np.arange(CELL / 2, 1.5 * HEIGHT, CELL)
    grid = np.stack(np.meshgrid(px, py, pz, indexing="ij"), -1).reshape(-1, 3)
    t, samples = 0.0, []
    for step in range(steps):
        dt = flip.cfl_dt(1.0)
        canopy.step(flip, t, dt)
        t += dt
        if step >= steps // 2:
            u = flip.grid_velocity(grid)[:, 0].reshape(px.size, py.size, pz.size)
            samples.append(u.mean(axis=(0, 1)))
    u = np.mean(samples, axis=0)
    u_h = float(np.interp(HEIGHT, pz, u))
    return pz / HEIGHT, u / u_h, u_h


def attenuation_coefficient(z, u):
    """Least-squares a of ln(u / u_h) = a (z / h - 1) over the upper canopy, 0.5 < z/h < 1."""
    upper = (z > 0.5) & (z < 1.0)
    zz = z[upper] - 1.0
    return float(np.sum(zz * np.log(u[upper])) / np.sum(zz * zz))


def reference_band():
    return tuple(DRAG_COEFFICIENT * LAI / (2 * b**2) for b in BETA_BAND[::-1])
