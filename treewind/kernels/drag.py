"""Aerodynamic drag on branch segments [DESIGN §1 stage 8]."""

import numpy as np
from numba import njit, prange


@njit(cache=True, fastmath=False, parallel=True)
def segment_drag(
    wind,
    velocity,
    axis,
    length,
    radius,
    leaf_area,
    cd_wood,
    cd_leaf,
    air_density,
    leaf_projection,
    vogel_exponent,
    reference_speed,
    force,
    jacobian,
):
    """Drag F = 1/2 rho C_d A |U - v| (U - v) on every segment, and its derivative
    J = dF/dw with respect to the relative velocity w = U - v (the damping the drag puts
    on the segment's own velocity is -J: the implicit drag of the branch solve).

    wind, velocity: (m, 3) m/s, the synthesised wind at the segment and the segment's
        own velocity (at its mid-point); axis: (m, 3) unit segment directions
    length, radius: (m,) m (mean radius); leaf_area: (m,) m^2, one-sided
    cd_wood, cd_leaf: drag coefficients; air_density: kg/m^3
    leaf_projection: fraction of the leaf area facing the flow (0.5: the mean |cos| of
        randomly oriented flat leaves)
    vogel_exponent: b in [-1, 0]; above reference_speed (m/s) the leaf area reconfigures
        as (|U - v| / reference_speed)^b (crown streamlining; b = 0 turns it off)
    force: (m, 3) N, written
    jacobian: (m, 3, 3) N s/m, written (symmetric, positive semi-definite):
        wood   k_w (|n| P + n n^T / |n|), n = P w, P = I - a a^T, k_w = rho C_d r L;
        leaves k_l s^b (|w| I + (1 + b) w w^T / |w|), s = |w| / reference_speed above
               it (b the Vogel exponent), s^b = 1 below

    Wood follows the cross-flow principle: only the relative velocity normal to the
    segment drags, on the silhouette 2 r L. Leaves take the whole relative velocity.
    """
    m = wind.shape[0]
    for i in prange(m):
        rx = wind[i, 0] - velocity[i, 0]
        ry = wind[i, 1] - velocity[i, 1]
        rz = wind[i, 2] - velocity[i, 2]
        along = rx * axis[i, 0] + ry * axis[i, 1] + rz * axis[i, 2]
        nx, ny, nz = rx - along * axis[i, 0], ry - along * axis[i, 1], rz - along * axis[i, 2]
        normal_speed = np.sqrt(nx * nx + ny * ny + nz * nz)
        speed = np.sqrt(rx * rx + ry * ry + rz * rz)
        k_wood = 0.5 * air_density * cd_wood * 2.0 * radius[i] * length[i]
        wood = k_wood * normal_speed
        area = leaf_area[i] * leaf_projection
        growth = 1.0  # d ln F / d ln |w| - 1 of the leaves: 1, or 1 + b when streamlined
        if vogel_exponent != 0.0 and speed > reference_speed:
            area *= (speed / reference_speed) ** vogel_exponent
            growth = 1.0 + vogel_exponent
        leaves = 0.5 * air_density * cd_leaf * area * speed
        force[i, 0] = wood * nx + leaves * rx
        force[i, 1] = wood * ny + leaves * ry
        force[i, 2] = wood * nz + leaves * rz
        # --- the derivative dF/dw ---
        n = (nx, ny, nz)
        r = (rx, ry, rz)
        a = (axis[i, 0], axis[i, 1], axis[i, 2])
        wood_outer = k_wood / normal_speed if normal_speed > 0.0 else 0.0
        leaf_outer = 0.5 * air_density * cd_leaf * area * growth / speed if speed > 0.0 else 0.0
        for row in range(3):
            for col in range(3):
                projector = (1.0 if row == col else 0.0) - a[row] * a[col]
                jacobian[i, row, col] = (
                    wood * projector
                    + wood_outer * n[row] * n[col]
                    + (leaves if row == col else 0.0)
                    + leaf_outer * r[row] * r[col]
                )
