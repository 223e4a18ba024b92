"""Two-way coupling of the FLIP particles with the trees' proxy spheres
[Selino 2011, §3.3; DESIGN §1 stages 2, 5 and 9].

Membership through a cell list: spheres are binned into every grid cell their bounding
box overlaps; each particle looks only at the spheres of its own cell (never
all-pairs). A particle inside several overlapping spheres gets one drag (the union of
the spheres is the semipermeable geometry) from the local frontal area density, the sum
of the shares of the spheres that contain it: the foliage's momentum sink

    du/dt = -sum_s k_s |u - v_s| (u - v_s),  k_s = 1/2 C_d a_s (1 - phi) / phi,

a_s the frontal area density of sphere s (its segment's share of drag area / sphere
volume, 1/m), v_s the velocity of its segment, phi the permeability (phi = 1/2: the
plain physical drag; phi -> 0 stops the air; phi = 1 no drag). Summed over the
particles, the air's drag is the branches' physical drag whatever the overlap. It is
integrated implicitly in u with the rates c_s = k_s |u - v_s| lagged,
u' = (u + dt sum c_s v_s) / (1 + dt sum c_s), stable at any step. Segment s takes
rho V_p c_s (u' - v_s): these sum to the particle's loss rho V_p (u - u') / dt exactly
(one exchange, equal and opposite), and each depends on its own segment's velocity, so
a twig moving against its neighbours is damped by the air as it should be.
"""

import numpy as np
from numba import njit


@njit(cache=True)
def bin_spheres(centres, radii, origin, h, nx, ny, nz):
    """Cell list of spheres: (cell_start (c + 1,) int64, sphere_index (k,) int64) with the
    spheres overlapping cell c at sphere_index[cell_start[c]:cell_start[c + 1]]."""
    ncell = nx * ny * nz
    counts = np.zeros(ncell + 1, dtype=np.int64)
    s_count = centres.shape[0]
    lo = np.empty((s_count, 3), dtype=np.int64)
    hi = np.empty((s_count, 3), dtype=np.int64)
    dims = (nx, ny, nz)
    for s in range(s_count):
        for a in range(3):
            lo[s, a] = max(0, int(np.floor((centres[s, a] - radii[s] - origin[a]) / h)))
            hi[s, a] = min(dims[a] - 1, int(np.floor((centres[s, a] + radii[s] - origin[a]) / h)))
        for i in range(lo[s, 0], hi[s, 0] + 1):
            for j in range(lo[s, 1], hi[s, 1] + 1):
                for k in range(lo[s, 2], hi[s, 2] + 1):
                    counts[(i * ny + j) * nz + k + 1] += 1
    for c in range(ncell):
        counts[c + 1] += counts[c]
    fill = counts[:-1].copy()
    index = np.empty(counts[ncell], dtype=np.int64)
    for s in range(s_count):
        for i in range(lo[s, 0], hi[s, 0] + 1):
            for j in range(lo[s, 1], hi[s, 1] + 1):
                for k in range(lo[s, 2], hi[s, 2] + 1):
                    c = (i * ny + j) * nz + k
                    index[fill[c]] = s
                    fill[c] += 1
    return counts, index


@njit(cache=True)
def exchange_momentum(
    position,
    velocity,
    centres,
    radii,
    cell_start,
    sphere_index,
    origin,
    h,
    nx,
    ny,
    nz,
    sphere_segment,
    sphere_k,
    segment_velocity,
    dt,
    air_density,
    particle_volume,
    two_way,
    scalars,
    segment_force,
    sample_sum,
    sample_weight,
    scalar_sum,
):
    """Sample the wind of each segment and apply the proxy drag to the particles.

    position, velocity (n, 3) m, m/s, velocity updated when two_way; centres (s, 3) m,
    radii (s,) m, with their cell list (`bin_spheres`); sphere_k (s,) 1/m, the k of the
    module docstring; segment_velocity (m, 3) m/s of the branches. Written, per
    segment: segment_force (m, 3) N, the momentum the air lost to it per second;
    sample_sum (m, 3) and sample_weight (m,), the distance-weighted (1 - d/R) sums of
    the velocities of the particles in its spheres, before the drag
    [Selino 2011, §3.2]; scalar_sum (m, q), the same sums of per-particle scalars
    (n, q) such as k and epsilon (not sampled when scalars has no row per particle).
    """
    segment_force[:] = 0.0
    sample_sum[:] = 0.0
    sample_weight[:] = 0.0
    scalar_sum[:] = 0.0
    with_scalars = scalars.shape[0] == position.shape[0]
    mass = air_density * particle_volume
    for p in range(position.shape[0]):
        i = int(np.floor((position[p, 0] - origin[0]) / h))
        j = int(np.floor((position[p, 1] - origin[1]) / h))
        k = int(np.floor((position[p, 2] - origin[2]) / h))
        if not (0 <= i < nx and 0 <= j < ny and 0 <= k < nz):
            continue
        c = (i * ny + j) * nz + k
        first, last = cell_start[c], cell_start[c + 1]
        if first == last:
            continue
        # --- sampling; each sphere's drag rate c_s = k_s |u - v_s| (before the drag) ---
        c_sum = 0.0
        cx = cy = cz = 0.0
        ux, uy, uz = velocity[p, 0], velocity[p, 1], velocity[p, 2]
        for q in range(first, last):
            s = sphere_index[q]
            dx = position[p, 0] - centres[s, 0]
            dy = position[p, 1] - centres[s, 1]
            dz = position[p, 2] - centres[s, 2]
            d = np.sqrt(dx * dx + dy * dy + dz * dz)
            if d > radii[s]:
                continue
            seg = sphere_segment[s]
            wgt = 1.0 - d / radii[s]
            sample_sum[seg, 0] += wgt * ux
            sample_sum[seg, 1] += wgt * uy
            sample_sum[seg, 2] += wgt * uz
            sample_weight[seg] += wgt
            if with_scalars:
                for a in range(scalars.shape[1]):
                    scalar_sum[seg, a] += wgt * scalars[p, a]
            if two_way:
                c = sphere_k[s] * _relative_speed(ux, uy, uz, segment_velocity, seg)
                c_sum += c
                cx += c * segment_velocity[seg, 0]
                cy += c * segment_velocity[seg, 1]
                cz += c * segment_velocity[seg, 2]
        if c_sum <= 0.0:
            continue
        # --- one drag, implicit in u with the rates lagged:
        #     u' = u - dt sum_s c_s (u' - v_s)  ->  u' = (u + dt sum c_s v_s) / (1 + dt sum c_s)
        inv = 1.0 / (1.0 + dt * c_sum)
        nx_ = (ux + dt * cx) * inv
        ny_ = (uy + dt * cy) * inv
        nz_ = (uz + dt * cz) * inv
        velocity[p, 0], velocity[p, 1], velocity[p, 2] = nx_, ny_, nz_
        # --- each segment's share, mass c_s (u' - v_s): sums to the particle's loss
        #     mass (u - u') / dt exactly, and depends on the segment's own velocity ---
        for q in range(first, last):
            s = sphere_index[q]
            dx = position[p, 0] - centres[s, 0]
            dy = position[p, 1] - centres[s, 1]
            dz = position[p, 2] - centres[s, 2]
            if dx * dx + dy * dy + dz * dz > radii[s] * radii[s]:
                continue
            seg = sphere_segment[s]
            c = mass * sphere_k[s] * _relative_speed(ux, uy, uz, segment_velocity, seg)
            segment_force[seg, 0] += c * (nx_ - segment_velocity[seg, 0])
            segment_force[seg, 1] += c * (ny_ - segment_velocity[seg, 1])
            segment_force[seg, 2] += c * (nz_ - segment_velocity[seg, 2])


@njit(cache=True, inline="always")
def _relative_speed(ux, uy, uz, segment_velocity, seg):
    rx = ux - segment_velocity[seg, 0]
    ry = uy - segment_velocity[seg, 1]
    rz = uz - segment_velocity[seg, 2]
    return np.sqrt(rx * rx + ry * ry + rz * rz)
