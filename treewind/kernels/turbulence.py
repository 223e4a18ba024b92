"""Kernels of the tke budget [Selino 2011, §3.1; DESIGN §1 stages 4 and 6].

Strain. Both methods return, per particle, the off-diagonal strain sum
Q = sum_{i != j} S_ij^2 (1/s^2) of [3.4, 3.5], so that the production [3.3] is
P = 2 nu_t Q with nu_t = C_mu k^2 / eps:

- `strain_from_particles`, the thesis's method: velocities at six points x +- r e_a,
  each the distance-weighted (1 - d/r) mean of the particles within radius r of the
  point (found through a particle cell list), then central differences;
- `cell_strain` + `sample_cells`, the grid variant: S_ij by central differences of the
  cell-centred grid velocity over +- r cells, Q at the cell centres, interpolated
  trilinearly to the particles (one sample per particle).

Budget. `advance_k_eps` integrates [3.1, 3.2] over a step in closed form for the
production rate Q the particle sees during the step (frozen over the step). With
tau = k / eps, the two equations reduce to a Riccati equation for tau,

    d tau / dt = a - b tau^2,   a = C_eps2 - 1,   b = (C_eps1 - 1) C_mu (2 Q),

solved by tau = A tanh(c t + phi) (tau < A) or A coth(c t + phi) (tau > A), with
A = sqrt(a / b), c = sqrt(a b); and d ln k / dt = 2 C_mu Q tau - 1 / tau integrates to
logs of cosh and sinh. The step is exact for constant Q, so it is stable at any dt for
this stiff system (no explicit step could take the early-decay rates eps / k ~ 1/dt).
The budget's kernels take numpy's error model (`error_model="numpy"`): a division by
zero gives inf or nan where Python's would raise, so no zero test precedes each of the
step's dozen divisions (12% of the step, issue 34); the bits of every finite step are
the same.
With Q = 0 it is the closed-form decay [3.6-3.8]: tau grows as tau0 + a t and
k = k0 (1 + t / t0)^(-n), eps = eps0 (1 + t / t0)^(-(n + 1)), n = 1 / a,
t0 = n k0 / eps0; stepping it from the current values composes exactly (t0 moves
with the virtual origin), so no per-particle record of k0, eps0 is needed.
"""

import numpy as np
from numba import njit, prange

from treewind.kernels.transfer import _corner, corner_weights


@njit(cache=True, error_model="numpy")
def k_eps_step(k, eps, q, dt, c_mu, c1, c2, production_threshold):
    """One particle's (k, eps) after dt seconds at strain rate q = Q (1/s^2), before
    floors. Decay [3.6-3.8] where production is below `production_threshold` x eps.

    With production, tau = A tanh(c t + phi) (tau < A, tanh phi = r = tau / A) or
    A coth(c t + phi) (tau > A, tanh phi = s = A / tau). The addition theorems with
    T = tanh(c dt) and L = ln cosh(c dt) give the step without phi:

        tau < A:  tau1 = A (r + T) / (1 + r T),
                  ln cosh(c dt + phi) - ln cosh phi = L + ln(1 + r T),
                  ln sinh(c dt + phi) - ln sinh phi = L + ln(1 + T / r);
        tau > A:  tau1 = A (1 + s T) / (s + T), the cosh and sinh terms swapped;

    and ln(k1 / k) = [ln cosh]/(C_eps1 - 1) - [ln sinh]/a (tau < A), or
    [ln sinh]/(C_eps1 - 1) - [ln cosh]/a (tau > A): two exp and three log1p a step.
    """
    a = c2 - 1.0
    tau = k / eps
    production = 2.0 * c_mu * q * k * tau  # P = nu_t 2 Q, nu_t = C_mu k tau
    if production <= production_threshold * eps:
        tau1 = tau + a * dt
        k1 = k * (tau1 / tau) ** (-1.0 / a)
        return k1, k1 / tau1
    b = (c1 - 1.0) * c_mu * 2.0 * q
    return _riccati_step(k, tau, q, dt, a, b, np.sqrt(a / b), c_mu, c1)


@njit(cache=True, error_model="numpy")
def _riccati_step(k, tau, q, dt, a, b, big, c_mu, c1):
    """`k_eps_step` with production: (k, eps) after dt from k and tau = k / eps, with
    a = C_eps2 - 1, b = (C_eps1 - 1) C_mu 2 q and the fixed point big = A = sqrt(a / b)."""
    c = np.sqrt(a * b)
    ratio = tau / big
    if abs(ratio - 1.0) < 1e-12:
        k1 = k * np.exp((2.0 * c_mu * q * big - 1.0 / big) * dt)
        return k1, k1 / big
    x = c * dt
    decay = np.exp(-2.0 * x)
    t = (1.0 - decay) / (1.0 + decay)  # tanh(c dt)
    log_cosh = x + np.log1p(decay) - np.log(2.0)  # ln cosh(c dt)
    if ratio < 1.0:
        tau1 = big * (ratio + t) / (1.0 + ratio * t)
        cosh_part = log_cosh + np.log1p(ratio * t)
        sinh_part = log_cosh + np.log1p(t / ratio)
        log_growth = cosh_part / (c1 - 1.0) - sinh_part / a
    else:
        s = 1.0 / ratio
        tau1 = big * (1.0 + s * t) / (s + t)
        sinh_part = log_cosh + np.log1p(t / s)
        cosh_part = log_cosh + np.log1p(s * t)
        log_growth = sinh_part / (c1 - 1.0) - cosh_part / a
    k1 = k * np.exp(log_growth)
    return k1, k1 / tau1


@njit(cache=True, error_model="numpy", parallel=True)
def advance_k_eps(tke, q, dt, c_mu, c1, c2, k_floor, eps_floor, production_threshold):
    """Advance every particle's (k, eps) by dt: tke (n, 2) [k m^2/s^2, eps m^2/s^3] in
    place, q (n,) 1/s^2 the off-diagonal strain sum; k and eps kept above the floors."""
    for p in prange(tke.shape[0]):
        k = max(tke[p, 0], k_floor)
        eps = max(tke[p, 1], eps_floor)
        k1, eps1 = k_eps_step(k, eps, q[p], dt, c_mu, c1, c2, production_threshold)
        tke[p, 0] = max(k1, k_floor)
        tke[p, 1] = max(eps1, eps_floor)


@njit(cache=True, error_model="numpy")
def durbin_time_scale(strain_sq, c_mu):
    """T_b = 0.6 / (sqrt(6) C_mu |S|), s, |S| = sqrt(S_ij S_ij) from strain_sq = S_ij S_ij
    (1/s^2): Durbin's (1996) realizability bound on the turbulence time scale (inf
    without strain)."""
    if strain_sq <= 0.0:
        return np.inf
    return 0.6 / (np.sqrt(6.0) * c_mu * np.sqrt(strain_sq))


@njit(cache=True, error_model="numpy")
def _bounded_k_eps_step(k, eps, q, t_bound, dt, c_mu, c1, c2):
    """(k, eps) after dt with nu_t = C_mu k T_b (the bound acting, tau >= T_b): the
    production P = 2 C_mu T_b Q k = alpha k is linear in k, and tau = k / eps obeys
    d tau / dt = a - beta tau, a = C_eps2 - 1, beta = (C_eps1 - 1) alpha: tau =
    tau_inf + (tau0 - tau_inf) e^(-beta t), tau_inf = a / beta; with d ln k / dt = alpha
    - 1 / tau, ln(k1 / k0) = alpha t (1 - (C_eps1 - 1) / a) - ln(tau1 / tau0) / a.
    tau_inf / T_b = 1.57 S_ij S_ij / Q >= 1.57, so tau stays above T_b: the regime
    holds over the step. Without production (Q = 0) it is the free decay."""
    a = c2 - 1.0
    tau = k / eps
    alpha = 2.0 * c_mu * t_bound * q
    beta = (c1 - 1.0) * alpha
    if beta <= 0.0:
        tau1 = tau + a * dt
        k1 = k * (tau1 / tau) ** (-1.0 / a)
        return k1, k1 / tau1
    tau_inf = a / beta
    tau1 = tau_inf + (tau - tau_inf) * np.exp(-beta * dt)
    k1 = k * np.exp(alpha * dt * (1.0 - (c1 - 1.0) / a)) * (tau1 / tau) ** (-1.0 / a)
    return k1, k1 / tau1


@njit(cache=True, error_model="numpy")
def k_eps_step_bounded(k, eps, q, strain_sq, dt, c_mu, c1, c2, production_threshold):
    """`k_eps_step` with the production's nu_t bounded as the momentum's is: nu_t = C_mu
    k min(tau, T_b), T_b Durbin's (`durbin_time_scale` of the full strain strain_sq =
    S_ij S_ij, 1/s^2; the production's q = Q, the off-diagonal sum). Exact for frozen
    strains: the unbounded Riccati step while tau < T_b, up to the time t* at which tau
    reaches T_b (tau = A tanh(c t + phi): c t* = artanh(T_b / A) - artanh(tau0 / A),
    when the Riccati's fixed point A lies above T_b), then `_bounded_k_eps_step`. t* is
    computed only where the unbounded step's tau1 passes T_b (t* < dt)."""
    t_bound = durbin_time_scale(strain_sq, c_mu)
    tau = k / eps
    if tau >= t_bound:
        return _bounded_k_eps_step(k, eps, q, t_bound, dt, c_mu, c1, c2)
    production = 2.0 * c_mu * q * k * tau
    if production <= production_threshold * eps or not np.isfinite(t_bound):
        return k_eps_step(k, eps, q, dt, c_mu, c1, c2, production_threshold)
    a = c2 - 1.0
    b = (c1 - 1.0) * c_mu * 2.0 * q
    big = np.sqrt(a / b)
    k1, eps1 = _riccati_step(k, tau, q, dt, a, b, big, c_mu, c1)
    if big <= t_bound:  # the Riccati settles below the bound: it never acts
        return k1, eps1
    # tau < T_b < A rises monotonically towards A: it stays below the bound over the
    # step exactly when the unbounded step's tau1 does (85% of the demo's particles:
    # no artanh for them, issue 34)
    if k1 / eps1 <= t_bound:
        return k1, eps1
    crossing = (np.arctanh(t_bound / big) - np.arctanh(tau / big)) / np.sqrt(a * b)
    if crossing >= dt:  # the two tests disagree only within rounding
        return k1, eps1
    k1, eps1 = _riccati_step(k, tau, q, crossing, a, b, big, c_mu, c1)
    return _bounded_k_eps_step(k1, eps1, q, t_bound, dt - crossing, c_mu, c1, c2)


@njit(cache=True, error_model="numpy", parallel=True)
def advance_k_eps_bounded(
    tke, q, strain_sq, dt, c_mu, c1, c2, k_floor, eps_floor, production_threshold
):
    """`advance_k_eps` with Durbin's bound in the production (`k_eps_step_bounded`):
    strain_sq (n,) 1/s^2 the full S_ij S_ij at each particle."""
    for p in prange(tke.shape[0]):
        k = max(tke[p, 0], k_floor)
        eps = max(tke[p, 1], eps_floor)
        k1, eps1 = k_eps_step_bounded(
            k, eps, q[p], strain_sq[p], dt, c_mu, c1, c2, production_threshold
        )
        tke[p, 0] = max(k1, k_floor)
        tke[p, 1] = max(eps1, eps_floor)


# --- strain on the grid -----------------------------------------------------------------


@njit(cache=True, parallel=True)
def cell_strain(u, v, w, r, y_periodic, h, z0, out):
    """Q = sum_{i != j} S_ij^2 (1/s^2) at the cell centres, (nx, ny, nz) written to out.

    The cell-centred velocity (face means) is differenced over +- r cells (r >= 1,
    int), one-sided where the stencil leaves the box (wrapping in y when periodic).
    z0 > 0 (m, a rough ground's roughness length): the vertical derivatives of u and v
    treat them as linear in ln z (z above the ground), du/dz = (u_a - u_b) / (z
    ln(z_a / z_b)): exact in a log layer, where the central difference over the first
    cells overestimates the shear (by 21% at 1.5 cells up, which the budget's
    production squares); it tends to the central difference a few cells up.
    """
    nx, ny, nz = out.shape
    for i in prange(nx):
        i0, i1 = max(i - r, 0), min(i + r, nx - 1)
        for j in range(ny):
            if y_periodic:
                j0, j1 = (j - r) % ny, (j + r) % ny
                dyj = 2.0 * r
            else:
                j0, j1 = max(j - r, 0), min(j + r, ny - 1)
                dyj = float(j1 - j0)
            for k in range(nz):
                k0, k1 = max(k - r, 0), min(k + r, nz - 1)
                dxi = float(i1 - i0)
                dzk = float(k1 - k0)
                # d/dy and d/dz of the cell-centred u, d/dx and d/dz of v, d/dx, d/dy of w
                du_dy = 0.5 * (u[i, j1, k] + u[i + 1, j1, k] - u[i, j0, k] - u[i + 1, j0, k])
                du_dz = 0.5 * (u[i, j, k1] + u[i + 1, j, k1] - u[i, j, k0] - u[i + 1, j, k0])
                dv_dx = 0.5 * (v[i1, j, k] + v[i1, j + 1, k] - v[i0, j, k] - v[i0, j + 1, k])
                dv_dz = 0.5 * (v[i, j, k1] + v[i, j + 1, k1] - v[i, j, k0] - v[i, j + 1, k0])
                dw_dx = 0.5 * (w[i1, j, k] + w[i1, j, k + 1] - w[i0, j, k] - w[i0, j, k + 1])
                dw_dy = 0.5 * (w[i, j1, k] + w[i, j1, k + 1] - w[i, j0, k] - w[i, j0, k + 1])
                du_dy = du_dy / (dyj * h) if dyj > 0 else 0.0
                dw_dy = dw_dy / (dyj * h) if dyj > 0 else 0.0
                if dzk > 0 and z0 > 0.0:
                    span = (k + 0.5) * h * np.log((k1 + 0.5) / (k0 + 0.5))
                    du_dz = du_dz / span
                    dv_dz = dv_dz / span
                else:
                    du_dz = du_dz / (dzk * h) if dzk > 0 else 0.0
                    dv_dz = dv_dz / (dzk * h) if dzk > 0 else 0.0
                dv_dx = dv_dx / (dxi * h) if dxi > 0 else 0.0
                dw_dx = dw_dx / (dxi * h) if dxi > 0 else 0.0
                s_xy = 0.5 * (du_dy + dv_dx)
                s_xz = 0.5 * (du_dz + dw_dx)
                s_yz = 0.5 * (dv_dz + dw_dy)
                out[i, j, k] = 2.0 * (s_xy * s_xy + s_xz * s_xz + s_yz * s_yz)


@njit(cache=True, parallel=True)
def normal_strain_squared(u, v, w, h, q_shear, out):
    """S2 = 2 S_ij S_ij (1/s^2) at the cell centres, out (nx, ny, nz): the normal
    strains S_xx = du/dx (exact on the MAC cell: (u[i+1] - u[i]) / h, and likewise v,
    w) plus q_shear (nx, ny, nz), the off-diagonal sum Q = sum_{i != j} S_ij^2 of
    `kernels.turbulence.cell_strain`: S2 = 2 (S_xx^2 + S_yy^2 + S_zz^2) + 2 Q."""
    nx, ny, nz = out.shape
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                sxx = (u[i + 1, j, k] - u[i, j, k]) / h
                syy = (v[i, j + 1, k] - v[i, j, k]) / h
                szz = (w[i, j, k + 1] - w[i, j, k]) / h
                out[i, j, k] = 2.0 * (sxx * sxx + syy * syy + szz * szz) + 2.0 * q_shear[i, j, k]


@njit(cache=True, inline="always")
def _cell_stencil(gx, gy, gz, nx, ny, nz, y_periodic):
    """`transfer._stencil` of a cell-centred grid (nx, ny, nz) (offset 1/2 on every
    axis) at a point in cell units: i, j, j1, k, fx, fy, fz."""
    i, fx = _corner(gx, 0.5, nx, False)
    k, fz = _corner(gz, 0.5, nz, False)
    if y_periodic:
        j, fy = _corner(gy, 0.5, ny, True)
        j1 = (j + 1) % ny
    else:
        j, fy = _corner(gy, 0.5, ny, False)
        j1 = j + 1
    return i, j, j1, k, fx, fy, fz


@njit(cache=True, inline="always")
def _particle_cell_stencil(position, p, origin, h, nx, ny, nz, y_periodic):
    """`_cell_stencil` of particle p of position (n, 3) m."""
    gx = (position[p, 0] - origin[0]) / h
    gy = (position[p, 1] - origin[1]) / h
    gz = (position[p, 2] - origin[2]) / h
    return _cell_stencil(gx, gy, gz, nx, ny, nz, y_periodic)


@njit(cache=True, inline="always")
def _trilinear_cells(field, i, j, j1, k, fx, fy, fz):
    """A cell-centred field (nx, ny, nz) at the stencil of `_cell_stencil`: x first,
    then y, then z (`sample_face`'s order of the products)."""
    c00 = field[i, j, k] * (1 - fx) + field[i + 1, j, k] * fx
    c10 = field[i, j1, k] * (1 - fx) + field[i + 1, j1, k] * fx
    c01 = field[i, j, k + 1] * (1 - fx) + field[i + 1, j, k + 1] * fx
    c11 = field[i, j1, k + 1] * (1 - fx) + field[i + 1, j1, k + 1] * fx
    return (c00 * (1 - fy) + c10 * fy) * (1 - fz) + (c01 * (1 - fy) + c11 * fy) * fz


@njit(cache=True, parallel=True)
def sample_cells(field, position, origin, h, y_periodic, out):
    """Trilinear sample of a cell-centred field (nx, ny, nz) at each particle, (n,);
    constant beyond the outer cell centres, wrapped in y when periodic (`sample_face`'s
    arithmetic, its stencil specialised to the cell centres)."""
    nx, ny, nz = field.shape
    for p in prange(position.shape[0]):
        i, j, j1, k, fx, fy, fz = _particle_cell_stencil(
            position, p, origin, h, nx, ny, nz, y_periodic
        )
        out[p] = _trilinear_cells(field, i, j, j1, k, fx, fy, fz)


@njit(cache=True, error_model="numpy", inline="always")
def _budget_one(
    tke, p, q_cells, strain_sq_cells, position, origin, h, y_periodic, dt, c_mu, c1, c2,
    k_floor, eps_floor, production_threshold,
):  # fmt: skip
    """Particle p's q and strain_sq sampled from their cells, then its bounded k-epsilon
    step over dt, floored (`advance_k_eps_bounded_sampled`)."""
    nx, ny, nz = q_cells.shape
    i, j, j1, k, fx, fy, fz = _particle_cell_stencil(position, p, origin, h, nx, ny, nz, y_periodic)
    q = _trilinear_cells(q_cells, i, j, j1, k, fx, fy, fz)
    strain_sq = _trilinear_cells(strain_sq_cells, i, j, j1, k, fx, fy, fz)
    k0 = max(tke[p, 0], k_floor)
    eps0 = max(tke[p, 1], eps_floor)
    k1, eps1 = k_eps_step_bounded(k0, eps0, q, strain_sq, dt, c_mu, c1, c2, production_threshold)
    tke[p, 0] = max(k1, k_floor)
    tke[p, 1] = max(eps1, eps_floor)


@njit(cache=True, error_model="numpy", parallel=True)
def advance_k_eps_bounded_sampled(
    tke, q_cells, strain_sq_cells, position, origin, h, y_periodic, dt, c_mu, c1, c2,
    k_floor, eps_floor, production_threshold,
):  # fmt: skip
    """`advance_k_eps_bounded` with each particle's q and strain_sq sampled from the
    cell-centred fields q_cells, strain_sq_cells (nx, ny, nz) 1/s^2 in the same pass
    (`sample_cells` of both, the stencil found once): the same bits as the three
    kernels in turn, without the two (n,) arrays between them (issue 34)."""
    for p in prange(tke.shape[0]):
        _budget_one(
            tke, p, q_cells, strain_sq_cells, position, origin, h, y_periodic, dt, c_mu, c1,
            c2, k_floor, eps_floor, production_threshold,
        )  # fmt: skip


@njit(cache=True, parallel=True)
def sample_cell_pairs(field, position, origin, h, y_periodic, out):
    """`sample_cells` of a cell-centred pair of fields (nx, ny, nz, 2) (k and eps) at
    each point, out (n, 2), the weights computed once (`sample_face_pair`'s
    arithmetic)."""
    nx, ny, nz = field.shape[0], field.shape[1], field.shape[2]
    for p in prange(position.shape[0]):
        gx = (position[p, 0] - origin[0]) / h
        gy = (position[p, 1] - origin[1]) / h
        gz = (position[p, 2] - origin[2]) / h
        i, j, j1, k, fx, fy, fz = _cell_stencil(gx, gy, gz, nx, ny, nz, y_periodic)
        w000, w100, w010, w110, w001, w101, w011, w111 = corner_weights(fx, fy, fz)
        for c in range(2):
            out[p, c] = (
                w000 * field[i, j, k, c]
                + w100 * field[i + 1, j, k, c]
                + w010 * field[i, j1, k, c]
                + w110 * field[i + 1, j1, k, c]
                + w001 * field[i, j, k + 1, c]
                + w101 * field[i + 1, j, k + 1, c]
                + w011 * field[i, j1, k + 1, c]
                + w111 * field[i + 1, j1, k + 1, c]
            )


# --- strain from the particles (the thesis's method) ------------------------------------


@njit(cache=True)
def particle_cells(position, origin, h, nx, ny, nz, cell_start, order):
    """Particle cell list by counting sort: the particles of cell c are
    order[cell_start[c]:cell_start[c + 1]]; cell_start (nx ny nz + 1,) int64, order
    (n,) int64. Particles outside the box are left out."""
    ncell = nx * ny * nz
    cell_start[:] = 0
    n = position.shape[0]
    cell = np.empty(n, dtype=np.int64)
    for p in range(n):
        i = int(np.floor((position[p, 0] - origin[0]) / h))
        j = int(np.floor((position[p, 1] - origin[1]) / h))
        k = int(np.floor((position[p, 2] - origin[2]) / h))
        if 0 <= i < nx and 0 <= j < ny and 0 <= k < nz:
            c = (i * ny + j) * nz + k
            cell[p] = c
            cell_start[c + 1] += 1
        else:
            cell[p] = -1
    for c in range(ncell):
        cell_start[c + 1] += cell_start[c]
    fill = cell_start[:-1].copy()
    for p in range(n):
        c = cell[p]
        if c >= 0:
            order[fill[c]] = p
            fill[c] += 1
    return cell_start[ncell]


@njit(cache=True)
def _sphere_mean(x, y, z, radius, position, velocity, cell_start, order, origin, h, dims, wrap):
    """Distance-weighted (1 - d/radius) mean velocity of the particles within `radius`
    of (x, y, z); returns (ux, uy, uz, total weight). wrap: the box width in y when
    periodic (0: no wrap)."""
    nx, ny, nz = dims
    r2 = radius * radius
    sx = sy = sz = sw = 0.0
    i0 = int(np.floor((x - radius - origin[0]) / h))
    i1 = int(np.floor((x + radius - origin[0]) / h))
    j0 = int(np.floor((y - radius - origin[1]) / h))
    j1 = int(np.floor((y + radius - origin[1]) / h))
    k0 = int(np.floor((z - radius - origin[2]) / h))
    k1 = int(np.floor((z + radius - origin[2]) / h))
    for i in range(max(i0, 0), min(i1, nx - 1) + 1):
        for jj in range(j0, j1 + 1):
            shift = 0.0
            j = jj
            if wrap > 0.0:
                if j < 0:
                    j += ny
                    shift = -wrap
                elif j >= ny:
                    j -= ny
                    shift = wrap
            elif j < 0 or j >= ny:
                continue
            for k in range(max(k0, 0), min(k1, nz - 1) + 1):
                c = (i * ny + j) * nz + k
                for q in range(cell_start[c], cell_start[c + 1]):
                    p = order[q]
                    dx = position[p, 0] - x
                    dy = position[p, 1] + shift - y
                    dz = position[p, 2] - z
                    d2 = dx * dx + dy * dy + dz * dz
                    if d2 < r2:
                        wgt = 1.0 - np.sqrt(d2) / radius
                        sx += wgt * velocity[p, 0]
                        sy += wgt * velocity[p, 1]
                        sz += wgt * velocity[p, 2]
                        sw += wgt
    if sw > 0.0:
        return sx / sw, sy / sw, sz / sw, sw
    return 0.0, 0.0, 0.0, 0.0


@njit(cache=True, parallel=True)
def strain_from_particles(
    position, velocity, cell_start, order, origin, h, nx, ny, nz, radius, wrap, out
):
    """Q = sum_{i != j} S_ij^2 (1/s^2) per particle, (n,) written to out, from the
    six-point sampling of [Selino 2011, §3.1.1, Fig. 3.6]: velocities at x +- r e_a,
    each the distance-weighted mean of the particles within r; central differences,
    one-sided (against the particle's own neighbourhood mean) where a point has no
    particle (outside the box)."""
    dims = (nx, ny, nz)
    for p in prange(position.shape[0]):
        x, y, z = position[p, 0], position[p, 1], position[p, 2]
        cx, cy, cz, cw = _sphere_mean(
            x, y, z, radius, position, velocity, cell_start, order, origin, h, dims, wrap
        )
        grad = np.zeros((3, 3))  # grad[i, a] = dU_i / dx_a
        for a in range(3):
            ox = radius if a == 0 else 0.0
            oy = radius if a == 1 else 0.0
            oz = radius if a == 2 else 0.0
            px, py, pz, pw = _sphere_mean(
                x + ox,
                y + oy,
                z + oz,
                radius,
                position,
                velocity,
                cell_start,
                order,
                origin,
                h,
                dims,
                wrap,
            )
            mx, my, mz, mw = _sphere_mean(
                x - ox,
                y - oy,
                z - oz,
                radius,
                position,
                velocity,
                cell_start,
                order,
                origin,
                h,
                dims,
                wrap,
            )
            if pw > 0.0 and mw > 0.0:
                span = 2.0 * radius
            elif pw > 0.0 and cw > 0.0:
                mx, my, mz, span = cx, cy, cz, radius
            elif mw > 0.0 and cw > 0.0:
                px, py, pz, span = cx, cy, cz, radius
            else:
                continue
            grad[0, a] = (px - mx) / span
            grad[1, a] = (py - my) / span
            grad[2, a] = (pz - mz) / span
        s_xy = 0.5 * (grad[0, 1] + grad[1, 0])
        s_xz = 0.5 * (grad[0, 2] + grad[2, 0])
        s_yz = 0.5 * (grad[1, 2] + grad[2, 1])
        out[p] = 2.0 * (s_xy * s_xy + s_xz * s_xz + s_yz * s_yz)


# --- arboreal tke (per segment) ---------------------------------------------------------


@njit(cache=True)
def advance_arboreal(k_arb, eps_arb, k_sampled, eps_sampled, dt, n_arb, k_floor, eps_floor):
    """Arboreal tke of each segment over dt [Selino 2011, §3.1.2, Fig. 3.4], in place.

    k_arb, eps_arb (m,): the tke held by each segment and its dissipation rate;
    k_sampled, eps_sampled (m,): the aeolian values sampled at the segment's drag
    points this step (the cells' particle means). k_arb first decays by [3.6] with exponent n_arb
    from its current values (t0 = n_arb k / eps, stepped exactly as in `k_eps_step`);
    where the sample is larger, the segment takes it (k and eps). Afterwards k_arb is
    max(k_aeolian, k_arb), the tke that drives the segment.
    """
    for s in range(k_arb.shape[0]):
        k, eps = max(k_arb[s], k_floor), max(eps_arb[s], eps_floor)
        growth = 1.0 + dt * eps / (n_arb * k)  # 1 + dt / t0
        k_arb[s] = max(k * growth ** (-n_arb), k_floor)
        eps_arb[s] = max(eps * growth ** (-(n_arb + 1.0)), eps_floor)
        if k_sampled[s] > k_arb[s]:
            k_arb[s] = k_sampled[s]
            eps_arb[s] = max(eps_sampled[s], eps_floor)


# --- per-cell means of the particles' tke -------------------------------------------------


@njit(cache=True)
def cell_mean_tke(position, tke, origin, h, k_floor, eps_floor, out):
    """Mean k and eps of the particles in each cell, out (nx, ny, nz, 2); the floors in
    a cell without particles. Particles outside the box count in the nearest cell. One
    serial pass (sums in particle order: the same bits at any thread count)."""
    nx, ny, nz = out.shape[0], out.shape[1], out.shape[2]
    count = np.zeros((nx, ny, nz))
    out[:] = 0.0
    for p in range(position.shape[0]):
        i = min(max(int(np.floor((position[p, 0] - origin[0]) / h)), 0), nx - 1)
        j = min(max(int(np.floor((position[p, 1] - origin[1]) / h)), 0), ny - 1)
        k = min(max(int(np.floor((position[p, 2] - origin[2]) / h)), 0), nz - 1)
        out[i, j, k, 0] += tke[p, 0]
        out[i, j, k, 1] += tke[p, 1]
        count[i, j, k] += 1.0
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                c = count[i, j, k]
                if c > 0.0:
                    out[i, j, k, 0] /= c
                    out[i, j, k, 1] /= c
                else:
                    out[i, j, k, 0] = k_floor
                    out[i, j, k, 1] = eps_floor


@njit(cache=True, inline="always")
def empty_plane(out, i):
    """x slab i of the cells' sums out (nx, ny, nz, 2), zeroed, and its counts (ny, nz)."""
    plane = out[i]
    plane[:] = 0.0
    return plane, np.zeros((out.shape[1], out.shape[2]))


@njit(cache=True, inline="always")
def add_to_plane(plane, count, position, tke, p, origin, h, ny, nz):
    """Particle p's k and eps into its cell (j, k) of one x slab's plane (ny, nz, 2),
    count (ny, nz) its particles."""
    j = min(max(int(np.floor((position[p, 1] - origin[1]) / h)), 0), ny - 1)
    k = min(max(int(np.floor((position[p, 2] - origin[2]) / h)), 0), nz - 1)
    plane[j, k, 0] += tke[p, 0]
    plane[j, k, 1] += tke[p, 1]
    count[j, k] += 1.0


@njit(cache=True, inline="always")
def plane_means(plane, count, k_floor, eps_floor):
    """A slab's sums (ny, nz, 2) into means, in place; the floors where it is empty."""
    for j in range(plane.shape[0]):
        for k in range(plane.shape[1]):
            c = count[j, k]
            if c > 0.0:
                plane[j, k, 0] /= c
                plane[j, k, 1] /= c
            else:
                plane[j, k, 0] = k_floor
                plane[j, k, 1] = eps_floor


@njit(cache=True, parallel=True)
def cell_mean_tke_sorted(position, tke, slab_start, origin, h, k_floor, eps_floor, out):
    """`cell_mean_tke` of particles in the sorted layout, in parallel over the x slabs:
    the rows slab_start[i]:slab_start[i + 1] are the particles with cell index i along
    x (the same floor of the unmodified x both kernels take), so each slab fills only
    out[i] and sums its cells in row order: the serial kernel's bits at any thread
    count. out (nx, ny, nz, 2)."""
    ny, nz = out.shape[1], out.shape[2]
    for i in prange(out.shape[0]):
        plane, count = empty_plane(out, i)
        for p in range(slab_start[i], slab_start[i + 1]):
            add_to_plane(plane, count, position, tke, p, origin, h, ny, nz)
        plane_means(plane, count, k_floor, eps_floor)


@njit(cache=True, error_model="numpy", parallel=True)
def advance_k_eps_bounded_slabs(
    tke, q_cells, strain_sq_cells, position, slab_start, origin, h, y_periodic, dt, c_mu,
    c1, c2, k_floor, eps_floor, production_threshold, out,
):  # fmt: skip
    """`advance_k_eps_bounded_sampled` of particles in the sorted layout, in parallel
    over the x slabs (`cell_mean_tke_sorted`'s), and the cells' mean k and eps after
    the step in the same pass, out (nx, ny, nz, 2): the bits of the two kernels in
    turn, at any thread count (issue 34: one pass over the particles fewer)."""
    ny, nz = out.shape[1], out.shape[2]
    for i in prange(out.shape[0]):
        plane, count = empty_plane(out, i)
        for p in range(slab_start[i], slab_start[i + 1]):
            _budget_one(
                tke, p, q_cells, strain_sq_cells, position, origin, h, y_periodic, dt, c_mu,
                c1, c2, k_floor, eps_floor, production_threshold,
            )  # fmt: skip
            add_to_plane(plane, count, position, tke, p, origin, h, ny, nz)
        plane_means(plane, count, k_floor, eps_floor)
