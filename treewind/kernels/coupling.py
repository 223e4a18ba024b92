"""Two-way coupling of the FLIP particles with the trees' proxy spheres
[Selino 2011, §3.3; DESIGN §1 stages 2, 5 and 9].

Membership through a cell list: spheres are binned into every grid cell their bounding
box overlaps; each particle looks only at the spheres of its own cell (never
all-pairs). A particle inside several overlapping spheres gets one drag (the union of
the spheres is the semipermeable geometry) from the local frontal area density, the
sum of the shares of the spheres that contain it: the foliage's momentum sink
du/dt = -k |u - v| (u - v), k = sum over those spheres of 1/2 C_d a (1 - phi) / phi,
a the frontal area density of a sphere (its segment's share of drag area / volume,
1/m), v their k-weighted branch velocity, and phi the permeability (phi = 1/2: the
plain physical drag; phi -> 0 stops the air; phi = 1 no drag). Summed over the
particles, the air's drag is then the branches' physical drag whatever the overlap. It is integrated
implicitly, u_rel' = u_rel / (1 + dt k |u_rel|), stable at any step. The momentum the
particle loses, rho V_p (u_rel - u_rel') / dt, is the force on the spheres' segments
(shared in proportion to k): one exchange, equal and opposite.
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
    segment_force,
    sample_sum,
    sample_weight,
):
    """Sample the wind of each segment and apply the proxy drag to the particles.

    position, velocity (n, 3) m, m/s, velocity updated when two_way; centres (s, 3) m,
    radii (s,) m, with their cell list (`bin_spheres`); sphere_k (s,) 1/m, the k of the
    module docstring; segment_velocity (m, 3) m/s of the branches. A particle inside
    several spheres takes one drag with the sum of their k (the local frontal area
    density is the sum of the branches' shares) relative to their k-weighted mean
    velocity, and the momentum it loses goes to their segments in proportion to k.
    Written, per segment: segment_force (m, 3) N, the momentum the air lost to it per
    second; sample_sum (m, 3) and sample_weight (m,), the distance-weighted (1 - d/R)
    sums of the velocities of the particles in its spheres, before the drag
    [Selino 2011, §3.2].
    """
    segment_force[:] = 0.0
    sample_sum[:] = 0.0
    sample_weight[:] = 0.0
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
        # --- sampling, and the local k and branch velocity (before the drag) ---
        k_sum = 0.0
        bx = by = bz = 0.0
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
            for a in range(3):
                sample_sum[seg, a] += wgt * velocity[p, a]
            sample_weight[seg] += wgt
            ks = sphere_k[s]
            k_sum += ks
            bx += ks * segment_velocity[seg, 0]
            by += ks * segment_velocity[seg, 1]
            bz += ks * segment_velocity[seg, 2]
        if not two_way or k_sum <= 0.0:
            continue
        # --- one implicit drag: u_rel' = u_rel / (1 + dt k |u_rel|) ---
        rx = velocity[p, 0] - bx / k_sum
        ry = velocity[p, 1] - by / k_sum
        rz = velocity[p, 2] - bz / k_sum
        speed = np.sqrt(rx * rx + ry * ry + rz * rz)
        lost = 1.0 - 1.0 / (1.0 + dt * k_sum * speed)
        velocity[p, 0] -= lost * rx
        velocity[p, 1] -= lost * ry
        velocity[p, 2] -= lost * rz
        # --- the same momentum to the segments, in proportion to their k ---
        scale = mass * lost / (dt * k_sum)
        for q in range(first, last):
            s = sphere_index[q]
            dx = position[p, 0] - centres[s, 0]
            dy = position[p, 1] - centres[s, 1]
            dz = position[p, 2] - centres[s, 2]
            if dx * dx + dy * dy + dz * dz > radii[s] * radii[s]:
                continue
            seg = sphere_segment[s]
            share = scale * sphere_k[s]
            segment_force[seg, 0] += share * rx
            segment_force[seg, 1] += share * ry
            segment_force[seg, 2] += share * rz
