"""The LES sub-grid closure: Deardorff's (1980) one-equation model, the default when the
inflow is turbulent [issue 33; kernels/les.py; VALIDATION.md "Turbulent wind"].

With a resolved turbulent inflow the grid carries the large eddies itself, and the
particles' tke is the sub-grid energy e of what the grid cannot hold (cells of Delta =
h). The RANS k-epsilon of `physics.closure` would give them the eddy viscosity of the
whole turbulence (nu_t ~ 0.5 m^2/s at 5 m in an 8 m/s surface layer), which damps a
4 m eddy within a second; Deardorff's K_m = 0.1 l sqrt(e) is that of the sub-grid
scales alone (about 0.02 m^2/s there), so the resolved eddies live. Every wind step:

1. **Eddy viscosity** K_m = 0.1 l sqrt(e) at the cell centres, l = min(Delta, 1.8 z)
   (neutral, as in PALM), from the cells' mean e; it diffuses the faces' momentum as
   the RANS nu_t does (`SubgridClosure.diffuse_momentum`), with the same surface layer
   stresses (the rough ground's wall law, the sky's u*^2).
2. **The e budget** on each particle (`kernels.les.advance_subgrid_energy`):
   production K_m S2 (S2 = 2 S_ij S_ij of the resolved velocity, its normal strains
   included), dissipation C_eps e^(3/2) / l, C_eps = 0.19 + 0.74 l / Delta, and the
   canopy's sink 2 C_d a |U| e [Shaw & Schumann 1992, Boundary-Layer Meteorol. 61:47]
   from the drag the exchange applied (C_d a |U| = sum |F| / |u| / (rho V) per cell);
   exact over the step for coefficients frozen over it.
3. **Transport** of e on the grid with diffusivity 2 K_m (Deardorff's), handed back to
   the particles as a ratio; eps follows as e^(3/2).

The approaching wind's e: with a log profile and `turbulence.inflow: equilibrium`, the
local balance of production and dissipation in the mean shear S = u* / (kappa z),
e = 0.1 l^2 S^2 / C_eps, plus the turbulent inflow's energy at wave numbers above the
grid's (`physics.mann`: the box keeps wavelengths of four cells and more); otherwise
the floor.

Arrays: cell fields (nx, ny, nz); particles' tke (n, 2) [e m^2/s^2, eps m^2/s^3].
"""

import numpy as np

from treewind.kernels.les import (
    EPS_BASE,
    EPS_SLOPE,
    KM_FACTOR,
    WALL_LENGTH,
    advance_subgrid_energy,
    scale_subgrid_energy,
)
from treewind.kernels.threads import threads_for
from treewind.kernels.turbulence import sample_cells
from treewind.physics.closure import (
    SubgridClosure,
    diffuse_cells,
    friction_velocity,
    full_strain_sq,
)
from treewind.units import VON_KARMAN


def level_mixing_length(cell_z: np.ndarray, delta: float) -> np.ndarray:
    """l = min(Delta, 1.8 z) at the cell-centre heights cell_z (nz,) m above the ground."""
    return np.minimum(delta, WALL_LENGTH * np.asarray(cell_z, dtype=np.float64))


def inflow_subgrid_energy(
    z: np.ndarray, profile, speed: float, params, delta: float, cut: float = 0.0
):
    """(n, 2): e (m^2/s^2) and eps (m^2/s^3) of the approaching wind at heights z (n,) m
    above the ground (module docstring); `params` the budget's `TkeParameters` (its
    floors and its `inflow`); cut (m^2/s^2): the turbulent inflow's energy above the
    grid's cutoff (`TurbulentInflow.subgrid_energy`), added to it."""
    z = np.asarray(z, dtype=np.float64)
    out = np.empty((len(z), 2))
    out[:, 0], out[:, 1] = params.k_floor, params.eps_floor
    length = level_mixing_length(np.maximum(z, 1e-6), delta)
    c_eps = EPS_BASE + EPS_SLOPE * length / delta
    ustar = friction_velocity(profile, speed)
    e = np.full(len(z), cut)
    if params.inflow == "equilibrium" and ustar > 0.0:
        height = np.maximum(z - profile.displacement_height, profile.roughness_length)
        shear = ustar / (VON_KARMAN * height)
        e += KM_FACTOR * length**2 * shear**2 / c_eps
    if not np.any(e > 0.0):
        return out
    out[:, 0] = np.maximum(e, params.k_floor)
    out[:, 1] = np.maximum(c_eps * e**1.5 / length, params.eps_floor)
    return out


class DeardorffClosure(SubgridClosure):
    """Steps 1-3 of the module docstring for one FlipWind; the momentum's diffusion and
    the surface layer's stresses are `SubgridClosure`'s."""

    def viscosity(self, flip, t: float) -> np.ndarray:
        """(nx, ny, nz) m^2/s: K_m = 0.1 l sqrt(e) at the cell centres."""
        length = level_mixing_length(flip._cell_z - flip.origin[2], flip.h)
        e = flip.cell_tke()[..., 0]
        return KM_FACTOR * length[None, None, :] * np.sqrt(e)

    def advance_tke(self, flip, nu: np.ndarray, dt: float) -> None:
        """Steps 2 and 3 on the particles' e over dt; nu (nx, ny, nz) the step's K_m."""
        flip.forget_cell_tke()  # the particles' tke changes below
        p = flip.params.tke
        z0 = self.wall_z0(flip)
        s2_cells = 2.0 * full_strain_sq(flip.u, flip.v, flip.w, flip.h, flip.y_periodic, z0)
        s2 = np.empty(flip.particle_count)
        with threads_for("sample_cells", len(s2)):
            sample_cells(s2_cells, flip.position, flip.origin, flip.h, flip.y_periodic, s2)
        rate = np.zeros(flip.shape)
        if flip.canopy_points is not None:
            speed, force = flip._canopy_speed, flip._canopy_force
            with np.errstate(divide="ignore", invalid="ignore"):
                per_speed = np.where(speed > 0.0, force / speed, 0.0)
            (rate,) = self.cell_sums(flip, flip.canopy_points, (per_speed,))
            flip.canopy_points = None
        with threads_for("k_eps", flip.particle_count):
            advance_subgrid_energy(
                flip.position, flip.tke, s2, rate, flip.origin, flip.h, dt, p.k_floor,
                p.eps_floor,
            )  # fmt: skip
        self.transport_energy(flip, nu, dt)

    def transport_energy(self, flip, nu: np.ndarray, dt: float) -> None:
        """Step 3: d e / dt = div(2 K_m grad e) on the cells' mean e over dt, no flux
        through any wall, the ratio handed to the particles."""
        p = flip.params.tke
        field = np.ascontiguousarray(flip.cell_tke()[..., 0])
        before = field.copy()
        diffuse_cells(field, 2.0 * nu, dt, flip.h, flip.y_periodic)
        ratio = field / before
        with threads_for("scale_particle_tke", flip.particle_count):
            scale_subgrid_energy(
                flip.position, flip.tke, flip.origin, flip.h, ratio, p.k_floor, p.eps_floor
            )
