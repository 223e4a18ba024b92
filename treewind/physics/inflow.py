"""The turbulent inflow: a Mann box carried by the mean wind (Taylor's frozen
turbulence), the gusts the coarse wind cannot make itself (issue 33).

The box (`treewind.physics.mann`) is laid along the wind: x' = p . d downwind, y' = p .
(d rotated +90 degrees), z up, d the wind's direction. At time t a point p feels the
box's velocity at (x' - X(t), y', z), X(t) = integral of the event's speed at the
reference height from 0 to t (the convection), rotated back to the world and scaled
by sigma_u(t) = I(t) U(t): the box is made with sigma_u = 1 and the turbulence
intensity I of the surface layer at the reference height, sigma_u = 2.4 u* [Panofsky
& Dutton 1984; VALIDATION.md: 2.3-2.55] with u* of the log profile, or as configured.
X(t) is a function of t alone, so a resumed run samples the same field; the box itself
is made again from its seed, to the same bits.

The box is INFLOW_LENGTH long downwind (four domain lengths if longer), periodic as
every FFT box is: the air repeats after that (250 s at 8 m/s), and the box does not
depend on the run's length, so a run stopped early or extended samples the same field.
Across the wind and up it spans the domain; it holds at most MAX_INFLOW_CELLS.
"""

import math
from dataclasses import dataclass

import numpy as np

from treewind.physics.mann import mann_box

#: sigma_u / u* of a neutral surface layer [Panofsky & Dutton 1984; VALIDATION.md]
SIGMA_U_PER_USTAR = 2.4
#: cells of the largest box made (its 3 float32 components: 12 bytes a cell)
MAX_INFLOW_CELLS = 20_000_000
#: m of air downwind in the box before it repeats
INFLOW_LENGTH = 2048.0


def _smooth(m: int) -> bool:
    for p in (2, 3, 5):
        while m % p == 0:
            m //= p
    return m == 1


def fft_size(n: float) -> int:
    """The smallest 5-smooth integer >= n (FFTs of such sizes are fast)."""
    m = max(1, math.ceil(n))
    while not _smooth(m):
        m += 1
    return m


def fft_size_below(n: float) -> int:
    """The largest 5-smooth integer <= n (>= 1)."""
    m = max(1, math.floor(n))
    while not _smooth(m):
        m -= 1
    return m


@dataclass(frozen=True)
class InflowBox:
    """The box's size: cells (n1, n2, n3), cell (m), Mann's L (m), Gamma, and the
    intensity sigma_u / U at the reference height."""

    shape: tuple[int, int, int]
    cell: float
    length_scale: float
    gamma: float
    intensity: float
    #: m: the particle grid that holds the field (the FLIP wind's cell: its transfer's
    #: filter is taken out of the box, `mann_box`), or None: sampled directly
    grid_cell: float | None = None
    #: the box's floor and top are the domain's ground and lid (`mann_box`'s walls):
    #: shape[2] cells span exactly the domain's height, sampled without wrapping
    walls: bool = False

    @property
    def cells(self) -> int:
        return self.shape[0] * self.shape[1] * self.shape[2]

    @property
    def memory_bytes(self) -> int:
        """The box (12 bytes a cell) and its making (the three half-spectra, 24 bytes a
        cell, and one component's real noise while it is transformed, 8), bytes; a box
        with walls is made twice as tall."""
        return 44 * self.cells * (2 if self.walls else 1)

    def describe(self) -> str:
        n1, n2, n3 = self.shape
        return (
            f"Mann box {n1} x {n2} x {n3} cells of {self.cell:g} m (L {self.length_scale:.2f} m,"
            f" Gamma {self.gamma:g}, sigma_u/U {self.intensity:.3f})"
        )


class TurbulentInflow:
    """The box's velocity at points and times (see the module): `velocity(points (n, 3)
    m, t s) -> (n, 3) m/s`, the fluctuation about the mean wind."""

    def __init__(self, box: InflowBox, mean, seed: int):
        self.box = box
        self.mean = mean  # `physics.wind.MeanWind`: its speed and direction
        made = mann_box(
            box.shape, (box.cell,) * 3, box.length_scale, 1.0, seed, box.gamma, box.grid_cell,
            box.walls,
        )  # fmt: skip
        self.velocity_box = made.velocity  # (3, n1, n2, n3) float32, sigma_u = 1
        #: the box's variance above the grid's cutoff (`box.grid_cell`), as e per
        #: sigma_u^2: (1/2) sum of the three components' (0 without a grid)
        self.cut_energy = 0.5 * float(sum(made.cut_variance))
        d = mean.direction
        self.along = d
        self.across = np.array([-d[1], d[0], 0.0])
        # X(t): the integral of the piecewise-linear event speed (gust pulses aside)
        t, u = mean.key_time, mean.key_speed
        self._key_distance = np.concatenate([[0.0], np.cumsum(0.5 * (u[1:] + u[:-1]) * np.diff(t))])

    def distance(self, t: float) -> float:
        """m the air has moved downwind by time t (the event's speed integrated; held
        at the first key's speed before it and the last's after)."""
        keys, u = self.mean.key_time, self.mean.key_speed
        t0, t1 = keys[0], keys[-1]
        if t <= t0:
            return float(u[0] * (t - t0))
        if t >= t1:
            return float(self._key_distance[-1] + u[-1] * (t - t1))
        i = int(np.searchsorted(keys, t, side="right") - 1)
        dt = t - keys[i]
        slope = (u[i + 1] - u[i]) / (keys[i + 1] - keys[i])
        return float(self._key_distance[i] + u[i] * dt + 0.5 * slope * dt * dt)

    def subgrid_energy(self, t: float) -> float:
        """m^2/s^2: the e of the turbulence the box leaves to the grid's sub-grid model
        at time t (its cut variance at sigma_u = I U(t))."""
        return self.cut_energy * (self.box.intensity * self.mean.speed(t)) ** 2

    def velocity(self, points: np.ndarray, t: float) -> np.ndarray:
        """(n, 3) m/s: the box's fluctuation at points (n, 3) m at time t (trilinear
        on the periodic box)."""
        n1, n2, n3 = self.box.shape
        h = self.box.cell
        x = (points @ self.along - self.distance(t)) / h
        y = (points @ self.across) / h
        z = points[:, 2] / h
        if self.box.walls:  # planes 0 .. n3, the ground to the lid: clamp, not wrap
            z = np.clip(z, 0.0, n3 * (1.0 - 1e-12))
            n3 = n3 + 1
        i0 = np.floor(x).astype(np.int64)
        j0 = np.floor(y).astype(np.int64)
        k0 = np.floor(z).astype(np.int64)
        fx, fy, fz = x - i0, y - j0, z - k0
        out = np.zeros((len(points), 3))
        for di, wx in ((0, 1.0 - fx), (1, fx)):
            i = (i0 + di) % n1
            for dj, wy in ((0, 1.0 - fy), (1, fy)):
                j = (j0 + dj) % n2
                for dk, wz in ((0, 1.0 - fz), (1, fz)):
                    k = (k0 + dk) % n3
                    w = (wx * wy * wz)[:, None]
                    out += w * self.velocity_box[:, i, j, k].T
        local = out * (self.box.intensity * self.mean.speed(t))
        return (
            local[:, 0:1] * self.along[None, :]
            + local[:, 1:2] * self.across[None, :]
            + local[:, 2:3] * np.array([0.0, 0.0, 1.0])
        )
