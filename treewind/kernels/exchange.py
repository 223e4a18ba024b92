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
        return i, i + 1 if i + 1 < samples else 0, 1.0 - f, f  # (i + 1) % samples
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


@njit(cache=True, inline="always")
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


@njit(cache=True, inline="always")
def _trilinear(grid, i0, i1, j0, j1, k0, k1, wx0, wx1, wy0, wy1, wz0, wz1):
    """The grid at a located stencil: sum of the eight faces' wx wy wz g."""
    return (
        wz0 * (wy0 * (wx0 * grid[i0, j0, k0] + wx1 * grid[i1, j0, k0])
               + wy1 * (wx0 * grid[i0, j1, k0] + wx1 * grid[i1, j1, k0]))
        + wz1 * (wy0 * (wx0 * grid[i0, j0, k1] + wx1 * grid[i1, j0, k1])
                 + wy1 * (wx0 * grid[i0, j1, k1] + wx1 * grid[i1, j1, k1]))
    )  # fmt: skip


@njit(cache=True, parallel=True)
def sample_points(u, v, w, points, origin, h, y_periodic, out):
    """The face grids at points (P, 3) m by the exchange stencil: out (P, 3), in the
    grids' unit (m/s for the velocity). Each point's result is its own.

    `face_stencil`'s nine axis stencils are six distinct ones (along each axis, the
    faces of that axis' grid and the cell centres the other two grids sit at), located
    once: the same weights, 3x faster."""
    nx, ny, nz = w.shape[0], w.shape[1], w.shape[2] - 1
    for p in prange(points.shape[0]):
        gx = (points[p, 0] - origin[0]) / h
        gy = (points[p, 1] - origin[1]) / h
        gz = (points[p, 2] - origin[2]) / h
        # x: u's faces (the inflow face fixed); v and w at the cell centres
        xf0, xf1, xfw0, xfw1 = _axis(gx, 0.0, nx + 1, False, True, False)
        xc0, xc1, xcw0, xcw1 = _axis(gx, 0.5, nx, False, False, False)
        # y: v's faces (the slip walls fixed); u and w at the cell centres
        if y_periodic:
            yf0, yf1, yfw0, yfw1 = _axis(gy, 0.0, ny, True, False, False)
            yc0, yc1, ycw0, ycw1 = _axis(gy, 0.5, ny, True, False, False)
        else:
            yf0, yf1, yfw0, yfw1 = _axis(gy, 0.0, ny + 1, False, True, True)
            yc0, yc1, ycw0, ycw1 = _axis(gy, 0.5, ny, False, False, False)
        # z: w's faces (ground and sky fixed); u and v at the cell centres
        zf0, zf1, zfw0, zfw1 = _axis(gz, 0.0, nz + 1, False, True, True)
        zc0, zc1, zcw0, zcw1 = _axis(gz, 0.5, nz, False, False, False)
        out[p, 0] = _trilinear(u, xf0, xf1, yc0, yc1, zc0, zc1, xfw0, xfw1, ycw0, ycw1, zcw0, zcw1)
        out[p, 1] = _trilinear(v, xc0, xc1, yf0, yf1, zc0, zc1, xcw0, xcw1, yfw0, yfw1, zcw0, zcw1)
        out[p, 2] = _trilinear(w, xc0, xc1, yc0, yc1, zf0, zf1, xcw0, xcw1, ycw0, ycw1, zfw0, zfw1)


@njit(cache=True, inline="always")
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


# --- the drag points' bookkeeping (`physics.exchange.DragPoints`) ---------------------
# Segment s owns points first[s] .. first[s] + count[s] - 1; share (P,) is each point's
# part of its segment's drag (1 / count). Serial loops: ~1 ns a point, below a parallel
# region's worth (`kernels.threads`).


@njit(cache=True)
def points_on_segments(base, axis, first, count, along, out):
    """The drag points of segments at base (m, 3) m along unit axis (m, 3): out (P, 3) m,
    point p at base + axis along[p] (along (P,) m from its segment's base)."""
    for s in range(first.shape[0]):
        for p in range(first[s], first[s] + count[s]):
            for c in range(3):
                out[p, c] = base[s, c] + axis[s, c] * along[p]


@njit(cache=True)
def shares_of_segments(per_segment, first, count, share, out):
    """Each point's share of a per-segment quantity (m, q): out (P, q) = value share."""
    for s in range(first.shape[0]):
        for p in range(first[s], first[s] + count[s]):
            for c in range(per_segment.shape[1]):
                out[p, c] = per_segment[s, c] * share[p]


@njit(cache=True)
def _pairwise_sum(per_point, share, c, start, n):
    """sum of per_point[p, c] share[p] over p in start .. start + n - 1 in numpy's
    pairwise order (its `pairwise_sum`: sequential below 8 terms, eight running sums to
    128, halves above)."""
    if n < 8:
        total = -0.0
        for p in range(start, start + n):
            total += per_point[p, c] * share[p]
        return total
    if n <= 128:
        r = np.empty(8)
        for j in range(8):
            r[j] = per_point[start + j, c] * share[start + j]
        i = 8
        while i < n - n % 8:
            for j in range(8):
                r[j] += per_point[start + i + j, c] * share[start + i + j]
            i += 8
        total = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
        for p in range(start + i, start + n):
            total += per_point[p, c] * share[p]
        return total
    half = n // 2
    half -= half % 8
    return _pairwise_sum(per_point, share, c, start, half) + _pairwise_sum(
        per_point, share, c, start + half, n - half
    )


@njit(cache=True)
def share_weighted_means(per_point, first, count, share, out):
    """The share-weighted sum over each segment's points of per_point (P, q): out (m, q),
    the bits of np.add.reduceat(per_point * share[:, None], first, axis=0) (the first
    point, plus the pairwise sum of the others)."""
    for s in range(first.shape[0]):
        p0 = first[s]
        for c in range(per_point.shape[1]):
            total = per_point[p0, c] * share[p0]
            if count[s] > 1:
                total += _pairwise_sum(per_point, share, c, p0 + 1, count[s] - 1)
            out[s, c] = total


@njit(cache=True)
def row_norms(rows, out):
    """|row| of each row of rows (n, 3): out (n,)."""
    for r in range(rows.shape[0]):
        out[r] = np.sqrt(
            rows[r, 0] * rows[r, 0] + rows[r, 1] * rows[r, 1] + rows[r, 2] * rows[r, 2]
        )
