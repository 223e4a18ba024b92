"""Pressure projection on the MAC grid [Bridson 2015, ch. 5]: the 7-point Poisson
problem solved by conjugate gradients preconditioned with modified incomplete Cholesky,
MIC(0) [Bridson 2015, §5.4].

Unknowns s = dt p / (rho h) per cell, so that the projection is the face update
u_face -= s_right - s_left. Face kinds along each axis decide the matrix:

- an *updated* face between two cells couples them (-1 off the diagonal, +1 on both
  diagonals);
- an *open* boundary face (the outflow, p = 0 outside) adds +1 to the diagonal of its
  cell: the Dirichlet condition that makes the matrix positive definite;
- a *fixed* face (inflow, ground, sky, slip sides) is not updated and adds nothing.

Periodic sides couple the first and last cells of their axis. The preconditioner drops
that wrap-around coupling (an incomplete factorisation may drop entries; it stays
symmetric positive definite, so PCG still converges).

Arrays are (nx, ny, nz) float64 over cells unless said otherwise.
"""

import numpy as np
from numba import njit, prange


@njit(cache=True, parallel=True)
def divergence(u, v, w, out):
    """Net outflow of each cell in m/s: (u[i+1] - u[i]) + (v[j+1] - v[j]) + (w[k+1] - w[k]).

    u (nx+1, ny, nz), v (nx, ny+1, nz), w (nx, ny, nz+1) face velocities, m/s. (Divide by
    h for the divergence in 1/s.)
    """
    nx, ny, nz = out.shape
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                out[i, j, k] = (
                    u[i + 1, j, k]
                    - u[i, j, k]
                    + v[i, j + 1, k]
                    - v[i, j, k]
                    + w[i, j, k + 1]
                    - w[i, j, k]
                )


@njit(cache=True, parallel=True)
def apply_laplacian(s, x_open_high, y_periodic, out):
    """out = A s for the matrix of the module docstring, for the wind box: x faces
    updated inside, x = 0 fixed (inflow), x = L open when `x_open_high`; y faces updated
    inside and periodic or fixed at the sides; z faces updated inside, fixed at ground
    and sky."""
    nx, ny, nz = s.shape
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                c = s[i, j, k]
                acc = 0.0
                if i > 0:
                    acc += c - s[i - 1, j, k]
                if i < nx - 1:
                    acc += c - s[i + 1, j, k]
                elif x_open_high:
                    acc += c
                if j > 0:
                    acc += c - s[i, j - 1, k]
                elif y_periodic:
                    acc += c - s[i, ny - 1, k]
                if j < ny - 1:
                    acc += c - s[i, j + 1, k]
                elif y_periodic:
                    acc += c - s[i, 0, k]
                if k > 0:
                    acc += c - s[i, j, k - 1]
                if k < nz - 1:
                    acc += c - s[i, j, k + 1]
                out[i, j, k] = acc


@njit(cache=True)
def mic0_factor(nx, ny, nz, x_open_high, y_periodic, tau, precon):
    """The MIC(0) factor of `apply_laplacian`'s matrix (wrap couplings dropped).

    precon (nx, ny, nz): 1 / sqrt(e) of the modified incomplete Cholesky diagonal
    [Bridson 2015, fig. 5.7]; tau the modification weight (0.97), with the safety
    threshold 0.25 of the book.
    """
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                diag = 0.0
                if i > 0:
                    diag += 1.0
                if i < nx - 1 or x_open_high:
                    diag += 1.0
                if j > 0 or y_periodic:
                    diag += 1.0
                if j < ny - 1 or y_periodic:
                    diag += 1.0
                if k > 0:
                    diag += 1.0
                if k < nz - 1:
                    diag += 1.0
                e = diag
                # off-diagonals to the lower neighbours are -1 (wraps dropped)
                if i > 0:
                    pi = precon[i - 1, j, k]
                    aj = -1.0 if j < ny - 1 else 0.0
                    ak = -1.0 if k < nz - 1 else 0.0
                    e -= (pi) ** 2 + tau * (-1.0 * (aj + ak)) * pi * pi
                if j > 0:
                    pj = precon[i, j - 1, k]
                    ai = -1.0 if i < nx - 1 else 0.0
                    ak = -1.0 if k < nz - 1 else 0.0
                    e -= (pj) ** 2 + tau * (-1.0 * (ai + ak)) * pj * pj
                if k > 0:
                    pk = precon[i, j, k - 1]
                    ai = -1.0 if i < nx - 1 else 0.0
                    aj = -1.0 if j < ny - 1 else 0.0
                    e -= (pk) ** 2 + tau * (-1.0 * (ai + aj)) * pk * pk
                if e < 0.25 * diag:
                    e = diag
                precon[i, j, k] = 1.0 / np.sqrt(e)


@njit(cache=True)
def mic0_apply(r, precon, out):
    """out = (L L^T)^-1 r for the MIC(0) factor: forward then backward substitution
    [Bridson 2015, fig. 5.8]. The factor's off-diagonals are the matrix's (-1) times
    precon of the lower cell."""
    nx, ny, nz = r.shape
    q = out
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                t = r[i, j, k]
                if i > 0:
                    t += precon[i - 1, j, k] * q[i - 1, j, k]
                if j > 0:
                    t += precon[i, j - 1, k] * q[i, j - 1, k]
                if k > 0:
                    t += precon[i, j, k - 1] * q[i, j, k - 1]
                q[i, j, k] = t * precon[i, j, k]
    for i in range(nx - 1, -1, -1):
        for j in range(ny - 1, -1, -1):
            for k in range(nz - 1, -1, -1):
                t = q[i, j, k]
                if i < nx - 1:
                    t += precon[i, j, k] * q[i + 1, j, k]
                if j < ny - 1:
                    t += precon[i, j, k] * q[i, j + 1, k]
                if k < nz - 1:
                    t += precon[i, j, k] * q[i, j, k + 1]
                q[i, j, k] = t * precon[i, j, k]


@njit(cache=True, parallel=True)
def _dot(a, b):
    """Sum of a * b over the grid (parallel reduction, no temporary)."""
    nx = a.shape[0]
    total = 0.0
    for i in prange(nx):
        total += np.sum(a[i] * b[i])
    return total


@njit(cache=True, parallel=True)
def _step_solution(s, r, d, q, alpha):
    """s += alpha d, r -= alpha q; returns |r|^2 (one pass)."""
    nx, ny, nz = s.shape
    total = 0.0
    for i in prange(nx):
        part = 0.0
        for j in range(ny):
            for k in range(nz):
                s[i, j, k] += alpha * d[i, j, k]
                rr = r[i, j, k] - alpha * q[i, j, k]
                r[i, j, k] = rr
                part += rr * rr
        total += part
    return total


@njit(cache=True, parallel=True)
def _update_direction(d, z, beta):
    """d = z + beta d in place."""
    nx, ny, nz = d.shape
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                d[i, j, k] = z[i, j, k] + beta * d[i, j, k]


@njit(cache=True)
def pcg_solve(b, s, precon, x_open_high, y_periodic, rtol, max_iterations):
    """Solve A s = b by MIC(0)-preconditioned CG, warm-started from s (updated in
    place). Stops when |r| <= rtol |b|. Returns (iterations, final relative residual)."""
    r = np.empty_like(b)
    apply_laplacian(s, x_open_high, y_periodic, r)
    r = b - r
    norm_b = np.sqrt(_dot(b, b))
    if norm_b == 0.0:
        s[:] = 0.0
        return 0, 0.0
    res = np.sqrt(_dot(r, r)) / norm_b
    if res <= rtol:
        return 0, res
    z = np.empty_like(b)
    mic0_apply(r, precon, z)
    d = z.copy()
    rz = _dot(r, z)
    q = np.empty_like(b)
    for it in range(1, max_iterations + 1):
        apply_laplacian(d, x_open_high, y_periodic, q)
        alpha = rz / _dot(d, q)
        res = np.sqrt(_step_solution(s, r, d, q, alpha)) / norm_b
        if res <= rtol:
            return it, res
        mic0_apply(r, precon, z)
        rz_new = _dot(r, z)
        _update_direction(d, z, rz_new / rz)
        rz = rz_new
    return max_iterations, res


@njit(cache=True, parallel=True)
def subtract_gradient(s, u, v, w, x_open_high, y_periodic):
    """The projection's face update u_face -= s_high - s_low on every updated face (the
    open outflow face sees s = 0 outside; fixed faces are left alone)."""
    nx, ny, nz = s.shape
    for i in prange(1, nx + 1):
        for j in range(ny):
            for k in range(nz):
                if i < nx:
                    u[i, j, k] -= s[i, j, k] - s[i - 1, j, k]
                elif x_open_high:
                    u[i, j, k] -= 0.0 - s[i - 1, j, k]
    for i in prange(nx):
        for j in range(1, ny):
            for k in range(nz):
                v[i, j, k] -= s[i, j, k] - s[i, j - 1, k]
        if y_periodic:
            for k in range(nz):
                delta = s[i, 0, k] - s[i, ny - 1, k]
                v[i, 0, k] -= delta
                v[i, ny, k] = v[i, 0, k]
        for j in range(ny):
            for k in range(1, nz):
                w[i, j, k] -= s[i, j, k] - s[i, j, k - 1]
