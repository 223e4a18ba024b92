"""The peer reference of the FLIP bench: the plainest numba particle-grid loop one would
write first (issue 20), run in the same process as treewind's so that their ratio does not
depend on the machine's speed that day.

One step: trilinear P2G (a serial scatter into the three face grids, then the weight
division), PIC G2P (trilinear) and RK2 advection through the grid, on float64 arrays,
no pressure, no boundaries beyond clamping. Nothing here is used by treewind.
"""

import numpy as np
from numba import njit, prange


@njit(cache=True, inline="always")
def _locate(g, n):
    i = int(np.floor(g))
    if i < 0:
        return 0, 0.0
    if i > n - 2:
        return n - 2, 1.0
    return i, g - i


@njit(cache=True, inline="always")
def _sample(grid, gx, gy, gz):
    nx, ny, nz = grid.shape
    i, fx = _locate(gx, nx)
    j, fy = _locate(gy, ny)
    k, fz = _locate(gz, nz)
    a = grid[i, j, k] * (1 - fx) + grid[i + 1, j, k] * fx
    b = grid[i, j + 1, k] * (1 - fx) + grid[i + 1, j + 1, k] * fx
    c = grid[i, j, k + 1] * (1 - fx) + grid[i + 1, j, k + 1] * fx
    d = grid[i, j + 1, k + 1] * (1 - fx) + grid[i + 1, j + 1, k + 1] * fx
    return (a * (1 - fy) + b * fy) * (1 - fz) + (c * (1 - fy) + d * fy) * fz


@njit(cache=True, inline="always")
def _splat(grid, weight, gx, gy, gz, value):
    nx, ny, nz = grid.shape
    i, fx = _locate(gx, nx)
    j, fy = _locate(gy, ny)
    k, fz = _locate(gz, nz)
    for a in range(2):
        wa = fx if a else 1.0 - fx
        for b in range(2):
            wb = fy if b else 1.0 - fy
            for c in range(2):
                wt = wa * wb * (fz if c else 1.0 - fz)
                grid[i + a, j + b, k + c] += wt * value
                weight[i + a, j + b, k + c] += wt


@njit(cache=True)
def reference_p2g(position, velocity, origin, h, u, v, w, wu, wv, ww):
    u[:] = 0.0
    v[:] = 0.0
    w[:] = 0.0
    wu[:] = 0.0
    wv[:] = 0.0
    ww[:] = 0.0
    for p in range(position.shape[0]):
        gx = (position[p, 0] - origin[0]) / h
        gy = (position[p, 1] - origin[1]) / h
        gz = (position[p, 2] - origin[2]) / h
        _splat(u, wu, gx, gy - 0.5, gz - 0.5, velocity[p, 0])
        _splat(v, wv, gx - 0.5, gy, gz - 0.5, velocity[p, 1])
        _splat(w, ww, gx - 0.5, gy - 0.5, gz, velocity[p, 2])
    for grid, weight in ((u, wu), (v, wv), (w, ww)):
        flat, fw = grid.ravel(), weight.ravel()
        for f in range(flat.shape[0]):
            if fw[f] > 0.0:
                flat[f] /= fw[f]


@njit(cache=True, parallel=True)
def reference_g2p_advect(position, velocity, origin, h, u, v, w, dt):
    for p in prange(position.shape[0]):
        gx = (position[p, 0] - origin[0]) / h
        gy = (position[p, 1] - origin[1]) / h
        gz = (position[p, 2] - origin[2]) / h
        a = _sample(u, gx, gy - 0.5, gz - 0.5)
        b = _sample(v, gx - 0.5, gy, gz - 0.5)
        c = _sample(w, gx - 0.5, gy - 0.5, gz)
        velocity[p, 0], velocity[p, 1], velocity[p, 2] = a, b, c
        mx = gx + 0.5 * dt * a / h
        my = gy + 0.5 * dt * b / h
        mz = gz + 0.5 * dt * c / h
        position[p, 0] += dt * _sample(u, mx, my - 0.5, mz - 0.5)
        position[p, 1] += dt * _sample(v, mx - 0.5, my, mz - 0.5)
        position[p, 2] += dt * _sample(w, mx - 0.5, my - 0.5, mz)


class ReferenceTransfers:
    """The reference step on a copy of a FlipWind's particles and grid."""

    def __init__(self, flip):
        self.position = flip.position.astype(np.float64)
        self.velocity = flip.velocity.astype(np.float64)
        self.origin = np.asarray(flip.origin, dtype=np.float64)
        self.h = float(flip.h)
        self.grids = [np.zeros(g.shape) for g in (flip.u, flip.v, flip.w)]
        self.weights = [np.zeros(g.shape) for g in (flip.u, flip.v, flip.w)]

    def step(self, dt: float) -> None:
        reference_p2g(self.position, self.velocity, self.origin, self.h, *self.grids, *self.weights)
        reference_g2p_advect(self.position, self.velocity, self.origin, self.h, *self.grids, dt)
        # keep the particles in the box, as the real step does, so that every repeat
        # does the same work
        self.position[:, 0] %= self.grids[1].shape[0] * self.h
