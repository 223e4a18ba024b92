"""Kernels of the sub-grid closure: k-epsilon acting on the resolved flow [issue 19;
`treewind.physics.closure`].

- `eddy_viscosity`: nu_t = C_mu k^2 / eps at the cell centres, bounded by Durbin's
  (1996) realizability time scale.
- `cell_diffusion`: one explicit step of d f / dt = div(D grad f) for a cell-centred
  field (the cells' mean k or eps).
- `diffuse_faces`: the explicit substeps of the same on a face grid (the momentum's
  diffusion; `face_laplacian_into` its operator).
- `scale_particle_tke`: each particle's k and eps multiplied by its cell's ratio (the
  transport on the grid handed back to the particles, which carry k and eps).
- `canopy_tke_sources`: the wake production and the cascade shortcut of the branches'
  drag [Sanz 2003], implicit over the step, per particle from its cell's rates.
- `limit_length_scale`: eps raised where the turbulence length outgrows its bound.
- `close_particle_tke`: the last three in turn, in one pass over the particles.

Cell fields (nx, ny, nz); particles' tke (n, 2) [k m^2/s^2, eps m^2/s^3].
"""

import numpy as np
from numba import njit, prange

from treewind.kernels.turbulence import add_to_plane, empty_plane, plane_means


@njit(cache=True, parallel=True)
def eddy_viscosity(k, eps, q, c_mu, out):
    """nu_t = C_mu k T at the cell centres, out (nx, ny, nz) m^2/s.

    k, eps (nx, ny, nz): the cells' mean k (m^2/s^2) and eps (m^2/s^3); q (nx, ny, nz)
    1/s^2 the full S_ij S_ij (`physics.closure.full_strain_sq`), so S = sqrt(q) is
    Durbin's |S|. T = min(k / eps, 0.6 / (sqrt(6)
    C_mu S)): Durbin's (1996) bound on the turbulence time scale, which keeps the
    modelled normal stresses 2k/3 - 2 nu_t S_ii from turning negative in a strong
    strain (a stagnation point, a tree's leading edge), where the plain k^2/eps would
    overshoot. In an equilibrium shear layer S k / eps = 1 / sqrt(2 C_mu) = 2.36, below
    the bound's 2.72: it does not act there.
    """
    nx, ny, nz = out.shape
    bound = 0.6 / (np.sqrt(6.0) * c_mu)
    for i in prange(nx):
        for j in range(ny):
            for kk in range(nz):
                tau = k[i, j, kk] / eps[i, j, kk]
                s = np.sqrt(q[i, j, kk])
                if s * tau > bound:
                    tau = bound / s
                out[i, j, kk] = c_mu * k[i, j, kk] * tau


@njit(cache=True, parallel=True)
def cell_diffusion(f, diffusivity, y_periodic, top_ratio, scale, out):
    """out = scale * div(D grad f) for a cell-centred field f (nx, ny, nz), D the
    diffusivity at the cell centres (m^2/s; the mean of two cells at their face),
    scale = dt / h^2. No flux through the inflow, outflow, ground and slip walls; at the
    sky the ghost value above the top cell is top_ratio x its value (1: no flux; the log
    layer's eps ~ 1/z: z / (z + h)). Stable for scale * max(D) <= 1/6."""
    nx, ny, nz = f.shape
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                here = f[i, j, k]
                dh = diffusivity[i, j, k]
                total = 0.0
                if i > 0:
                    total += 0.5 * (dh + diffusivity[i - 1, j, k]) * (f[i - 1, j, k] - here)
                if i < nx - 1:
                    total += 0.5 * (dh + diffusivity[i + 1, j, k]) * (f[i + 1, j, k] - here)
                if y_periodic or j > 0:
                    jm = (j - 1) % ny
                    total += 0.5 * (dh + diffusivity[i, jm, k]) * (f[i, jm, k] - here)
                if y_periodic or j < ny - 1:
                    jp = (j + 1) % ny
                    total += 0.5 * (dh + diffusivity[i, jp, k]) * (f[i, jp, k] - here)
                if k > 0:
                    total += 0.5 * (dh + diffusivity[i, j, k - 1]) * (f[i, j, k - 1] - here)
                if k < nz - 1:
                    total += 0.5 * (dh + diffusivity[i, j, k + 1]) * (f[i, j, k + 1] - here)
                else:
                    total += dh * (top_ratio - 1.0) * here
                out[i, j, k] = scale * total


@njit(cache=True, inline="always")
def _floor_cell(position, p, origin, h):
    """The unclamped cell index (i, j, k) of particle p (the floor of its cell units)."""
    i = int(np.floor((position[p, 0] - origin[0]) / h))
    j = int(np.floor((position[p, 1] - origin[1]) / h))
    k = int(np.floor((position[p, 2] - origin[2]) / h))
    return i, j, k


@njit(cache=True, inline="always")
def _clamp_cell(i, j, k, nx, ny, nz):
    """A cell index clamped into a grid of nx x ny x nz cells (the nearest cell)."""
    return min(max(i, 0), nx - 1), min(max(j, 0), ny - 1), min(max(k, 0), nz - 1)


@njit(cache=True, inline="always")
def _cell_of(position, p, origin, h, nx, ny, nz):
    i, j, k = _floor_cell(position, p, origin, h)
    return _clamp_cell(i, j, k, nx, ny, nz)


@njit(cache=True, inline="always")
def _scale_one(tke, p, r_k, r_eps, k_floor, eps_floor):
    """Particle p's k and eps times the ratios r_k, r_eps, kept above the floors."""
    tke[p, 0] = max(tke[p, 0] * r_k, k_floor)
    tke[p, 1] = max(tke[p, 1] * r_eps, eps_floor)


@njit(cache=True, inline="always")
def _canopy_one(tke, p, produced, rate, dt, c_eps4, c_eps5):
    """`canopy_tke_sources` of particle p, its cell's W = produced and R = rate."""
    if produced == 0.0 and rate == 0.0:
        return
    k0, e0 = tke[p, 0], tke[p, 1]
    tke[p, 0] = (k0 + dt * produced) / (1.0 + dt * rate)
    tke[p, 1] = (e0 + dt * c_eps4 * (e0 / k0) * produced) / (1.0 + dt * c_eps5 * rate)


@njit(cache=True, inline="always")
def _limit_one(tke, p, z, cell_bound, ground, z0, l_max, scale, kappa):
    """`limit_length_scale` of particle p at height z (m), its cell's bound cell_bound
    (m), scale = C_mu^(3/4)."""
    bound = min(l_max, cell_bound)
    if kappa > 0.0:
        bound = min(bound, kappa * (max(z - ground, 0.0) + z0))
    energy = tke[p, 0]
    smallest = scale * energy * np.sqrt(energy) / bound
    if tke[p, 1] < smallest:
        tke[p, 1] = smallest


@njit(cache=True, parallel=True)
def scale_particle_tke(position, tke, origin, h, ratio, k_floor, eps_floor):
    """tke (n, 2) [k, eps] of each particle times its cell's ratio (nx, ny, nz, 2),
    in place, kept above the floors; particles outside the box count in the nearest
    cell (as `cell_mean_tke` counts them)."""
    nx, ny, nz = ratio.shape[0], ratio.shape[1], ratio.shape[2]
    for p in prange(position.shape[0]):
        i, j, k = _cell_of(position, p, origin, h, nx, ny, nz)
        _scale_one(tke, p, ratio[i, j, k, 0], ratio[i, j, k, 1], k_floor, eps_floor)


@njit(cache=True, parallel=True)
def canopy_tke_sources(position, tke, origin, h, wake, sink, dt, c_eps4, c_eps5):
    """The canopy source terms of the k and eps equations over dt, per particle from its
    cell's rates, in place in tke (n, 2) [Sanz 2003, eqs. 8-9; Katul et al. 2004]:

        dk/dt   = beta_p C_d a U^3 - beta_d C_d a U k        = W - R k
        deps/dt = (eps / k) (C_eps4 W - C_eps5 R k)          = C_eps4 (eps/k) W - C_eps5 R eps

    wake (nx, ny, nz) m^2/s^3 = W, the wake production; sink (nx, ny, nz) 1/s = R, the
    shortcut of the cascade (both already times beta_p, beta_d). Integrated with the
    production explicit and the sinks implicit (k, eps stay positive at any dt): k' =
    (k + dt W) / (1 + dt R), eps' = (eps + dt C_eps4 (eps / k) W) / (1 + dt C_eps5 R).
    """
    nx, ny, nz = wake.shape
    for p in prange(position.shape[0]):
        i, j, k = _cell_of(position, p, origin, h, nx, ny, nz)
        _canopy_one(tke, p, wake[i, j, k], sink[i, j, k], dt, c_eps4, c_eps5)


@njit(cache=True, parallel=True)
def limit_length_scale(position, tke, origin, h, ground, z0, l_max, c_mu, kappa, l_cells):
    """Raise eps (in place, tke (n, 2)) where the length l = C_mu^(3/4) k^(3/2) / eps
    exceeds the bound at each particle: min(kappa (z - ground + z0), l_max, the
    particle's cell's l_cells) (m; ground the box's floor, z0 its roughness, kappa 0:
    no wall bound; l_cells (nx, ny, nz) m, inf where nothing bounds it)."""
    scale = c_mu**0.75
    nx, ny, nz = l_cells.shape
    for p in prange(position.shape[0]):
        i, j, k = _cell_of(position, p, origin, h, nx, ny, nz)
        _limit_one(tke, p, position[p, 2], l_cells[i, j, k], ground, z0, l_max, scale, kappa)


@njit(cache=True, inline="always")
def _close_one(
    position, tke, p, origin, h, ratio, k_floor, eps_floor, wake, sink, dt, c_eps4, c_eps5,
    ground, z0, l_max, scale, kappa, l_cells,
):  # fmt: skip
    """`close_particle_tke` of particle p (scale = C_mu^(3/4))."""
    fi, fj, fk = _floor_cell(position, p, origin, h)
    i, j, k = _clamp_cell(fi, fj, fk, ratio.shape[0], ratio.shape[1], ratio.shape[2])
    _scale_one(tke, p, ratio[i, j, k, 0], ratio[i, j, k, 1], k_floor, eps_floor)
    i, j, k = _clamp_cell(fi, fj, fk, wake.shape[0], wake.shape[1], wake.shape[2])
    _canopy_one(tke, p, wake[i, j, k], sink[i, j, k], dt, c_eps4, c_eps5)
    i, j, k = _clamp_cell(fi, fj, fk, l_cells.shape[0], l_cells.shape[1], l_cells.shape[2])
    _limit_one(tke, p, position[p, 2], l_cells[i, j, k], ground, z0, l_max, scale, kappa)


@njit(cache=True, parallel=True)
def close_particle_tke(
    position, tke, origin, h, ratio, k_floor, eps_floor, wake, sink, dt, c_eps4, c_eps5,
    ground, z0, l_max, c_mu, kappa, l_cells,
):  # fmt: skip
    """`scale_particle_tke`, `canopy_tke_sources` and `limit_length_scale` in turn on
    each particle, in one pass (issue 34: the same bits as the three kernels one after
    the other, a third of the passes over the particles). Each cell field is indexed by
    its own shape, clamped: wake, sink and l_cells may be (1, 1, 1) (no canopy this
    step: zeros, zeros and inf)."""
    scale = c_mu**0.75
    for p in prange(position.shape[0]):
        _close_one(
            position, tke, p, origin, h, ratio, k_floor, eps_floor, wake, sink, dt, c_eps4,
            c_eps5, ground, z0, l_max, scale, kappa, l_cells,
        )  # fmt: skip


@njit(cache=True, parallel=True)
def close_particle_tke_slabs(
    position, tke, slab_start, origin, h, ratio, k_floor, eps_floor, wake, sink, dt, c_eps4,
    c_eps5, ground, z0, l_max, c_mu, kappa, l_cells, out,
):  # fmt: skip
    """`close_particle_tke` of particles in the sorted layout, in parallel over the x
    slabs, and the cells' mean k and eps after it in the same pass, out (nx, ny, nz, 2)
    (`kernels.turbulence.cell_mean_tke_sorted`'s bits at any thread count)."""
    scale = c_mu**0.75
    ny, nz = out.shape[1], out.shape[2]
    for i in prange(out.shape[0]):
        plane, count = empty_plane(out, i)
        for p in range(slab_start[i], slab_start[i + 1]):
            _close_one(
                position, tke, p, origin, h, ratio, k_floor, eps_floor, wake, sink, dt,
                c_eps4, c_eps5, ground, z0, l_max, scale, kappa, l_cells,
            )  # fmt: skip
            add_to_plane(plane, count, position, tke, p, origin, h, ny, nz)
        plane_means(plane, count, k_floor, eps_floor)


@njit(cache=True, inline="always")
def _face_flux_sum(q, b0, b1, b2, c, y_periodic, i, j, k):
    """div(nu grad q) h^2 at face (i, j, k) of component c's face grid q: per axis d the
    flux to the next face minus the flux from the previous, b_d the viscosity between
    neighbours (`physics.closure.pair_viscosity`), added in the order of the numpy flux
    differences it replaced (axis by axis; a periodic axis's two fluxes differenced
    first; tests/test_fused_passes.py keeps them as the reference)."""
    n0, n1, n2 = q.shape
    acc = 0.0
    # x
    if i < n0 - 1:
        acc += b0[i, j, k] * (q[i + 1, j, k] - q[i, j, k])
    if i > 0:
        acc -= b0[i - 1, j, k] * (q[i, j, k] - q[i - 1, j, k])
    # y
    if y_periodic:
        n = n1 - 1 if c == 1 else n1  # v's face ny duplicates face 0
        if j < n:
            jp, jm = (j + 1) % n, (j - 1) % n
            here = b1[i, j, k] * (q[i, jp, k] - q[i, j, k])
            before = b1[i, jm, k] * (q[i, j, k] - q[i, jm, k])
            acc += here - before
    else:
        if j < n1 - 1:
            acc += b1[i, j, k] * (q[i, j + 1, k] - q[i, j, k])
        if j > 0:
            acc -= b1[i, j - 1, k] * (q[i, j, k] - q[i, j - 1, k])
    # z
    if k < n2 - 1:
        acc += b2[i, j, k] * (q[i, j, k + 1] - q[i, j, k])
    if k > 0:
        acc -= b2[i, j, k - 1] * (q[i, j, k] - q[i, j, k - 1])
    return acc


@njit(cache=True, inline="always")
def _fixed_face(c, y_periodic, i, j, k, n0, n1, n2):
    """The faces the momentum diffusion leaves alone: the inflow's u, the periodic
    duplicate of v (and slip walls' v), the ground's and sky's w."""
    if c == 0:
        return i == 0
    if c == 1:
        return j == n1 - 1 or (not y_periodic and j == 0)
    return k == 0 or k == n2 - 1


@njit(cache=True, inline="always")
def _laplacian_plane(q, b0, b1, b2, c, y_periodic, i, out):
    """`face_laplacian_into` of the faces q[i] (one x plane), into out[i]."""
    n0, n1, n2 = q.shape
    for j in range(n1):
        for k in range(n2):
            if _fixed_face(c, y_periodic, i, j, k, n0, n1, n2):
                out[i, j, k] = 0.0
            else:
                out[i, j, k] = _face_flux_sum(q, b0, b1, b2, c, y_periodic, i, j, k)


@njit(cache=True, parallel=True)
def face_laplacian_into(q, b0, b1, b2, c, y_periodic, out):
    """out (q.shape) = div(nu grad q) h^2 ((m^2/s) (m/s)) at the faces of component c's
    face grid q, zero at the fixed faces (`_fixed_face`: the inflow's u, the ground's
    and sky's w, slip walls' v, the periodic duplicate of v); no flux leaves the box
    except across periodic y. b0, b1, b2 as in `diffuse_faces`."""
    for i in prange(q.shape[0]):
        _laplacian_plane(q, b0, b1, b2, c, y_periodic, i, out)


@njit(cache=True, parallel=True)
def diffuse_faces(q, b0, b1, b2, c, y_periodic, scale, substeps, lap):
    """`substeps` explicit steps of d q / dt = div(nu grad q) on the faces of component
    c (q its face grid, in place; scale = dt_sub / h^2): each q += scale
    `face_laplacian_into` (issue 34: one kernel for the substeps, the same bits as the
    whole-array numpy flux differences it replaced). b0, b1, b2: the viscosities
    between neighbouring faces along x, y, z (m^2/s, `physics.closure.pair_viscosity`);
    lap (q.shape) scratch."""
    for _ in range(substeps):
        for i in prange(q.shape[0]):
            _laplacian_plane(q, b0, b1, b2, c, y_periodic, i, lap)
        for i in prange(q.shape[0]):
            for j in range(q.shape[1]):
                for k in range(q.shape[2]):
                    q[i, j, k] += scale * lap[i, j, k]
