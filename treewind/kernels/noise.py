"""Numba kernels for sampling the spectral noise texture along trajectories.

[Selino 2011, App. A]: every sampler (one per branch segment) is given a random start
point and a unit direction in the texture; it advances a fixed number of texels per
frame, wraps at the border (the texture tiles) and reads V by bilinear interpolation.

Texel convention: texel (i, j) sits at texture coordinate (x, y) = (i, j), so a sampler
at integer coordinates returns that texel exactly; axis 0 of the texture is x.
"""

import numpy as np
from numba import njit, prange


@njit(cache=True, fastmath=False, parallel=True)
def sample_along_trajectories(texture, start, direction, distance, out):
    """Bilinear, wrapping lookup of `texture` at `start + distance * direction`.

    texture:   (m, m, 3) float32, dimensionless noise velocity V
    start:     (n, 2) float64, texels, start point of each sampler
    direction: (n, 2) float64, unit direction of each sampler
    distance:  float64, texels travelled since frame 0 (frame * texels_per_frame)
    out:       (n, 3) float32, written: V at each sampler
    """
    m = texture.shape[0]
    n = start.shape[0]
    for s in prange(n):
        x = start[s, 0] + distance * direction[s, 0]
        y = start[s, 1] + distance * direction[s, 1]
        # Wrap into [0, m): the texture is periodic.
        x -= m * np.floor(x / m)
        y -= m * np.floor(y / m)
        ix = int(np.floor(x))
        iy = int(np.floor(y))
        fx = x - ix
        fy = y - iy
        # x may round up to exactly m after the wrap; the modulo keeps it in range.
        ix0 = ix % m
        iy0 = iy % m
        ix1 = (ix0 + 1) % m
        iy1 = (iy0 + 1) % m
        w00 = (1.0 - fx) * (1.0 - fy)
        w10 = fx * (1.0 - fy)
        w01 = (1.0 - fx) * fy
        w11 = fx * fy
        for c in range(3):
            out[s, c] = (
                w00 * texture[ix0, iy0, c]
                + w10 * texture[ix1, iy0, c]
                + w01 * texture[ix0, iy1, c]
                + w11 * texture[ix1, iy1, c]
            )


@njit(cache=True, parallel=True)
def sample_band_field(field, coords, out):
    """Trilinear, wrapping lookup of the 3D band field at coords.

    field:  (n1, n2, n3, 3) float32, dimensionless noise velocity V
    coords: (n, 3) float64, texels (along the wind, across it, up)
    out:    (n, 3) float32, written: V at each point
    """
    n1, n2, n3 = field.shape[0], field.shape[1], field.shape[2]
    for s in prange(coords.shape[0]):
        x = coords[s, 0] - n1 * np.floor(coords[s, 0] / n1)
        y = coords[s, 1] - n2 * np.floor(coords[s, 1] / n2)
        z = coords[s, 2] - n3 * np.floor(coords[s, 2] / n3)
        i0, j0, k0 = int(np.floor(x)), int(np.floor(y)), int(np.floor(z))
        fx, fy, fz = x - i0, y - j0, z - k0
        i0, j0, k0 = i0 % n1, j0 % n2, k0 % n3  # x may round up to n after the wrap
        i1, j1, k1 = (i0 + 1) % n1, (j0 + 1) % n2, (k0 + 1) % n3
        for c in range(3):
            c00 = field[i0, j0, k0, c] * (1.0 - fx) + field[i1, j0, k0, c] * fx
            c10 = field[i0, j1, k0, c] * (1.0 - fx) + field[i1, j1, k0, c] * fx
            c01 = field[i0, j0, k1, c] * (1.0 - fx) + field[i1, j0, k1, c] * fx
            c11 = field[i0, j1, k1, c] * (1.0 - fx) + field[i1, j1, k1, c] * fx
            low = c00 * (1.0 - fy) + c10 * fy
            high = c01 * (1.0 - fy) + c11 * fy
            out[s, c] = low * (1.0 - fz) + high * fz
