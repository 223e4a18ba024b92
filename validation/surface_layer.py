"""Validation case: the empty box holds the approaching neutral surface layer
[issue 19; Richards & Hoxey 1993, J. Wind Eng. Ind. Aerodyn. 46-47:145].

The inflow carries the log profile u = (u*/kappa) ln(z/z0) with the k-epsilon model's
equilibrium k = u*^2 / sqrt(C_mu), eps = u*^3 / (kappa z). With the closure of
`treewind.physics.closure` (eddy viscosity, the ground's wall stress, the stress u*^2
entering through the sky, sigma_eps at its log-layer value) that layer is an exact
equilibrium, so an empty box must keep it: the issue's row asks for u and k within 10%
of it at every height from two cells up, for 60 s. `make validate` runs it
(validation/run.py, `surface_layer`); tests/test_closure.py runs a shorter box.
"""

import numpy as np

from treewind.parameters import default_flip_parameters, default_tke_parameters
from treewind.physics.closure import friction_velocity
from treewind.physics.flip import FlipWind
from treewind.physics.wind import MeanWind, Profile

Z0, Z_REF, U_REF = 0.05, 10.0, 6.0


def surface_layer(duration=60.0, size=(48.0, 8.0, 16.0), cell=1.0, seed=0, samples=12):
    """Run the empty box for `duration` s; returns (z (nz,) m, u (nz,) m/s and k (nz,)
    m^2/s^2 averaged across the box's second half and over the last 10 s, the log law's
    u and k at z, u*)."""
    profile = Profile.log(roughness_length=Z0, reference_height=Z_REF, displacement_height=0.0)
    wind = MeanWind([0.0], [U_REF], profile, direction=0.0, gusts=None)
    params = default_flip_parameters(
        origin=(0.0, 0.0, 0.0), size=size, cell=cell, seed=seed, tke=default_tke_parameters()
    )
    flip = FlipWind(params, wind)
    t, profiles = 0.0, []
    nx = flip.shape[0]
    while t < duration:
        dt = min(flip.cfl_dt(1.0), duration - t)
        flip.step(dt, t)
        t += dt
        if t >= duration - 10.0:
            u = 0.5 * (flip.u[:-1] + flip.u[1:])[nx // 2 :].mean(axis=(0, 1))
            k = flip.cell_tke()[nx // 2 :, :, :, 0].mean(axis=(0, 1))
            profiles.append((u, k))
    z = flip._cell_z - flip.origin[2]
    u = np.mean([p[0] for p in profiles], axis=0)
    k = np.mean([p[1] for p in profiles], axis=0)
    ustar = friction_velocity(profile, U_REF)
    p = params.tke
    return (
        z,
        u,
        k,
        ustar * np.log(z / Z0) / 0.41,
        np.full_like(z, ustar**2 / np.sqrt(p.c_mu)),
        ustar,
    )
