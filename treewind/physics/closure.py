"""k-epsilon as the sub-grid model of the resolved wind [issue 19; kernels/closure.py].

The FLIP grid resolves the large eddies; the particles carry the tke k and its
dissipation eps of what the grid cannot hold (Selino 2011, §3.1: their Lagrangian
transport). This module closes the resolved flow with them, every wind step:

1. **Eddy viscosity** nu_t = C_mu k^2 / eps from the cells' particle means, bounded by
   Durbin's (1996) realizability time scale (`kernels.closure.eddy_viscosity`) of the
   full strain |S|^2 = S_ij S_ij (`full_strain_sq`: a stagnation point's normal strains
   too); the budget's production takes the same bounded nu_t
   (`kernels.turbulence.k_eps_step_bounded`). Without
   the budget (turbulence off) the approaching surface layer's nu_t = kappa u* (z - d)
   stands in (log profiles; none otherwise), so the mean flow keeps its closure.
2. **Momentum diffusion** d u / dt = div(nu_t grad u) on the faces, before the
   projection, where the FLIP difference carries it to the particles.
3. **The surface layer's stresses** (log profiles, `wind.ground_drag`): the ground's
   wall stress tau_w = (kappa |U_1| / ln(z_1 / z0))^2 (U_1 the first layer's horizontal
   wind; each component takes its share, u / |U_1|) on the first layer of faces,
   implicit, and the same stress rho u*^2 entering through the sky, the top boundary
   of Richards & Hoxey (1993): with the inflow's log profile, k = u*^2 / sqrt(C_mu) and
   eps = u*^3 / (kappa z), the shear stress is then u*^2 at every height, and the layer
   is an exact equilibrium of the model, which the inflow carries in and nothing
   erodes. (A uniform pressure gradient balancing the ground stress, Shaw & Schumann
   1992, would make the stress fall linearly to zero at the sky and k with it; the
   box's sky is a slip lid at a few tree heights, not the top of the boundary layer.)
4. **Transport of k and eps** on the grid, d k / dt = div((nu_t / sigma_k) grad k) and
   the same for eps with sigma_eps, the cells' change handed back to the particles as
   a ratio (positive, and the cell mean is the grid's). sigma_eps defaults to
   kappa^2 / ((C_eps2 - C_eps1) sqrt(C_mu)) = 1.17, the value that holds the log
   layer (Richards & Hoxey 1993; Pope 2000, §10.4), near the standard 1.3.
5. **Canopy sources** (two-way): the branches' drag turns mean kinetic energy into wake
   tke and shortcuts the cascade [Sanz 2003, Boundary-Layer Meteorol. 108:191; Katul et
   al. 2004, 113:81]: per unit mass, with C_d a U^2 the drag force per unit mass of air
   (from the forces the exchange applied), S_k = beta_p C_d a U^3 - beta_d C_d a U k and
   S_eps = (eps / k)(C_eps4 beta_p C_d a U^3 - C_eps5 beta_d C_d a U k). Sanz's
   constants (beta_p = 1, beta_d = 5.03, C_eps4 = C_eps5 = 0.78) are derived from the
   canopy constraints; Katul et al. fit beta_d = 5.1, C_eps4 = C_eps5 = 0.9.
6. **Length-scale limiter**: the turbulence length l = C_mu^(3/4) k^(3/2) / eps is kept
   below the smallest of three bounds by raising eps where it would outgrow the flow:
   near the ground, the wall's mixing length kappa (z + z0) (it puts the wall
   function's eps into the first cells); inside foliage, the canopy's mixing length
   2 beta^3 / (C_d a) (Harman & Finnigan 2007, beta = 0.3, C_d a the cell's drag per
   unit mass over U^2): with C_eps4 = C_eps5 the canopy sources leave eps unbounded
   below in shear-free foliage (their eps balance is (C_eps4 - C_eps5) R k =
   (C_eps2 - C_eps4) eps), so l, and nu_t with it, would grow without limit in a
   crown; aloft, an optional bound (`turbulence.max_length_scale`, the depth of the
   flow). Apsley & Castro (1997) limit l in the atmospheric boundary layer by raising
   C_eps1 smoothly with l / l_max; that changes the log layer's equilibrium at every
   height (by (C_eps2 - C_eps1) kappa z / l_max), which the empty box must hold, so
   here the bound acts only where l exceeds it. In a log layer l = kappa z: inactive.

Stability: the diffusion is explicit (forward Euler), sub-stepped so that each substep
has dt nu / h^2 <= 0.15 (< 1/6, the 3D bound). It is explicit because it is cheap per
substep (one pass over the faces) and nu_t is bounded (steps 1 and 6); in a strong wake
it takes a few substeps a wind step.

Arrays: u (nx+1, ny, nz), v (nx, ny+1, nz), w (nx, ny, nz+1) m/s; cell fields (nx, ny,
nz); nu_t in m^2/s.
"""

import math
from dataclasses import dataclass

import numpy as np

from treewind.kernels import libm
from treewind.kernels.closure import (
    cell_diffusion,
    close_particle_tke,
    close_particle_tke_slabs,
    diffuse_faces,
    eddy_viscosity,
)
from treewind.kernels.threads import threads_for
from treewind.kernels.turbulence import cell_strain, normal_strain_squared
from treewind.units import AIR_DENSITY, VON_KARMAN

#: Largest dt nu / h^2 of one explicit diffusion substep (the 3D bound is 1/6).
DIFFUSION_NUMBER = 0.15


@dataclass(frozen=True)
class ClosureParameters:
    """Plain values of the sub-grid closure (the config's `turbulence` section)."""

    sigma_k: float  #: turbulent Prandtl number of k
    sigma_eps: float  #: of eps
    max_length_scale: float  #: m, l_max aloft (inf: only the wall's kappa z)
    beta_p: float  #: canopy wake production
    beta_d: float  #: canopy cascade shortcut
    c_eps4: float
    c_eps5: float


#: beta = u* / u_h at a canopy top, Harman & Finnigan 2007 (0.25-0.35 over their data)
CANOPY_BETA = 0.3


def canopy_mixing_length(drag_density: np.ndarray) -> np.ndarray:
    """l = 2 beta^3 / (C_d a), m, per cell (inf without drag) [Harman & Finnigan 2007,
    eq. 6: the mixing length inside a canopy of drag length L_c = 1 / (C_d a)], from
    drag_density = C_d a (1/m), the cell's drag per unit mass over U^2."""
    with np.errstate(divide="ignore"):
        return np.where(drag_density > 0.0, 2.0 * CANOPY_BETA**3 / drag_density, np.inf)


def log_layer_sigma_eps(c_mu: float, c_eps1: float, c_eps2: float) -> float:
    """sigma_eps = kappa^2 / ((C_eps2 - C_eps1) sqrt(C_mu)): the eps equation's balance
    in a log layer [Richards & Hoxey 1993]."""
    return VON_KARMAN**2 / ((c_eps2 - c_eps1) * math.sqrt(c_mu))


def friction_velocity(profile, speed: float) -> float:
    """u* = kappa U_ref / ln((z_ref - d) / z0) of a log profile, m/s (0 otherwise)."""
    if profile.kind != "log" or speed <= 0.0:
        return 0.0
    z0, d = profile.roughness_length, profile.displacement_height
    return VON_KARMAN * speed / math.log((profile.reference_height - d) / z0)


def substeps(dt: float, h: float, diffusivity_max: float) -> int:
    """Explicit substeps that keep dt_sub D / h^2 <= DIFFUSION_NUMBER."""
    return max(1, math.ceil(dt * diffusivity_max / (DIFFUSION_NUMBER * h * h) - 1e-12))


def _average_pairs(x: np.ndarray, axis: int, periodic: bool) -> np.ndarray:
    """Means of neighbours along axis: (n - 1) pairs, or n wrapping when periodic."""
    if periodic:
        return 0.5 * (x + np.roll(x, -1, axis=axis))
    lo = [slice(None)] * 3
    hi = [slice(None)] * 3
    lo[axis], hi[axis] = slice(None, -1), slice(1, None)
    return 0.5 * (x[tuple(lo)] + x[tuple(hi)])


def _to_faces(nu: np.ndarray, c: int, periodic: bool) -> np.ndarray:
    """Cell values at the face positions along c, (n_c + 1) along c: the mean of the two
    cells a face divides (the one cell at a wall; the wrapped pair when periodic)."""
    n = nu.shape[c]
    if periodic:
        order = np.concatenate([[n - 1], np.arange(n), [0]])
    else:
        order = np.concatenate([[0], np.arange(n), [n - 1]])
    padded = np.take(nu, order, axis=c)
    return _average_pairs(padded, c, False)


def pair_viscosity(
    nu: np.ndarray, c: int, d: int, y_periodic: bool, log_wall: bool = False
) -> np.ndarray:
    """The viscosity between neighbouring faces of component c along axis d (m^2/s):
    along their own axis (d == c) the cell between them; across it, the mean of the
    four cells around the edge between them. Shape: the pairs of `kernels.closure.diffuse_faces`.

    log_wall (a rough ground under a log layer): the vertical pairs of u and v (the
    ground's shear) carry the factor h / (z_e ln(z_b / z_a)), z_a, z_b the two faces'
    heights and z_e = (z_a + z_b) / 2 the edge's: with nu = kappa u* z it makes the
    flux nu (u_b - u_a) / h exactly u*^2 for a log profile, where the plain difference
    gives ln(3) u*^2 = 1.10 u*^2 between the first two cells (and 1.02 u*^2 one up),
    which sped the first layer up by 10% against the wall stress."""
    if d == c:
        return nu
    faces = _to_faces(nu, c, y_periodic and c == 1)
    out = _average_pairs(faces, d, y_periodic and d == 1)
    if log_wall and d == 2 and c != 2:
        edge = np.arange(1, nu.shape[2], dtype=np.float64)  # z_e / h of the pairs
        factor = 1.0 / (edge * libm.log((edge + 0.5) / (edge - 0.5)))
        out = out * factor[None, None, :]
    return out


def diffuse_cells(field, diffusivity, dt: float, h: float, y_periodic: bool,
                  top_ratio: float = 1.0) -> None:  # fmt: skip
    """dt of d f / dt = div(D grad f) on a cell field f (nx, ny, nz), in place: explicit
    substeps of `kernels.closure.cell_diffusion` (`substeps`: dt D / h^2 <= 0.15 each);
    diffusivity D (nx, ny, nz) m^2/s; top_ratio the sky's ghost value over the top
    cell's (1: no flux)."""
    n = substeps(dt, h, float(diffusivity.max()))
    scale = dt / n / h**2
    change = np.empty_like(field)
    for _ in range(n):
        with threads_for("closure_cells", field.size):
            cell_diffusion(field, diffusivity, y_periodic, top_ratio, scale, change)
        field += change


def full_strain_sq(
    u, v, w, h: float, y_periodic: bool, z0: float, shear: np.ndarray | None = None
) -> np.ndarray:
    """(nx, ny, nz) 1/s^2: S_ij S_ij at the cell centres, normal strains and shear
    (`kernels.turbulence.cell_strain` at r = 1, with its log-wall z0, and
    `normal_strain_squared`): Durbin's |S|^2. shear: that cell_strain of this grid
    already computed (the budget's own strain at r = 1), or None."""
    if shear is None:
        shear = np.empty((u.shape[0] - 1,) + u.shape[1:])
        with threads_for("cell_strain", shear.size):
            cell_strain(u, v, w, 1, y_periodic, h, z0, shear)
    out = np.empty_like(shear)
    with threads_for("cell_strain", shear.size):
        normal_strain_squared(u, v, w, h, shear, out)
    out *= 0.5
    return out


def horizontal_speeds(u1: np.ndarray, v1: np.ndarray, y_periodic: bool):
    """The horizontal speed sqrt(u^2 + v^2) at the u faces (nx + 1, ny) and at the v
    faces (nx, ny + 1) of one layer, the other component the mean of the four faces
    around (one-sided at the box's ends; across the periodic seam in y)."""
    v_cells = 0.5 * (v1[:, :-1] + v1[:, 1:])  # (nx, ny): v at the cells' y
    v_at_u = np.concatenate([v_cells[:1], 0.5 * (v_cells[:-1] + v_cells[1:]), v_cells[-1:]])
    u_cells = 0.5 * (u1[:-1] + u1[1:])  # (nx, ny): u at the cells' x
    inner = 0.5 * (u_cells[:, :-1] + u_cells[:, 1:])
    if y_periodic:
        seam = 0.5 * (u_cells[:, -1:] + u_cells[:, :1])
        u_at_v = np.concatenate([seam, inner, seam], axis=1)
    else:
        u_at_v = np.concatenate([u_cells[:, :1], inner, u_cells[:, -1:]], axis=1)
    return np.hypot(u1, v_at_u), np.hypot(u_at_v, v1)


class SubgridClosure:
    """Steps 1-6 of the module docstring for one FlipWind (read at each call: its grid,
    particles, mean wind and budget parameters)."""

    def __init__(self, params: ClosureParameters, surface_layer: bool):
        self.params = params
        #: the ground's wall stress and the sky's (log profiles; `wind.ground_drag`)
        self.surface_layer = surface_layer
        self.last_substeps = 0  #: diffusion substeps of the last momentum step

    # --- 1. eddy viscosity ---------------------------------------------------------------
    def viscosity(self, flip, t: float) -> np.ndarray:
        """(nx, ny, nz) m^2/s: nu_t at the cell centres."""
        out = np.empty(flip.shape)
        p = flip.params.tke
        if p is None:  # the approaching surface layer's kappa u* (z - d)
            profile = flip.mean_wind.profile
            ustar = friction_velocity(profile, flip.mean_wind.speed(t))
            if ustar == 0.0:
                out[:] = 0.0
                return out
            z = flip._cell_z - flip.origin[2]
            height = np.maximum(z - profile.displacement_height, profile.roughness_length)
            out[:] = (VON_KARMAN * ustar * height)[None, None, :]
            return out
        cells = flip.cell_tke()
        q = full_strain_sq(flip.u, flip.v, flip.w, flip.h, flip.y_periodic, self.wall_z0(flip))
        with threads_for("eddy_viscosity", q.size):
            eddy_viscosity(
                np.ascontiguousarray(cells[..., 0]), np.ascontiguousarray(cells[..., 1]), q,
                p.c_mu, out,
            )  # fmt: skip
        return out

    def wall_z0(self, flip) -> float:
        """The rough ground's z0 (m) where the surface layer's wall acts, else 0."""
        profile = flip.mean_wind.profile
        if self.surface_layer and profile.kind == "log":
            return float(profile.roughness_length)
        return 0.0

    # --- 2, 3. the resolved momentum ------------------------------------------------------
    def surface_stresses(self, flip, t: float, dt: float) -> None:
        """Step 3: the ground's wall stress on the first layer of u and v faces
        (implicit: u / (1 + dt C |U_h| / h), C = (kappa / ln(z1 / z0))^2, |U_h| the
        horizontal speed at the face, `horizontal_speeds`), and the sky's u*^2 into the
        top layer of u faces. Log profiles only. (With |u| and |v| apart, a wind at 45
        degrees felt sqrt(2) times too little stress.)"""
        profile = flip.mean_wind.profile
        if not self.surface_layer or profile.kind != "log":
            return
        h = flip.h
        z1 = float(flip._cell_z[0] - flip.origin[2])
        # the first cell must lie above the roughness: under a canopy (z1 < e z0) the
        # wall law is held at ln = 1, a rough ground below slow air
        log_factor = max(math.log(z1 / profile.roughness_length), 1.0)
        c = (VON_KARMAN / log_factor) ** 2
        speed_u, speed_v = horizontal_speeds(flip.u[:, :, 0], flip.v[:, :, 0], flip.y_periodic)
        flip.u[:, :, 0] /= 1.0 + dt * c * speed_u / h
        flip.v[:, :, 0] /= 1.0 + dt * c * speed_v / h
        ustar = friction_velocity(profile, flip.mean_wind.speed(t))
        flip.u[1:, :, -1] += dt * ustar**2 / h

    def diffuse_momentum(self, flip, nu: np.ndarray, dt: float) -> None:
        """Step 2: dt of d q / dt = div(nu grad q) on u, v and w (free faces)."""
        n = substeps(dt, flip.h, float(nu.max()))
        self.last_substeps = n
        if float(nu.max()) <= 0.0:
            return
        scale = dt / n / flip.h**2
        log_wall = self.wall_z0(flip) > 0.0
        for c, grid in enumerate((flip.u, flip.v, flip.w)):
            between = [
                np.ascontiguousarray(pair_viscosity(nu, c, d, flip.y_periodic, log_wall))
                for d in range(3)
            ]
            with threads_for("closure_cells", grid.size):
                diffuse_faces(grid, *between, c, flip.y_periodic, scale, n, np.empty_like(grid))

    # --- 4, 5, 6. k and eps -------------------------------------------------------------
    def close_tke(self, flip, nu: np.ndarray, dt: float, log_layer: bool, canopy) -> None:
        """Steps 4-6 on the particles' k and eps over dt: the cells' ratio of the
        transport (`transport_ratio`), the canopy's sources (canopy: the last exchange's
        (points, force, speed) for `canopy_rates`, or None) and the length limit, applied
        in one pass over the particles (`kernels.closure.close_particle_tke`: the same
        bits as the three passes in turn, issue 34); in the sorted layout the pass also
        gives the cells' means the segments' samples and the next step's viscosity read
        (`FlipWind.keep_cell_tke`)."""
        p, q = flip.params.tke, self.params
        ratio = self.transport_ratio(flip, nu, dt, log_layer)
        flip.forget_cell_tke()  # the particles' tke changes below
        if canopy is None:
            wake = sink = np.zeros((1, 1, 1))
            canopy_length = np.full((1, 1, 1), np.inf)
        else:
            wake, sink, canopy_length = self.canopy_rates(flip, *canopy)
        profile = flip.mean_wind.profile
        wall = self.surface_layer and profile.kind == "log"
        kappa = VON_KARMAN if wall else 0.0
        z0 = profile.roughness_length if wall else 0.0
        constants = (p.k_floor, p.eps_floor, wake, sink, dt, q.c_eps4, q.c_eps5,
                     float(flip.origin[2]), z0, q.max_length_scale, p.c_mu, kappa,
                     canopy_length)  # fmt: skip
        if flip.cell_ordered:  # the cells' means after it come with it
            means = np.empty(flip.shape + (2,))
            with threads_for("close_particle_tke", flip.particle_count):
                close_particle_tke_slabs(
                    flip.position, flip.tke, flip.slab_start, flip.origin, flip.h, ratio,
                    *constants, means,
                )  # fmt: skip
            flip.keep_cell_tke(means)
            return
        with threads_for("close_particle_tke", flip.particle_count):
            close_particle_tke(flip.position, flip.tke, flip.origin, flip.h, ratio, *constants)

    def transport_ratio(self, flip, nu: np.ndarray, dt: float, log_layer: bool) -> np.ndarray:
        """Step 4: diffusion of the cells' k and eps over dt; returns the ratio (nx, ny,
        nz, 2) of the cells' new values to their old, which each particle's k and eps
        take (positive, and the cell mean is the grid's). log_layer: the sky's ghost eps
        follows eps ~ 1/z (Richards & Hoxey's equilibrium flux); otherwise no flux."""
        q = self.params
        cells = flip.cell_tke()
        before = cells.copy()
        z_top = float(flip._cell_z[-1] - flip.origin[2])
        eps_ratio = z_top / (z_top + flip.h) if log_layer else 1.0
        for index, sigma, top in ((0, q.sigma_k, 1.0), (1, q.sigma_eps, eps_ratio)):
            field = np.ascontiguousarray(cells[..., index])
            diffuse_cells(field, nu / sigma, dt, flip.h, flip.y_periodic, top)
            cells[..., index] = field
        return cells / before

    def canopy_rates(self, flip, at: np.ndarray, force: np.ndarray, speed: np.ndarray):
        """Step 5's rates: the drag points at `at` (P, 3) m of the last exchange, with
        the drag |F| (P,) N the branches took there over the step and the air's speed
        |u| (P,) m/s, binned to their cells per unit mass of air: the wake production
        W = beta_p sum |F| |u| / (rho V) (m^2/s^3) and the shortcut R = beta_d sum |F| /
        |u| / (rho V) (1/s), and the canopy's mixing length per cell for step 6 (m,
        `canopy_mixing_length`); each (nx, ny, nz)."""
        q = self.params
        with np.errstate(divide="ignore", invalid="ignore"):
            per_speed = np.where(speed > 0.0, force / speed, 0.0)
            per_speed2 = np.where(speed > 0.0, force / speed**2, 0.0)
        wake, rate, density = self.cell_sums(flip, at, (force * speed, per_speed, per_speed2))
        return q.beta_p * wake, q.beta_d * rate, canopy_mixing_length(density)

    @staticmethod
    def cell_sums(flip, at: np.ndarray, values: tuple) -> list:
        """Each of values (P,) summed over the points at (P, 3) m in their cells, per
        unit mass of the cell's air: [(nx, ny, nz)], the unit of the value per kg."""
        nx, ny, nz = flip.shape
        index = np.floor((at - flip.origin) / flip.h).astype(np.int64)
        np.clip(index, 0, np.array(flip.shape) - 1, out=index)
        cell = (index[:, 0] * ny + index[:, 1]) * nz + index[:, 2]
        mass = AIR_DENSITY * flip.h**3
        size = nx * ny * nz
        return [
            np.bincount(cell, weights=v, minlength=size).reshape(flip.shape) / mass for v in values
        ]
