"""The exchange between the MAC grid and the branches' drag points
[DESIGN §1 stages 2, 5 and 9; physics/exchange.py].

One stencil, used both ways: a point x samples a face grid by trilinear weights W(x, f)
over the 2 x 2 x 2 faces around it, and a force at x is spread back to the same faces
with the same weights (the transpose). Interpolation and spreading are then adjoint,
<S u, F> = <u, S^T F>, and since the weights of a point sum to one, the momentum the
faces receive is the force exactly [Peskin 2002, *The immersed boundary method*, §6;
Capecelatro & Desjardins 2013, J. Comput. Phys. 238:1, §2.3].

Faces a boundary fixes (the inflow u at i = 0, the ground and sky w at k = 0 and nz,
the slip walls' v at j = 0 and ny) are not in any stencil: along its own axis a face
pair that holds one fixed face puts the whole weight on the free one. Without this, a
force spread onto a fixed face would be erased when the boundary is set again, and
momentum would leak. Across the other axes, points beyond the outer samples take the
outer sample (constant extrapolation), and y wraps when the box is periodic (v stores
the periodic face twice, j = ny being j = 0).

Grid: u (nx+1, ny, nz) at (i, j+1/2, k+1/2) h, v (nx, ny+1, nz) at (i+1/2, j, k+1/2) h,
w (nx, ny, nz+1) at (i+1/2, j+1/2, k) h, from `origin`.
"""

import numpy as np
from numba import njit, prange


@njit(cache=True, inline="always")
def _axis(g, offset, samples, periodic, first_fixed, last_fixed):
    """Along one axis: the two sample indices around coordinate g (cells) and their
    weights, for a grid of `samples` samples staggered by `offset`. first_fixed,
    last_fixed: the first / last sample is a fixed boundary face (weight moved to its
    neighbour). periodic: wrap over `samples` (which then excludes the duplicate)."""
    x = g - offset
    if periodic:
        x -= samples * np.floor(x / samples)
        i = int(np.floor(x))
        f = x - i
        return i, (i + 1) % samples, 1.0 - f, f
    i = int(np.floor(x))
    if i < 0:
        i, f = 0, 0.0
    elif i >= samples - 1:
        i, f = samples - 2, 1.0
    else:
        f = x - i
    w0, w1 = 1.0 - f, f
    if first_fixed and i == 0:
        w0, w1 = 0.0, 1.0
    if last_fixed and i + 1 == samples - 1:
        w0, w1 = 1.0, 0.0
    return i, i + 1, w0, w1


@njit(cache=True)
def face_stencil(component, shape, gx, gy, gz, y_periodic):
    """The stencil of a point (cell units gx, gy, gz) on face grid `component` (0: u,
    1: v, 2: w) of a box of `shape` (nx, ny, nz) cells: (i0, i1, j0, j1, k0, k1) and the
    per-axis weights (wx0, wx1, wy0, wy1, wz0, wz1), the weight of face (a, b, c) being
    wx_a wy_b wz_c. Fixed faces get weight zero (module docstring)."""
    nx, ny, nz = shape
    if component == 0:
        i0, i1, wx0, wx1 = _axis(gx, 0.0, nx + 1, False, True, False)
        if y_periodic:
            j0, j1, wy0, wy1 = _axis(gy, 0.5, ny, True, False, False)
        else:
            j0, j1, wy0, wy1 = _axis(gy, 0.5, ny, False, False, False)
        k0, k1, wz0, wz1 = _axis(gz, 0.5, nz, False, False, False)
    elif component == 1:
        i0, i1, wx0, wx1 = _axis(gx, 0.5, nx, False, False, False)
        if y_periodic:
            j0, j1, wy0, wy1 = _axis(gy, 0.0, ny, True, False, False)
        else:
            j0, j1, wy0, wy1 = _axis(gy, 0.0, ny + 1, False, True, True)
        k0, k1, wz0, wz1 = _axis(gz, 0.5, nz, False, False, False)
    else:
        i0, i1, wx0, wx1 = _axis(gx, 0.5, nx, False, False, False)
        if y_periodic:
            j0, j1, wy0, wy1 = _axis(gy, 0.5, ny, True, False, False)
        else:
            j0, j1, wy0, wy1 = _axis(gy, 0.5, ny, False, False, False)
        k0, k1, wz0, wz1 = _axis(gz, 0.0, nz + 1, False, True, True)
    return i0, i1, j0, j1, k0, k1, wx0, wx1, wy0, wy1, wz0, wz1


@njit(cache=True)
def _sample_one(grid, component, shape, gx, gy, gz, y_periodic):
    i0, i1, j0, j1, k0, k1, wx0, wx1, wy0, wy1, wz0, wz1 = face_stencil(
        component, shape, gx, gy, gz, y_periodic
    )
    return (
        wz0 * (wy0 * (wx0 * grid[i0, j0, k0] + wx1 * grid[i1, j0, k0])
               + wy1 * (wx0 * grid[i0, j1, k0] + wx1 * grid[i1, j1, k0]))
        + wz1 * (wy0 * (wx0 * grid[i0, j0, k1] + wx1 * grid[i1, j0, k1])
                 + wy1 * (wx0 * grid[i0, j1, k1] + wx1 * grid[i1, j1, k1]))
    )  # fmt: skip


@njit(cache=True, parallel=True)
def sample_points(u, v, w, points, origin, h, y_periodic, out):
    """The face grids at points (P, 3) m by the exchange stencil: out (P, 3), in the
    grids' unit (m/s for the velocity). Each point's result is its own."""
    shape = (w.shape[0], w.shape[1], w.shape[2] - 1)
    for p in prange(points.shape[0]):
        gx = (points[p, 0] - origin[0]) / h
        gy = (points[p, 1] - origin[1]) / h
        gz = (points[p, 2] - origin[2]) / h
        out[p, 0] = _sample_one(u, 0, shape, gx, gy, gz, y_periodic)
        out[p, 1] = _sample_one(v, 1, shape, gx, gy, gz, y_periodic)
        out[p, 2] = _sample_one(w, 2, shape, gx, gy, gz, y_periodic)


@njit(cache=True)
def _splat(grid, i0, i1, j0, j1, k0, k1, wx0, wx1, wy0, wy1, wz0, wz1, value):
    grid[i0, j0, k0] += wx0 * wy0 * wz0 * value
    grid[i1, j0, k0] += wx1 * wy0 * wz0 * value
    grid[i0, j1, k0] += wx0 * wy1 * wz0 * value
    grid[i1, j1, k0] += wx1 * wy1 * wz0 * value
    grid[i0, j0, k1] += wx0 * wy0 * wz1 * value
    grid[i1, j0, k1] += wx1 * wy0 * wz1 * value
    grid[i0, j1, k1] += wx0 * wy1 * wz1 * value
    grid[i1, j1, k1] += wx1 * wy1 * wz1 * value


@njit(cache=True, parallel=True)
def spread_points(points, values, origin, h, y_periodic, gu, gv, gw, second, su, sv, sw):
    """Add values (P, 3) at points (P, 3) m to the face grids gu, gv, gw (the transpose
    of `sample_points`): component c of point p goes to the faces of grid c with the
    stencil's weights. `second` (P, 3) is spread the same way to su, sv, sw in the same
    pass (an empty (0, 3) array: none). The three components are the parallel blocks,
    each summed over the points in their order: the same bits at any thread count."""
    shape = (gw.shape[0], gw.shape[1], gw.shape[2] - 1)
    with_second = second.shape[0] == points.shape[0]
    for c in prange(3):
        grid = gu if c == 0 else (gv if c == 1 else gw)
        other = su if c == 0 else (sv if c == 1 else sw)
        for p in range(points.shape[0]):
            value = values[p, c]
            extra = second[p, c] if with_second else 0.0
            if value == 0.0 and extra == 0.0:
                continue
            gx = (points[p, 0] - origin[0]) / h
            gy = (points[p, 1] - origin[1]) / h
            gz = (points[p, 2] - origin[2]) / h
            i0, i1, j0, j1, k0, k1, wx0, wx1, wy0, wy1, wz0, wz1 = face_stencil(
                c, shape, gx, gy, gz, y_periodic
            )
            _splat(grid, i0, i1, j0, j1, k0, k1, wx0, wx1, wy0, wy1, wz0, wz1, value)
            if with_second:
                _splat(other, i0, i1, j0, j1, k0, k1, wx0, wx1, wy0, wy1, wz0, wz1, extra)
