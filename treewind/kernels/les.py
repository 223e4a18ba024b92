"""Kernels of the LES sub-grid closure: Deardorff's (1980) one-equation model of the
sub-grid tke e [issue 33; `treewind.physics.les`; VALIDATION.md "Turbulent wind"].

    de/dt = K_m S2 - C_eps e^(3/2) / l - 2 R e,

K_m = 0.1 l sqrt(e), C_eps = 0.19 + 0.74 l / Delta, S2 = 2 S_ij S_ij of the resolved
velocity, l = min(Delta, 1.8 z) (neutral), and R = C_d a |U| the canopy's drag rate
(Shaw & Schumann 1992: the drag also drains the sub-grid eddies). In s = sqrt(e) the
local terms are a Riccati equation with constant coefficients over a step,

    ds/dt = A - R s - B s^2,   A = 0.05 l S2,   B = C_eps / (2 l),

whose roots are s+ >= 0 >= s- (B s^2 + R s - A = 0); (s - s+) / (s - s-) decays as
exp(-D t), D = sqrt(R^2 + 4 A B) = B (s+ - s-). The step is exact for coefficients
frozen over it, so it is stable at any dt (as the k-epsilon step of
`kernels.turbulence`), and e stays positive.

Particles' tke (n, 2) [e m^2/s^2, eps m^2/s^3]: eps is the model's dissipation
C_eps e^(3/2) / l, kept beside e for the segments, slices and noise.
"""

import numpy as np
from numba import njit, prange

from treewind.kernels.closure import _cell_of

#: K_m = KM_FACTOR l sqrt(e) [Deardorff 1980]
KM_FACTOR = 0.1
#: C_eps = EPS_BASE + EPS_SLOPE l / Delta [Deardorff 1980]
EPS_BASE = 0.19
EPS_SLOPE = 0.74
#: l = min(Delta, WALL_LENGTH z) near the ground (neutral; PALM's form)
WALL_LENGTH = 1.8


@njit(cache=True, inline="always")
def mixing_length(z, delta):
    """l = min(Delta, 1.8 z), m (z the height above the ground, m)."""
    return min(delta, WALL_LENGTH * z)


@njit(cache=True, inline="always")
def dissipation_coefficient(length, delta):
    return EPS_BASE + EPS_SLOPE * length / delta


@njit(cache=True)
def subgrid_energy_step(e, s2, rate, length, delta, dt):
    """One particle's e after dt (module equation), from e (m^2/s^2), S2 (1/s^2), the
    canopy rate R (1/s), l and Delta (m)."""
    s = np.sqrt(max(e, 0.0))
    a = 0.5 * KM_FACTOR * length * s2
    b = dissipation_coefficient(length, delta) / (2.0 * length)
    if a <= 0.0 and rate <= 0.0:  # pure decay: ds/dt = -B s^2
        s1 = s / (1.0 + b * s * dt)
        return s1 * s1
    d = np.sqrt(rate * rate + 4.0 * a * b)
    s_plus = 2.0 * a / (rate + d)  # (-R + D) / (2B), without the cancellation
    s_minus = -(rate + d) / (2.0 * b)
    y = (s - s_plus) / (s - s_minus) * np.exp(-d * dt)
    s1 = (s_plus - y * s_minus) / (1.0 - y)
    return s1 * s1


@njit(cache=True, parallel=True)
def advance_subgrid_energy(position, tke, s2, rate, origin, h, dt, e_floor, eps_floor):
    """Every particle's e over dt (`subgrid_energy_step`), in place in tke (n, 2), and
    its eps = C_eps e^(3/2) / l; s2 (n,) 1/s^2 at the particles; rate (nx, ny, nz) 1/s
    the canopy's R per cell (zeros without trees); l from the particle's cell-centre
    height (the grid's levels, as the viscosity uses them); Delta = h."""
    nx, ny, nz = rate.shape
    for p in prange(position.shape[0]):
        i, j, k = _cell_of(position, p, origin, h, nx, ny, nz)
        length = mixing_length((k + 0.5) * h, h)
        e1 = subgrid_energy_step(max(tke[p, 0], e_floor), s2[p], rate[i, j, k], length, h, dt)
        e1 = max(e1, e_floor)
        tke[p, 0] = e1
        tke[p, 1] = max(dissipation_coefficient(length, h) * e1 * np.sqrt(e1) / length, eps_floor)


@njit(cache=True, parallel=True)
def scale_subgrid_energy(position, tke, origin, h, ratio, e_floor, eps_floor):
    """e of each particle times its cell's ratio (nx, ny, nz) (the transport on the
    grid), in place in tke (n, 2), and eps with it as e^(3/2) (eps is e's function)."""
    nx, ny, nz = ratio.shape
    for p in prange(position.shape[0]):
        i, j, k = _cell_of(position, p, origin, h, nx, ny, nz)
        r = ratio[i, j, k]
        e1 = max(tke[p, 0] * r, e_floor)
        tke[p, 1] = max(tke[p, 1] * (e1 / tke[p, 0]) ** 1.5, eps_floor)
        tke[p, 0] = e1
