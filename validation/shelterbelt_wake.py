"""Validation case: the wake of a windbreak, a porous belt across the box in the FLIP
wind (exchanged on the grid as the trees are, `physics.exchange.StillPorousBody`),
against field measurements of shelterbelts [VALIDATION.md, Windbreaks].
`make validate` runs it (validation/run.py, `windbreak`: four rows, the bands below);
it takes ~60 s, too long for every commit's test suite.

- Loeffler, Gordon & Gillespie 1992 (Agroforestry Systems 17:119): nine conifer belts,
  bottom-half optical porosity 0-31%: minimum wind speed 29-71% of the open wind,
  located 2-6 H leeward. The issue's acceptance band: u_min/u0 in [0.2, 0.75] at
  2-8 H, measured at 0.5 H.
- Brandle & Finch (UNL EC1763): shelter extends up to 30 H downwind; here the wind is
  back to 0.9 u0 by 30 H.
- Heisler & DeWalle 1988: a more porous belt gives a shallower minimum.

The belt: height H = 2 m, depth 1 m, filled with overlapping spheres on a lattice.
Its resistance comes from its optical porosity beta through the thin-screen closure
k_r = (1 - beta) / beta^2, a common form for perforated screens: the belt's drag per
unit volume is 1/2 rho (k_r / depth) |u| u, carried by drag points on a lattice of
spacing s = h/2, each with C_d A = k_r s^3 / depth. The wind has the run's default
closure (`physics.closure`: k-epsilon's eddy viscosity, the belt's wake tke from its
drag); the wake recovers by that mixing alone (the thesis's restorative force is off, as
in a run by default). The belt stands in a neutral surface layer, as the measured belts
did: a log inflow (z0 = 0.05 m, 5 m/s at 10 m) carrying its equilibrium tke, with the
ground's and the sky's stress, and u0 is that inflow at 0.5 H. (The first release's
case had a uniform inflow, with no turbulence of its own to mix the wake; the
restorative force did the recovering.)
"""

import numpy as np

from treewind.parameters import default_flip_parameters, default_tke_parameters
from treewind.physics.exchange import StillPorousBody
from treewind.physics.flip import FlipWind
from treewind.physics.wind import MeanWind, Profile

H, DEPTH, CELL, U0, X_BELT, LENGTH = 2.0, 1.0, 0.5, 5.0, 10.0, 80.0
Z0, Z_REF = 0.05, 10.0  # the surface layer's roughness and reference height, m


def wake(beta, steps=360):
    """u/u0 at 0.5 H along x behind the belt, time-averaged over the second half of the
    run, u0 the open wind there; returns (distance from the belt's centre in H, u/u0)."""
    profile = Profile.log(roughness_length=Z0, reference_height=Z_REF, displacement_height=0.0)
    wind = MeanWind([0.0], [U0], profile, direction=0.0, gusts=None)
    params = default_flip_parameters(
        origin=(0.0, -2.0, 0.0), size=(LENGTH, 4.0, 6 * H), cell=CELL, seed=0,
        tke=default_tke_parameters(),
    )  # fmt: skip
    spacing = CELL / 2
    xs = np.arange(X_BELT + spacing / 2, X_BELT + DEPTH, spacing)
    ys = np.arange(-2.0 + spacing / 2, 2.0, spacing)
    zs = np.arange(spacing / 2, H, spacing)
    centres = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(-1, 3)
    resistance = (1 - beta) / beta**2
    belt = StillPorousBody(centres, np.full(len(centres), resistance * spacing**3 / DEPTH), CELL)
    flip = FlipWind(params, wind, belt.points, belt.drag, two_way=True)
    probe_x = np.arange(X_BELT + DEPTH, LENGTH, CELL)
    probes = np.column_stack([probe_x, np.zeros_like(probe_x), np.full_like(probe_x, H / 2)])
    t, samples = 0.0, []
    for step in range(steps):
        dt = flip.cfl_dt(1.0)
        belt.step(flip, t, dt)
        t += dt
        if step > steps // 2:
            samples.append(flip.grid_velocity(probes)[:, 0])
    u0 = float(wind.velocity(np.array([[0.0, 0.0, H / 2]]), 0.0)[0, 0])  # the open wind
    return (probe_x - (X_BELT + DEPTH / 2)) / H, np.mean(samples, axis=0) / u0
