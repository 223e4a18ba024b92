"""Particle <-> MAC grid transfers and particle advection [Zhu & Bridson 2005; Bridson
2015, ch. 7]. Trilinear weights on each face grid.

Grid: cells of size h from `origin`; face grids u (nx+1, ny, nz) at (i, j+1/2, k+1/2) h,
v (nx, ny+1, nz) at (i+1/2, j, k+1/2) h, w (nx, ny, nz+1) at (i+1/2, j+1/2, k) h.
Particles: position (n, 3) m, velocity (n, 3) m/s, float64.

Every particle's result is its own, except in P2G, where each of P2G_CHUNKS fixed
chunks of the particles splats into its own copy of the face grids and the copies are
added in chunk order: the same bits at any thread count (`treewind.kernels.threads`).
"""

import numpy as np
from numba import njit, prange

#: Particle chunks of P2G, each splatting into a private copy of the face grids. Fixed,
#: not the thread count, so that the order of the sums, and so the result, is the same
#: at any thread count; 2, the cores of the machine kind treewind is built on (each chunk
#: costs one copy of the grids, 48 bytes a cell).
P2G_CHUNKS = 2


@njit(cache=True)
def _corner(x, offset, size, periodic):
    """Base index and fraction of coordinate x (in cells, minus the staggering offset)
    on a face grid with `size` samples along the axis."""
    g = x - offset
    if periodic:
        if g < 0.0 or g >= size:  # (inside, the wrap subtracts 0: skip its division)
            g -= size * np.floor(g / size)
        i = int(np.floor(g))
        return i, g - i
    i = int(np.floor(g))
    if i < 0:
        return 0, 0.0
    if i >= size - 1:
        return size - 2, 1.0
    return i, g - i


@njit(cache=True)
def _stencil(shape, gx, gy, gz, ox, oy, oz, y_periodic):
    """The 2 x 2 x 2 trilinear stencil of a point (cell units) on a face grid of `shape`
    with staggering (ox, oy, oz): lower corner (i, j, k), the upper y index j1 (wrapped
    when periodic: v stores the periodic face twice) and the fractions (fx, fy, fz)."""
    sx, sy, sz = shape
    i, fx = _corner(gx, ox, sx, False)
    k, fz = _corner(gz, oz, sz, False)
    if y_periodic:
        ny = sy - 1 if oy == 0.0 else sy
        j, fy = _corner(gy, oy, ny, True)
        j1 = (j + 1) % ny
    else:
        j, fy = _corner(gy, oy, sy, False)
        j1 = j + 1
    return i, j, j1, k, fx, fy, fz


@njit(cache=True)
def sample_face(grid, gx, gy, gz, ox, oy, oz, y_periodic):
    """Trilinear sample of one face grid at a point given in cell units (gx, gy, gz);
    (ox, oy, oz) is the grid's staggering (0 or 0.5 per axis). Clamped at the box
    (constant extrapolation), wrapped in y when periodic."""
    i, j, j1, k, fx, fy, fz = _stencil(grid.shape, gx, gy, gz, ox, oy, oz, y_periodic)
    c00 = grid[i, j, k] * (1 - fx) + grid[i + 1, j, k] * fx
    c10 = grid[i, j1, k] * (1 - fx) + grid[i + 1, j1, k] * fx
    c01 = grid[i, j, k + 1] * (1 - fx) + grid[i + 1, j, k + 1] * fx
    c11 = grid[i, j1, k + 1] * (1 - fx) + grid[i + 1, j1, k + 1] * fx
    return (c00 * (1 - fy) + c10 * fy) * (1 - fz) + (c01 * (1 - fy) + c11 * fy) * fz


@njit(cache=True, inline="always")
def corner_weights(fx, fy, fz):
    """The trilinear weights of the eight corners (w000, w100, w010, w110, w001, w101,
    w011, w111), w_abc the weight of corner (i + a, j + b, k + c)."""
    return (
        (1 - fx) * (1 - fy) * (1 - fz),
        fx * (1 - fy) * (1 - fz),
        (1 - fx) * fy * (1 - fz),
        fx * fy * (1 - fz),
        (1 - fx) * (1 - fy) * fz,
        fx * (1 - fy) * fz,
        (1 - fx) * fy * fz,
        fx * fy * fz,
    )


@njit(cache=True)
def sample_face_pair(grid_a, grid_b, gx, gy, gz, ox, oy, oz, y_periodic):
    """`sample_face` of two grids of the same shape at the same point (weights once)."""
    i, j, j1, k, fx, fy, fz = _stencil(grid_a.shape, gx, gy, gz, ox, oy, oz, y_periodic)
    w000, w100, w010, w110, w001, w101, w011, w111 = corner_weights(fx, fy, fz)
    a = (
        w000 * grid_a[i, j, k]
        + w100 * grid_a[i + 1, j, k]
        + w010 * grid_a[i, j1, k]
        + w110 * grid_a[i + 1, j1, k]
        + w001 * grid_a[i, j, k + 1]
        + w101 * grid_a[i + 1, j, k + 1]
        + w011 * grid_a[i, j1, k + 1]
        + w111 * grid_a[i + 1, j1, k + 1]
    )
    b = (
        w000 * grid_b[i, j, k]
        + w100 * grid_b[i + 1, j, k]
        + w010 * grid_b[i, j1, k]
        + w110 * grid_b[i + 1, j1, k]
        + w001 * grid_b[i, j, k + 1]
        + w101 * grid_b[i + 1, j, k + 1]
        + w011 * grid_b[i, j1, k + 1]
        + w111 * grid_b[i + 1, j1, k + 1]
    )
    return a, b


@njit(cache=True, parallel=True)
def sample_velocity(u, v, w, position, origin, h, y_periodic, out):
    """Grid velocity at each particle: (n, 3) m/s written to out (`sample_face` of the
    three grids, with the six axis stencils located once: `_sample_three`)."""
    n = position.shape[0]
    nx, ny, nz = w.shape[0], u.shape[1], u.shape[2]
    for p in prange(n):
        gx = (position[p, 0] - origin[0]) / h
        gy = (position[p, 1] - origin[1]) / h
        gz = (position[p, 2] - origin[2]) / h
        out[p, 0], out[p, 1], out[p, 2] = _sample_three(u, v, w, gx, gy, gz, nx, ny, nz, y_periodic)


@njit(cache=True, inline="always")
def _splat_plain(grid, weight, gx, gy, gz, ox, oy, oz, value, y_periodic):
    """Add a particle's trilinear share of `value` (and its weights) to the 8 faces
    around it: plain P2G, the weight products written out."""
    i, j, j1, k, fx, fy, fz = _stencil(grid.shape, gx, gy, gz, ox, oy, oz, y_periodic)
    ex = 1.0 - fx
    w00 = (1.0 - fy) * (1.0 - fz)
    w10 = fy * (1.0 - fz)
    w01 = (1.0 - fy) * fz
    w11 = fy * fz
    grid[i, j, k] += ex * w00 * value
    weight[i, j, k] += ex * w00
    grid[i + 1, j, k] += fx * w00 * value
    weight[i + 1, j, k] += fx * w00
    grid[i, j1, k] += ex * w10 * value
    weight[i, j1, k] += ex * w10
    grid[i + 1, j1, k] += fx * w10 * value
    weight[i + 1, j1, k] += fx * w10
    grid[i, j, k + 1] += ex * w01 * value
    weight[i, j, k + 1] += ex * w01
    grid[i + 1, j, k + 1] += fx * w01 * value
    weight[i + 1, j, k + 1] += fx * w01
    grid[i, j1, k + 1] += ex * w11 * value
    weight[i, j1, k + 1] += ex * w11
    grid[i + 1, j1, k + 1] += fx * w11 * value
    weight[i + 1, j1, k + 1] += fx * w11


@njit(cache=True)
def _splat(grid, weight, gx, gy, gz, ox, oy, oz, value, y_periodic, cx, cy, cz, h):
    """Add a particle's trilinear share to the 8 faces around it; with APIC the value
    carried to each face is value + c . (x_face - x_p) (c = (cx, cy, cz), the particle's
    velocity gradient for this component, 1/s) [Jiang et al. 2015]."""
    i, j, j1, k, fx, fy, fz = _stencil(grid.shape, gx, gy, gz, ox, oy, oz, y_periodic)
    for a in range(2):
        wa = fx if a else 1 - fx
        for b in range(2):
            wb = fy if b else 1 - fy
            jj = j1 if b else j
            for c in range(2):
                wc = fz if c else 1 - fz
                wt = wa * wb * wc
                carried = value + h * (cx * (a - fx) + cy * (b - fy) + cz * (c - fz))
                grid[i + a, jj, k + c] += wt * carried
                weight[i + a, jj, k + c] += wt


@njit(cache=True, parallel=True)
def particles_to_grid(
    position, velocity, origin, h, y_periodic, u, v, w, wu, wv, ww, private, affine
):
    """P2G: trilinear weighted mean of particle velocities on each face.

    u, v, w and the weight grids wu, wv, ww are filled; faces with no particle weight
    get 0 (the caller fills them). Faces are shared by neighbouring particles, so each
    of the c chunks of particles splats into its own copy, private (c, 2 (su + sv + sw))
    flat float64 (values, then weights, of the three grids), then the copies are summed
    in chunk order (c = P2G_CHUNKS: a fixed c gives the same bits at any thread count).
    affine: (n, 3, 3) 1/s, each particle's velocity gradient (row: component u, v, w;
    column: d/dx, d/dy, d/dz) for APIC, or (0, 3, 3) for plain trilinear P2G.
    """
    chunks = private.shape[0]
    n = position.shape[0]
    apic = n > 0 and affine.shape[0] == n
    su, sv, sw = u.size, v.size, w.size
    for c in prange(chunks):
        buf = private[c]
        buf[:] = 0.0
        pu = buf[0:su].reshape(u.shape)
        pv = buf[su : su + sv].reshape(v.shape)
        pw = buf[su + sv : su + sv + sw].reshape(w.shape)
        qu = buf[su + sv + sw : 2 * su + sv + sw].reshape(u.shape)
        qv = buf[2 * su + sv + sw : 2 * su + 2 * sv + sw].reshape(v.shape)
        qw = buf[2 * su + 2 * sv + sw : 2 * (su + sv + sw)].reshape(w.shape)
        start = c * n // chunks
        stop = (c + 1) * n // chunks
        for p in range(start, stop):
            gx = (position[p, 0] - origin[0]) / h
            gy = (position[p, 1] - origin[1]) / h
            gz = (position[p, 2] - origin[2]) / h
            if apic:
                a = affine[p]
                _splat(
                    pu,
                    qu,
                    gx,
                    gy,
                    gz,
                    0.0,
                    0.5,
                    0.5,
                    velocity[p, 0],
                    y_periodic,
                    a[0, 0],
                    a[0, 1],
                    a[0, 2],
                    h,
                )
                _splat(
                    pv,
                    qv,
                    gx,
                    gy,
                    gz,
                    0.5,
                    0.0,
                    0.5,
                    velocity[p, 1],
                    y_periodic,
                    a[1, 0],
                    a[1, 1],
                    a[1, 2],
                    h,
                )
                _splat(
                    pw,
                    qw,
                    gx,
                    gy,
                    gz,
                    0.5,
                    0.5,
                    0.0,
                    velocity[p, 2],
                    y_periodic,
                    a[2, 0],
                    a[2, 1],
                    a[2, 2],
                    h,
                )
            else:
                _splat_plain(pu, qu, gx, gy, gz, 0.0, 0.5, 0.5, velocity[p, 0], y_periodic)
                _splat_plain(pv, qv, gx, gy, gz, 0.5, 0.0, 0.5, velocity[p, 1], y_periodic)
                _splat_plain(pw, qw, gx, gy, gz, 0.5, 0.5, 0.0, velocity[p, 2], y_periodic)
    # the copies, added in chunk order, in one region over the faces (u, then v, then w)
    flat_u, flat_v, flat_w = u.reshape(-1), v.reshape(-1), w.reshape(-1)
    flat_wu, flat_wv, flat_ww = wu.reshape(-1), wv.reshape(-1), ww.reshape(-1)
    faces = su + sv + sw
    for f in prange(faces):
        value = 0.0
        weight = 0.0
        for c in range(chunks):
            value += private[c, f]
            weight += private[c, faces + f]
        if weight > 0.0:
            value /= weight
        if f < su:
            flat_u[f], flat_wu[f] = value, weight
        elif f < su + sv:
            flat_v[f - su], flat_wv[f - su] = value, weight
        else:
            flat_w[f - su - sv], flat_ww[f - su - sv] = value, weight


@njit(cache=True, inline="always")
def _midpoint_move(u, v, w, position, p, gx, gy, gz, a, b, c, h, dt, y_periodic):
    """The second stage of RK2: particle p (at gx, gy, gz in cell units, grid velocity
    (a, b, c) m/s there) moves by dt times the grid velocity at the half-step point."""
    gx += 0.5 * dt * a / h
    gy += 0.5 * dt * b / h
    gz += 0.5 * dt * c / h
    position[p, 0] += dt * sample_face(u, gx, gy, gz, 0.0, 0.5, 0.5, y_periodic)
    position[p, 1] += dt * sample_face(v, gx, gy, gz, 0.5, 0.0, 0.5, y_periodic)
    position[p, 2] += dt * sample_face(w, gx, gy, gz, 0.5, 0.5, 0.0, y_periodic)


@njit(cache=True, parallel=True)
def grid_to_particles_and_advect(
    u_new,
    v_new,
    w_new,
    u_old,
    v_old,
    w_old,
    position,
    velocity,
    origin,
    h,
    y_periodic,
    flip_ratio,
    dt,
):
    """G2P then advection, in one pass over the particles.

    G2P: v_p = r (v_p + u_new(x_p) - u_old(x_p)) + (1 - r) u_new(x_p), the FLIP/PIC
    blend with ratio r [Zhu & Bridson 2005]. Advection: the midpoint rule (RK2) through
    the new grid velocity, whose first stage u_new(x_p) G2P has just sampled.
    """
    n = position.shape[0]
    for p in prange(n):
        x, y, z = position[p, 0], position[p, 1], position[p, 2]
        gx = (x - origin[0]) / h
        gy = (y - origin[1]) / h
        gz = (z - origin[2]) / h
        un, uo = sample_face_pair(u_new, u_old, gx, gy, gz, 0.0, 0.5, 0.5, y_periodic)
        vn, vo = sample_face_pair(v_new, v_old, gx, gy, gz, 0.5, 0.0, 0.5, y_periodic)
        wn, wo = sample_face_pair(w_new, w_old, gx, gy, gz, 0.5, 0.5, 0.0, y_periodic)
        velocity[p, 0] = flip_ratio * (velocity[p, 0] + un - uo) + (1 - flip_ratio) * un
        velocity[p, 1] = flip_ratio * (velocity[p, 1] + vn - vo) + (1 - flip_ratio) * vn
        velocity[p, 2] = flip_ratio * (velocity[p, 2] + wn - wo) + (1 - flip_ratio) * wn
        _midpoint_move(u_new, v_new, w_new, position, p, gx, gy, gz, un, vn, wn, h, dt, y_periodic)


@njit(cache=True)
def sample_face_gradient(grid, gx, gy, gz, ox, oy, oz, y_periodic, h, out):
    """Value of the trilinear interpolant of one face grid and its gradient (1/s) at a
    point in cell units; gradient written to out (3,)."""
    i, j, j1, k, fx, fy, fz = _stencil(grid.shape, gx, gy, gz, ox, oy, oz, y_periodic)
    value = 0.0
    out[0] = 0.0
    out[1] = 0.0
    out[2] = 0.0
    for a in range(2):
        wa, da = (fx, 1.0) if a else (1 - fx, -1.0)
        for b in range(2):
            wb, db = (fy, 1.0) if b else (1 - fy, -1.0)
            jj = j1 if b else j
            for c in range(2):
                wc, dc = (fz, 1.0) if c else (1 - fz, -1.0)
                g = grid[i + a, jj, k + c]
                value += wa * wb * wc * g
                out[0] += da * wb * wc * g / h
                out[1] += wa * db * wc * g / h
                out[2] += wa * wb * dc * g / h
    return value


@njit(cache=True, parallel=True)
def grid_to_particles_apic(u, v, w, position, velocity, affine, origin, h, y_periodic):
    """APIC G2P [Jiang et al. 2015]: each particle takes the grid velocity at its place
    and the gradient of each component, (n, 3) and (n, 3, 3) written."""
    n = position.shape[0]
    for p in prange(n):
        gx = (position[p, 0] - origin[0]) / h
        gy = (position[p, 1] - origin[1]) / h
        gz = (position[p, 2] - origin[2]) / h
        velocity[p, 0] = sample_face_gradient(
            u, gx, gy, gz, 0.0, 0.5, 0.5, y_periodic, h, affine[p, 0]
        )
        velocity[p, 1] = sample_face_gradient(
            v, gx, gy, gz, 0.5, 0.0, 0.5, y_periodic, h, affine[p, 1]
        )
        velocity[p, 2] = sample_face_gradient(
            w, gx, gy, gz, 0.5, 0.5, 0.0, y_periodic, h, affine[p, 2]
        )


@njit(cache=True, parallel=True)
def advect_rk2(u, v, w, position, origin, h, y_periodic, dt, first_stage):
    """Move particles through the grid velocity by the midpoint rule (RK2).

    first_stage (n, 3) m/s: the grid velocity at each particle when the caller has it
    already (APIC G2P leaves exactly that in the particle velocity), or (0, 3) to
    sample it here."""
    n = position.shape[0]
    known = first_stage.shape[0] == n
    for p in prange(n):
        x, y, z = position[p, 0], position[p, 1], position[p, 2]
        gx, gy, gz = (x - origin[0]) / h, (y - origin[1]) / h, (z - origin[2]) / h
        if known:
            a, b, c = first_stage[p, 0], first_stage[p, 1], first_stage[p, 2]
        else:
            a = sample_face(u, gx, gy, gz, 0.0, 0.5, 0.5, y_periodic)
            b = sample_face(v, gx, gy, gz, 0.5, 0.0, 0.5, y_periodic)
            c = sample_face(w, gx, gy, gz, 0.5, 0.5, 0.0, y_periodic)
        _midpoint_move(u, v, w, position, p, gx, gy, gz, a, b, c, h, dt, y_periodic)


@njit(cache=True, inline="always")
def _wrap_into_cell(position, p, lo, hi, y_periodic, margin, origin, h, nx, ny, nz):
    """Particle p, inside the box along x: y wrapped (periodic) or clamped `margin`
    inside the walls and z clamped, in place; returns its cell (i, j, k)."""
    x, y, z = position[p, 0], position[p, 1], position[p, 2]
    if y_periodic:
        y = y - (hi[1] - lo[1]) * np.floor((y - lo[1]) / (hi[1] - lo[1]))
    else:
        y = min(max(y, lo[1] + margin), hi[1] - margin)
    z = min(max(z, lo[2] + margin), hi[2] - margin)
    position[p, 1], position[p, 2] = y, z
    i = min(max(int((x - origin[0]) / h), 0), nx - 1)
    j = min(max(int((y - origin[1]) / h), 0), ny - 1)
    k = min(max(int((z - origin[2]) / h), 0), nz - 1)
    return i, j, k


@njit(cache=True, inline="always")
def _flat_cell(position, p, lo, hi, y_periodic, margin, origin, h, nx, ny, nz):
    """Particle p's flat cell (i ny + j) nz + k after `_wrap_into_cell`, or -1 if it is
    past the x ends of the box [lo, hi] (leaving)."""
    x = position[p, 0]
    if x < lo[0] or x >= hi[0]:
        return -1
    i, j, k = _wrap_into_cell(position, p, lo, hi, y_periodic, margin, origin, h, nx, ny, nz)
    return (i * ny + j) * nz + k


@njit(cache=True)
def sort_into_cells(position, lo, hi, y_periodic, margin, origin, h, source, counts, cell_of):
    """The particles to keep and their cells, in one pass.

    Particles with lo[0] <= x < hi[0] are kept: their indices, increasing, go to the
    front of source (n,) int64 and their flat cell indices (i ny + j) nz + k to the
    front of cell_of (n,) int64; counts (nx, ny, nz) int64 is set to the particles per
    cell. y is wrapped (periodic) or clamped, z clamped, into [lo + margin, hi - margin]
    in place. Returns how many are kept.
    """
    nx, ny, nz = counts.shape
    counts[:] = 0
    n = position.shape[0]
    kept = 0
    for p in range(n):
        x = position[p, 0]
        if x < lo[0] or x >= hi[0]:
            continue
        i, j, k = _wrap_into_cell(position, p, lo, hi, y_periodic, margin, origin, h, nx, ny, nz)
        counts[i, j, k] += 1
        source[kept] = p
        cell_of[kept] = (i * ny + j) * nz + k
        kept += 1
    return kept


# --- the sorted layout (issue 20): particles in cell order, float32 storage -------------
#
# The particles' arrays are kept in the order of their cells (x slab by x slab), so that
# P2G needs no private copies of the grids: a particle in slab i (i h <= x - x0 < (i+1) h)
# reaches x indices i - 1 .. i + 1 of the three face grids, so slabs three apart never
# share a face, and P2G runs in three passes (slabs i = 0, 1, 2 mod 3), each a parallel
# loop over its slabs, each slab's particles in their stored order: every face's sum
# has the same order at any thread count. Positions and velocities are stored as
# float32 and computed in float64.


@njit(cache=True, inline="always")
def _axis_stencils(g, cells, periodic):
    """The trilinear stencils along one axis at g (cell units) of the two kinds of
    sample on it: nodes at the cell faces (offset 0; cells + 1 nodes, or `cells` nodes
    wrapping when periodic) and at the cell centres (offset 1/2; `cells` nodes). Returns
    (lower, upper, fraction) of the face nodes, then of the centre nodes; the same
    clamping as `_corner`."""
    if periodic:
        a = g
        if a < 0.0 or a >= cells:  # (a particle is inside; its midpoint may not be)
            a -= cells * np.floor(a / cells)
        i0 = int(np.floor(a))
        f0 = a - i0
        b = g - 0.5
        if b < 0.0 or b >= cells:
            b -= cells * np.floor(b / cells)
        ih = int(np.floor(b))
        fh = b - ih
        return i0, (i0 + 1) % cells, f0, ih, (ih + 1) % cells, fh
    i0, f0 = _corner(g, 0.0, cells + 1, False)
    ih, fh = _corner(g, 0.5, cells, False)
    return i0, i0 + 1, f0, ih, ih + 1, fh


@njit(cache=True, inline="always")
def _trilinear(grid, i, i1, fx, j, j1, fy, k, k1, fz):
    """`sample_face`'s interpolation at a stencil already located."""
    c00 = grid[i, j, k] * (1 - fx) + grid[i1, j, k] * fx
    c10 = grid[i, j1, k] * (1 - fx) + grid[i1, j1, k] * fx
    c01 = grid[i, j, k1] * (1 - fx) + grid[i1, j, k1] * fx
    c11 = grid[i, j1, k1] * (1 - fx) + grid[i1, j1, k1] * fx
    return (c00 * (1 - fy) + c10 * fy) * (1 - fz) + (c01 * (1 - fy) + c11 * fy) * fz


@njit(cache=True, inline="always")
def _sample_three(u, v, w, gx, gy, gz, nx, ny, nz, y_periodic):
    """The three face grids' trilinear samples at a point in cell units, the six axis
    stencils located once."""
    x0, x1, fx0, xh, xh1, fxh = _axis_stencils(gx, nx, False)
    y0, y1, fy0, yh, yh1, fyh = _axis_stencils(gy, ny, y_periodic)
    z0, z1, fz0, zh, zh1, fzh = _axis_stencils(gz, nz, False)
    a = _trilinear(u, x0, x1, fx0, yh, yh1, fyh, zh, zh1, fzh)
    b = _trilinear(v, xh, xh1, fxh, y0, y1, fy0, zh, zh1, fzh)
    c = _trilinear(w, xh, xh1, fxh, yh, yh1, fyh, z0, z1, fz0)
    return a, b, c


@njit(cache=True, parallel=True)
def g2p_advect_sorted(
    u_new, v_new, w_new, u_old, v_old, w_old, position, velocity, origin, h, y_periodic,
    flip_ratio, dt, lo, hi, margin, cell_of,
):  # fmt: skip
    """`grid_to_particles_and_advect` with the stencils shared between the three grids
    (and between the new and old grids): the same FLIP/PIC blend and midpoint rule.
    position, velocity (n, 3), float32 or float64, updated in place. Then, as
    `classify_cells` would on the moved particles (the reseeding's first pass, done here
    while the particle is in registers): y wrapped or clamped `margin` inside the box
    [lo, hi] and z clamped, in place, and cell_of (n,) int32 written, -1 for a particle
    past the x ends."""
    n = position.shape[0]
    nx, ny, nz = w_new.shape[0], u_new.shape[1], u_new.shape[2]
    for p in prange(n):
        gx = (position[p, 0] - origin[0]) / h
        gy = (position[p, 1] - origin[1]) / h
        gz = (position[p, 2] - origin[2]) / h
        x0, x1, fx0, xh, xh1, fxh = _axis_stencils(gx, nx, False)
        y0, y1, fy0, yh, yh1, fyh = _axis_stencils(gy, ny, y_periodic)
        z0, z1, fz0, zh, zh1, fzh = _axis_stencils(gz, nz, False)
        un = _trilinear(u_new, x0, x1, fx0, yh, yh1, fyh, zh, zh1, fzh)
        uo = _trilinear(u_old, x0, x1, fx0, yh, yh1, fyh, zh, zh1, fzh)
        vn = _trilinear(v_new, xh, xh1, fxh, y0, y1, fy0, zh, zh1, fzh)
        vo = _trilinear(v_old, xh, xh1, fxh, y0, y1, fy0, zh, zh1, fzh)
        wn = _trilinear(w_new, xh, xh1, fxh, yh, yh1, fyh, z0, z1, fz0)
        wo = _trilinear(w_old, xh, xh1, fxh, yh, yh1, fyh, z0, z1, fz0)
        velocity[p, 0] = flip_ratio * (velocity[p, 0] + un - uo) + (1 - flip_ratio) * un
        velocity[p, 1] = flip_ratio * (velocity[p, 1] + vn - vo) + (1 - flip_ratio) * vn
        velocity[p, 2] = flip_ratio * (velocity[p, 2] + wn - wo) + (1 - flip_ratio) * wn
        a, b, c = _sample_three(
            u_new, v_new, w_new, gx + 0.5 * dt * un / h, gy + 0.5 * dt * vn / h,
            gz + 0.5 * dt * wn / h, nx, ny, nz, y_periodic,
        )  # fmt: skip
        position[p, 0] += dt * a
        position[p, 1] += dt * b
        position[p, 2] += dt * c
        cell_of[p] = _flat_cell(position, p, lo, hi, y_periodic, margin, origin, h, nx, ny, nz)


@njit(cache=True, inline="always")
def _splat_sums(acc, i, i1, fx, j, j1, fy, k, k1, fz, value):
    """Add a particle's trilinear share of `value` and its weights to the 8 nodes of a
    located stencil; acc (..., 2): weighted sums, then weights, side by side (one cache
    line for both)."""
    ex = 1.0 - fx
    w00 = (1.0 - fy) * (1.0 - fz)
    w10 = fy * (1.0 - fz)
    w01 = (1.0 - fy) * fz
    w11 = fy * fz
    a = ex * w00
    acc[i, j, k, 0] += a * value
    acc[i, j, k, 1] += a
    a = fx * w00
    acc[i1, j, k, 0] += a * value
    acc[i1, j, k, 1] += a
    a = ex * w10
    acc[i, j1, k, 0] += a * value
    acc[i, j1, k, 1] += a
    a = fx * w10
    acc[i1, j1, k, 0] += a * value
    acc[i1, j1, k, 1] += a
    a = ex * w01
    acc[i, j, k1, 0] += a * value
    acc[i, j, k1, 1] += a
    a = fx * w01
    acc[i1, j, k1, 0] += a * value
    acc[i1, j, k1, 1] += a
    a = ex * w11
    acc[i, j1, k1, 0] += a * value
    acc[i, j1, k1, 1] += a
    a = fx * w11
    acc[i1, j1, k1, 0] += a * value
    acc[i1, j1, k1, 1] += a


@njit(cache=True, parallel=True)
def particles_to_grid_sorted(
    position, velocity, slab_start, origin, h, y_periodic, au, av, aw, affine
):
    """P2G sums over particles stored slab by slab (slab_start (nx + 1,) int: slab i's
    particles are rows slab_start[i] .. slab_start[i + 1]) into au (nx + 1, ny, nz, 2),
    av, aw (the face grids' shapes + (2,): weighted velocity sums, then weights; zeroed
    here), in three passes of slabs three apart (the module's sorted layout), the six
    axis stencils of a particle located once. affine (n, 3, 3) for APIC or (0, 3, 3)."""
    au[:] = 0.0
    av[:] = 0.0
    aw[:] = 0.0
    nx = slab_start.shape[0] - 1
    ny, nz = au.shape[1], au.shape[2]
    n = position.shape[0]
    apic = n > 0 and affine.shape[0] == n
    for colour in range(3):
        for s in prange((nx - colour + 2) // 3):
            i = colour + 3 * s
            for p in range(slab_start[i], slab_start[i + 1]):
                gx = (position[p, 0] - origin[0]) / h
                gy = (position[p, 1] - origin[1]) / h
                gz = (position[p, 2] - origin[2]) / h
                if apic:
                    a = affine[p]
                    _splat(au[:, :, :, 0], au[:, :, :, 1], gx, gy, gz, 0.0, 0.5, 0.5,
                           velocity[p, 0], y_periodic, a[0, 0], a[0, 1], a[0, 2], h)  # fmt: skip
                    _splat(av[:, :, :, 0], av[:, :, :, 1], gx, gy, gz, 0.5, 0.0, 0.5,
                           velocity[p, 1], y_periodic, a[1, 0], a[1, 1], a[1, 2], h)  # fmt: skip
                    _splat(aw[:, :, :, 0], aw[:, :, :, 1], gx, gy, gz, 0.5, 0.5, 0.0,
                           velocity[p, 2], y_periodic, a[2, 0], a[2, 1], a[2, 2], h)  # fmt: skip
                    continue
                x0, x1, fx0, xh, xh1, fxh = _axis_stencils(gx, nx, False)
                y0, y1, fy0, yh, yh1, fyh = _axis_stencils(gy, ny, y_periodic)
                z0, z1, fz0, zh, zh1, fzh = _axis_stencils(gz, nz, False)
                _splat_sums(au, x0, x1, fx0, yh, yh1, fyh, zh, zh1, fzh, velocity[p, 0])
                _splat_sums(av, xh, xh1, fxh, y0, y1, fy0, zh, zh1, fzh, velocity[p, 1])
                _splat_sums(aw, xh, xh1, fxh, yh, yh1, fyh, z0, z1, fz0, velocity[p, 2])


@njit(cache=True, parallel=True)
def finish_p2g(acc, grid):
    """grid = sums / weights (acc (*grid.shape, 2)) on the faces with weight, unchanged
    elsewhere (faces no particle reaches keep their last velocity)."""
    flat_a = acc.reshape(-1, 2)
    flat_g = grid.reshape(-1)
    for f in prange(flat_g.shape[0]):
        if flat_a[f, 1] > 0.0:
            flat_g[f] = flat_a[f, 0] / flat_a[f, 1]


@njit(cache=True, parallel=True)
def gather_rows(source, order, out):
    """out[i] = source[order[i]] for rows of 2D arrays (m, q)."""
    q = source.shape[1]
    for i in prange(order.shape[0]):
        row = order[i]
        for c in range(q):
            out[i, c] = source[row, c]


@njit(cache=True, parallel=True)
def max_abs(values, partial):
    """max |values| over an (n, q) array without a temporary (fixed chunks: partial
    (c,) per chunk, then the chunks in order)."""
    chunks = partial.shape[0]
    n = values.shape[0]
    for c in prange(chunks):
        m = 0.0
        for p in range(c * n // chunks, (c + 1) * n // chunks):
            for d in range(values.shape[1]):
                a = abs(values[p, d])
                if a > m:
                    m = a
        partial[c] = m
    return partial.max()


@njit(cache=True, parallel=True)
def classify_cells(position, lo, hi, y_periodic, margin, origin, h, shape, cell_of):
    """`sort_into_cells` without the compaction, in parallel: y wrapped or clamped and z
    clamped in place, and cell_of (n,) the flat cell (i ny + j) nz + k of each particle
    (shape: (nx, ny, nz)), or -1 for those past the x ends (leaving)."""
    nx, ny, nz = shape
    for p in prange(position.shape[0]):
        cell_of[p] = _flat_cell(position, p, lo, hi, y_periodic, margin, origin, h, nx, ny, nz)


@njit(cache=True, parallel=True)
def count_cells(cell_of, chunk_counts):
    """Particles per cell in fixed chunks of the rows: chunk_counts (c, cells) int64
    (cell_of < 0 not counted); returns their sum over the chunks (cells,)."""
    chunks, cells = chunk_counts.shape
    m = cell_of.shape[0]
    for c in prange(chunks):
        row = chunk_counts[c]
        row[:] = 0
        for q in range(c * m // chunks, (c + 1) * m // chunks):
            if cell_of[q] >= 0:
                row[cell_of[q]] += 1
    total = np.zeros(cells, dtype=np.int64)
    for c in range(chunks):
        total += chunk_counts[c]
    return total


@njit(cache=True, parallel=True)
def order_rows_by_cell(cell_of, order, cell_start, chunk_counts):
    """The rows with cell_of >= 0, in cell order and, within a cell, in row order:
    order[:m] the rows, cell_start (cells + 1,) each cell's first place; chunk_counts
    (c, cells) int64 as `count_cells` left it for this cell_of (rewritten here). Returns
    m. The same order at any thread count (each chunk places its rows after those of
    the earlier chunks in every cell)."""
    chunks, cells = chunk_counts.shape
    m = cell_of.shape[0]
    cell_start[0] = 0
    for cell in range(cells):
        total = 0
        for c in range(chunks):
            here = chunk_counts[c, cell]
            chunk_counts[c, cell] = cell_start[cell] + total  # this chunk's first place
            total += here
        cell_start[cell + 1] = cell_start[cell] + total
    for c in prange(chunks):
        fill = chunk_counts[c]
        for q in range(c * m // chunks, (c + 1) * m // chunks):
            cell = cell_of[q]
            if cell >= 0:
                order[fill[cell]] = q
                fill[cell] += 1
    return cell_start[cells]
