"""Multigrid-preconditioned conjugate gradients for the projection's Poisson problem
[McAdams, Sifakis & Teran 2010; Tatebe 1993, *The multigrid preconditioned conjugate
gradient method*].

The matrix is the one of `treewind.kernels.pressure` (the 7-point Laplacian of the wind
box in the unknowns s = dt p / (rho h): Neumann at fixed faces, Dirichlet at the open
outflow, periodic y when asked). Each level l of the hierarchy stores it as

    (A s)_c = diag_c s_c - sum over the faces f of cell c of a_f s_(neighbour across f)

with four (nx, ny, nz) float64 arrays: diag, and the face weights ax, ay, az of the face
between a cell and its +x, +y, +z neighbour (0 where there is no face: the last cell of
x and z, the last of y unless periodic, where it is the wrap-around face to j = 0).

Coarsening: cells are aggregated in 2 x 2 x 2 blocks (ceil(n / 2) coarse cells along each
axis, an odd last cell alone), prolongation P is piecewise constant, restriction is its
transpose (the sum over the children), and the coarse matrix is the Galerkin product
P^T A P: a coarse face weight is the sum of the fine faces between its two aggregates;
a coarse diagonal is the sum of its children's diagonals minus twice the weights of the
faces inside the aggregate. So every level is symmetric positive definite (the outflow's
Dirichlet term is summed down), odd sizes and periodic sides need no special case, and
the hierarchy goes down to a few cells, which are solved exactly (a dense inverse).

Preconditioner: one V-cycle, red-black Gauss-Seidel smoothing (red-black before the
coarse correction, black-red after: the cycle is a symmetric operator, as CG needs).
The piecewise-constant coarse space makes a weak standalone solver but, inside CG, a
preconditioner whose iteration count grows slowly with the grid [Tatebe 1993].

Threads: every loop is a prange over the slabs i of a level (coarse slabs for the
restriction), each slab swept in a fixed order, on the threads `threads_for` gives the
whole solve. (A plain serial copy of the smoother was 4-9x slower than the prange loop
on one thread: numba compiles a parallel loop's body knowing its arrays do not alias.) A
colour's cells depend only on the other colour's, except across the periodic wrap of an
odd ny, which lies inside one slab. Dot products are per-slab partials added in slab
order. So the result is the same bits at any thread count.
"""

import numpy as np
from numba import njit, prange
from numba.typed import List

from treewind.kernels.pressure import (
    _in_order,
    _initial_residual,
    _new_direction,
    _step_solution,
)

#: The coarsest level has at most this many cells, solved by its dense inverse.
BOTTOM_CELLS = 128


# --- the hierarchy ---------------------------------------------------------------------


def finest_level(shape, x_open_high: bool, y_periodic: bool):
    """(diag, ax, ay, az) of the wind box's matrix (`pressure._laplacian_at`)."""
    nx, ny, nz = shape
    ax = np.zeros(shape)
    ay = np.zeros(shape)
    az = np.zeros(shape)
    ax[:-1] = 1.0
    az[:, :, :-1] = 1.0
    ay[:, :-1] = 1.0
    if y_periodic and ny > 1:
        ay[:, -1] = 1.0
    diag = _diagonal_of(ax, ay, az, y_periodic)
    if x_open_high:
        diag[-1] += 1.0
    return diag, ax, ay, az


def _diagonal_of(ax, ay, az, y_periodic):
    """Sum of the face weights around each cell (the Neumann Laplacian's diagonal)."""
    diag = ax.copy()
    diag[1:] += ax[:-1]
    diag += ay
    if y_periodic:
        diag += np.roll(ay, 1, axis=1)
    else:
        diag[:, 1:] += ay[:, :-1]
    diag += az
    diag[:, :, 1:] += az[:, :, :-1]
    return diag


@njit(cache=True)
def galerkin_coarsen(diag, ax, ay, az, y_periodic, cdiag, cax, cay, caz):
    """P^T A P for 2 x 2 x 2 aggregates (the module docstring): the coarse arrays
    (ceil(n / 2) per axis, zeroed here) from the fine ones."""
    nx, ny, nz = diag.shape
    cdiag[:] = 0.0
    cax[:] = 0.0
    cay[:] = 0.0
    caz[:] = 0.0
    for i in range(nx):
        ci = i // 2
        for j in range(ny):
            cj = j // 2
            for k in range(nz):
                ck = k // 2
                cdiag[ci, cj, ck] += diag[i, j, k]
                a = ax[i, j, k]
                if a != 0.0:
                    if (i + 1) // 2 == ci:
                        cdiag[ci, cj, ck] -= 2.0 * a
                    else:
                        cax[ci, cj, ck] += a
                a = ay[i, j, k]
                if a != 0.0:
                    j1 = j + 1 if j + 1 < ny else 0  # the wrap face when periodic
                    if j1 // 2 == cj:
                        cdiag[ci, cj, ck] -= 2.0 * a
                    else:
                        cay[ci, cj, ck] += a
                a = az[i, j, k]
                if a != 0.0:
                    if (k + 1) // 2 == ck:
                        cdiag[ci, cj, ck] -= 2.0 * a
                    else:
                        caz[ci, cj, ck] += a


class Hierarchy:
    """The levels of the preconditioner for one grid, built once.

    diag, ax, ay, az, x, r: typed lists over the levels (finest first) of (nx, ny, nz)
    arrays: the matrix, and the cycle's correction and right-hand side; bottom_inverse:
    (m, m) the coarsest level's inverse, m its cells."""

    def __init__(self, shape, x_open_high: bool, y_periodic: bool):
        self.y_periodic = y_periodic
        diag, ax, ay, az = finest_level(shape, x_open_high, y_periodic)
        self.diag, self.ax, self.ay, self.az = List(), List(), List(), List()
        self.x, self.r = List(), List()
        self.shapes = []
        while True:
            for store, array in zip(
                (self.diag, self.ax, self.ay, self.az), (diag, ax, ay, az), strict=True
            ):
                store.append(array)
            self.x.append(np.zeros(diag.shape))
            self.r.append(np.zeros(diag.shape))
            self.shapes.append(diag.shape)
            if diag.size <= BOTTOM_CELLS:
                break
            coarse = tuple((n + 1) // 2 for n in diag.shape)
            arrays = [np.zeros(coarse) for _ in range(4)]
            galerkin_coarsen(diag, ax, ay, az, y_periodic, *arrays)
            diag, ax, ay, az = arrays
        self.bottom_inverse = np.linalg.inv(self._dense(diag, ax, ay, az))

    def _dense(self, diag, ax, ay, az) -> np.ndarray:
        """The coarsest level's matrix, (m, m), from its arrays (A applied to each unit
        vector)."""
        m = diag.size
        out = np.empty((m, m))
        unit = np.zeros(diag.shape)
        column = np.empty(diag.shape)
        for c in range(m):
            unit.flat[c] = 1.0
            apply_level(unit, diag, ax, ay, az, self.y_periodic, column)
            out[:, c] = column.ravel()
            unit.flat[c] = 0.0
        return out

    @property
    def levels(self) -> int:
        return len(self.shapes)


# --- one level's operations --------------------------------------------------------------


@njit(cache=True, inline="always")
def _neighbours(s, ax, ay, az, i, j, k, y_periodic):
    """sum_f a_f s_(neighbour across f) at cell (i, j, k)."""
    nx, ny, nz = s.shape
    acc = 0.0
    if i > 0:
        acc += ax[i - 1, j, k] * s[i - 1, j, k]
    if i < nx - 1:
        acc += ax[i, j, k] * s[i + 1, j, k]
    if j > 0:
        acc += ay[i, j - 1, k] * s[i, j - 1, k]
    elif y_periodic:
        acc += ay[i, ny - 1, k] * s[i, ny - 1, k]
    if j < ny - 1:
        acc += ay[i, j, k] * s[i, j + 1, k]
    elif y_periodic:
        acc += ay[i, j, k] * s[i, 0, k]
    if k > 0:
        acc += az[i, j, k - 1] * s[i, j, k - 1]
    if k < nz - 1:
        acc += az[i, j, k] * s[i, j, k + 1]
    return acc


@njit(cache=True, inline="always")
def _unit_neighbours(s, i, j, k, y_periodic):
    """`_neighbours` on the finest level, where every face weight is 1."""
    nx, ny, nz = s.shape
    acc = 0.0
    if i > 0:
        acc += s[i - 1, j, k]
    if i < nx - 1:
        acc += s[i + 1, j, k]
    if j > 0:
        acc += s[i, j - 1, k]
    elif y_periodic and ny > 1:
        acc += s[i, ny - 1, k]
    if j < ny - 1:
        acc += s[i, j + 1, k]
    elif y_periodic and ny > 1:
        acc += s[i, 0, k]
    if k > 0:
        acc += s[i, j, k - 1]
    if k < nz - 1:
        acc += s[i, j, k + 1]
    return acc


@njit(cache=True)
def apply_level(s, diag, ax, ay, az, y_periodic, out):
    """out = A s on one level."""
    nx, ny, nz = s.shape
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                out[i, j, k] = diag[i, j, k] * s[i, j, k] - _neighbours(
                    s, ax, ay, az, i, j, k, y_periodic
                )


@njit(cache=True, inline="always")
def _smooth_slab(i, colour, x, r, diag, ax, ay, az, y_periodic):
    """Gauss-Seidel update of the cells of one colour ((i + j + k) % 2) in slab i."""
    ny, nz = x.shape[1], x.shape[2]
    for j in range(ny):
        for k in range((i + j + colour) % 2, nz, 2):
            x[i, j, k] = (r[i, j, k] + _neighbours(x, ax, ay, az, i, j, k, y_periodic)) / diag[
                i, j, k
            ]


@njit(cache=True, parallel=True)
def _smooth_coarse(colour, x, r, diag, ax, ay, az, y_periodic):
    for i in prange(x.shape[0]):
        _smooth_slab(i, colour, x, r, diag, ax, ay, az, y_periodic)


@njit(cache=True, parallel=True)
def _smooth_finest(colour, x, r, diag, y_periodic):
    """`_smooth_slab` over the finest level (unit face weights)."""
    nx, ny, nz = x.shape
    for i in prange(nx):
        for j in range(ny):
            for k in range((i + j + colour) % 2, nz, 2):
                x[i, j, k] = (r[i, j, k] + _unit_neighbours(x, i, j, k, y_periodic)) / diag[i, j, k]


@njit(cache=True)
def _smooth(lev, colour, x, r, diag, ax, ay, az, y_periodic):
    if lev == 0:
        _smooth_finest(colour, x, r, diag, y_periodic)
    else:
        _smooth_coarse(colour, x, r, diag, ax, ay, az, y_periodic)


@njit(cache=True, inline="always")
def _restrict_slab(ci, x, r, diag, ax, ay, az, y_periodic, coarse):
    """Coarse slab ci of P^T (r - A x): the fine residuals summed over each aggregate."""
    nx, ny, nz = x.shape
    coarse[ci] = 0.0
    for i in range(2 * ci, min(2 * ci + 2, nx)):
        for j in range(ny):
            for k in range(nz):
                res = (
                    r[i, j, k]
                    - diag[i, j, k] * x[i, j, k]
                    + _neighbours(x, ax, ay, az, i, j, k, y_periodic)
                )
                coarse[ci, j // 2, k // 2] += res


@njit(cache=True, parallel=True)
def _restrict_parallel(x, r, diag, ax, ay, az, y_periodic, coarse):
    for ci in prange(coarse.shape[0]):
        _restrict_slab(ci, x, r, diag, ax, ay, az, y_periodic, coarse)


@njit(cache=True, parallel=True)
def _restrict_finest(x, r, diag, y_periodic, coarse):
    """`_restrict_slab` from the finest level (unit face weights)."""
    nx, ny, nz = x.shape
    for ci in prange(coarse.shape[0]):
        coarse[ci] = 0.0
        for i in range(2 * ci, min(2 * ci + 2, nx)):
            for j in range(ny):
                for k in range(nz):
                    res = (
                        r[i, j, k]
                        - diag[i, j, k] * x[i, j, k]
                        + _unit_neighbours(x, i, j, k, y_periodic)
                    )
                    coarse[ci, j // 2, k // 2] += res


@njit(cache=True)
def _restrict(lev, x, r, diag, ax, ay, az, y_periodic, coarse):
    if lev == 0:
        _restrict_finest(x, r, diag, y_periodic, coarse)
    else:
        _restrict_parallel(x, r, diag, ax, ay, az, y_periodic, coarse)


@njit(cache=True, inline="always")
def _prolong_slab(i, x, coarse, weight):
    """x += P coarse on slab i (each fine cell takes its aggregate's value)."""
    ny, nz = x.shape[1], x.shape[2]
    ci = i // 2
    for j in range(ny):
        for k in range(nz):
            x[i, j, k] += weight * coarse[ci, j // 2, k // 2]


@njit(cache=True, parallel=True)
def _prolong_parallel(x, coarse, weight):
    for i in prange(x.shape[0]):
        _prolong_slab(i, x, coarse, weight)


@njit(cache=True)
def _prolong(x, coarse, weight):
    _prolong_parallel(x, coarse, weight)


@njit(cache=True)
def _copy(source, out):
    """out[...] = source for two (nx, ny, nz) arrays of one shape. (A loop: numba's
    slice assignment compiles a shape check whose error message alone took 13 s of the
    solver's compilation.)"""
    nx, ny, nz = source.shape
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                out[i, j, k] = source[i, j, k]


@njit(cache=True)
def v_cycle(r0, diag, ax, ay, az, xs, rs, bottom_inverse, y_periodic, sweeps, weight):
    """xs[0] = M r0: one V-cycle from a zero guess (`sweeps` red-black sweeps down,
    black-red up; the coarsest level solved exactly)."""
    levels = len(xs)
    _copy(r0, rs[0])
    for lev in range(levels - 1):
        x = xs[lev]
        x[:] = 0.0
        for _ in range(sweeps):
            # red then black; the colour a run-time int, not a literal: one compiled
            # smoother for both colours instead of two (6 s of compilation)
            for colour in range(2):
                _smooth(lev, colour, x, rs[lev], diag[lev], ax[lev], ay[lev], az[lev], y_periodic)
        _restrict(lev, x, rs[lev], diag[lev], ax[lev], ay[lev], az[lev], y_periodic, rs[lev + 1])
    # the coarsest level: x = A^-1 r
    bottom_r = rs[levels - 1].ravel()
    bottom_x = xs[levels - 1].ravel()
    m = bottom_r.shape[0]
    for a in range(m):
        acc = 0.0
        for b in range(m):
            acc += bottom_inverse[a, b] * bottom_r[b]
        bottom_x[a] = acc
    for lev in range(levels - 2, -1, -1):
        x = xs[lev]
        _prolong(x, xs[lev + 1], weight)
        for _ in range(sweeps):
            for black_first in range(2):  # black (1), then red (0)
                colour = 1 - black_first
                _smooth(lev, colour, x, rs[lev], diag[lev], ax[lev], ay[lev], az[lev], y_periodic)


# --- the solver --------------------------------------------------------------------------


@njit(cache=True, parallel=True)
def _copy_dot(source, out, r, partial):
    """out = source; returns r . out (slab partials in order)."""
    nx, ny, nz = source.shape
    for i in prange(nx):
        part = 0.0
        for j in range(ny):
            for k in range(nz):
                value = source[i, j, k]
                out[i, j, k] = value
                part += r[i, j, k] * value
        partial[i] = part
    return _in_order(partial)


@njit(cache=True)
def mgpcg_solve(
    b, s, diag, ax, ay, az, xs, rs, bottom_inverse, x_open_high, y_periodic, rtol,
    max_iterations, sweeps, weight,
):  # fmt: skip
    """Solve A s = b by CG preconditioned with one V-cycle [Tatebe 1993], warm-started
    from s (updated in place); the iteration of `pressure.pcg_solve` with the V-cycle in
    place of MIC(0). Stops when |r| <= rtol |b|. Returns (iterations, final |r| / |b|)."""
    nx = b.shape[0]
    partial = np.empty(nx)
    partial_rr = np.empty(nx)
    r = np.empty_like(b)
    bb, rr = _initial_residual(b, s, r, x_open_high, y_periodic, partial, partial_rr)
    norm_b = np.sqrt(bb)
    if norm_b == 0.0:
        s[:] = 0.0
        return 0, 0.0
    res = np.sqrt(rr) / norm_b
    if res <= rtol:
        return 0, res
    z = np.empty_like(b)
    d = np.zeros_like(b)
    q = np.zeros_like(b)
    rz = 0.0
    for it in range(1, max_iterations + 1):
        v_cycle(r, diag, ax, ay, az, xs, rs, bottom_inverse, y_periodic, sweeps, weight)
        rz_new = _copy_dot(xs[0], z, r, partial)
        beta = rz_new / rz if it > 1 else 0.0
        dq = _new_direction(z, beta, d, q, x_open_high, y_periodic, partial)
        alpha = rz_new / dq
        res = np.sqrt(_step_solution(s, r, d, q, alpha, partial)) / norm_b
        if res <= rtol:
            return it, res
        rz = rz_new
    return max_iterations, res
