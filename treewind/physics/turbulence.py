"""The tke budget: aeolian k-epsilon on the wind particles, arboreal tke on the branch
segments [Selino 2011, §3.1; DESIGN §1 stages 4 and 6]. Kernels and equations:
`treewind.kernels.turbulence`.

Aeolian (per particle, every wind step): the strain sum Q = sum_{i != j} S_ij^2 from
the particles (the thesis's six-point sampling) or from the grid, then (k, eps) over
the step in closed form; k and eps never fall below their floors, where they sit
before the wind has met a tree. Arboreal (per segment): the tke a segment holds after
the particles that brought it have gone, decaying by [3.6]; the larger of the two
drives the segment's synthesised wind U = u + alpha sqrt(k) V [§3.2].

Note on the decay exponent: the standard constants give n = 1 / (C_eps2 - 1) = 1.087;
decaying grid turbulence is measured nearer n = 1.2-1.3 (Mohamed & LaRue 1990). The
model keeps the standard constants (those of the thesis); `turbulence.c_eps2` and,
for the segments, `turbulence.arboreal_decay_exponent` change them.
"""

import math
from dataclasses import dataclass

import numpy as np

from treewind.kernels.threads import threads_for
from treewind.kernels.turbulence import (
    advance_arboreal,
    advance_k_eps,
    advance_k_eps_bounded,
    advance_k_eps_bounded_sampled,
    advance_k_eps_bounded_slabs,
    cell_strain,
    particle_cells,
    sample_cells,
    strain_from_particles,
)
from treewind.physics.closure import full_strain_sq
from treewind.state import ArborealState
from treewind.units import VON_KARMAN

#: Production below this fraction of eps counts as none: pure decay [3.6-3.8].
PRODUCTION_THRESHOLD = 1e-6


@dataclass(frozen=True)
class TkeParameters:
    """Plain values of the k-epsilon budget (from the config's `turbulence` section)."""

    c_mu: float
    c_eps1: float
    c_eps2: float
    k_floor: float  #: m^2/s^2
    eps_floor: float  #: m^2/s^3
    strain: str  #: 'grid' | 'particles'
    strain_radius: float  #: sampling distance r, cells
    #: tke of the approaching wind: 'equilibrium' (the neutral surface layer's, with a
    #: log profile) or 'floor' (the thesis: none until the trees make it)
    inflow: str

    @property
    def decay_exponent(self) -> float:
        """n = 1 / (C_eps2 - 1) [Selino 2011, eq. 3.6]."""
        return 1.0 / (self.c_eps2 - 1.0)


def inflow_tke(z: np.ndarray, profile, speed: float, params: TkeParameters) -> np.ndarray:
    """(n, 2): k (m^2/s^2) and eps (m^2/s^3) of the approaching wind at heights z (n,) m.

    'equilibrium' with a log profile: the neutral surface layer in which production
    balances dissipation, k = u*^2 / sqrt(C_mu), eps = u*^3 / (kappa (z - d)), with
    u* = kappa U_ref / ln((z_ref - d) / z0) (Pope 2000, §7.1 and §10.3; the standard
    inflow of k-epsilon wind models). Otherwise (uniform or power profiles, or
    'floor') the floors.
    """
    z = np.asarray(z, dtype=np.float64)
    out = np.empty((len(z), 2))
    out[:, 0], out[:, 1] = params.k_floor, params.eps_floor
    if params.inflow != "equilibrium" or profile.kind != "log" or speed <= 0.0:
        return out
    z0, d = profile.roughness_length, profile.displacement_height
    ustar = VON_KARMAN * speed / math.log((profile.reference_height - d) / z0)
    height = np.maximum(z - d, z0)
    out[:, 0] = np.maximum(ustar**2 / np.sqrt(params.c_mu), params.k_floor)
    out[:, 1] = np.maximum(ustar**3 / (VON_KARMAN * height), params.eps_floor)
    return out


def _strain_radius_cells(params: TkeParameters) -> int:
    """The grid strain's difference radius, whole cells >= 1."""
    return max(1, int(round(params.strain_radius)))


def _cell_strain_field(flip, r: int) -> np.ndarray:
    """(nx, ny, nz) 1/s^2: Q at the cell centres of a FlipWind's grid, differenced over
    +- r cells (`kernels.turbulence.cell_strain`, with the closure's log wall)."""
    cells = np.empty(flip.shape)
    with threads_for("cell_strain", cells.size):
        z0 = flip.closure.wall_z0(flip) if flip.closure is not None else 0.0
        cell_strain(flip.u, flip.v, flip.w, r, flip.y_periodic, flip.h, z0, cells)
    return cells


def particle_strain(flip, params: TkeParameters) -> np.ndarray:
    """(n,) 1/s^2: Q = sum_{i != j} S_ij^2 at each particle of a FlipWind."""
    n = flip.particle_count
    q = np.empty(n)
    nx, ny, nz = flip.shape
    if params.strain == "grid":
        cells = _cell_strain_field(flip, _strain_radius_cells(params))
        with threads_for("sample_cells", n):
            sample_cells(cells, flip.position, flip.origin, flip.h, flip.y_periodic, q)
        return q
    cell_start = np.zeros(nx * ny * nz + 1, dtype=np.int64)
    order = np.empty(n, dtype=np.int64)
    particle_cells(flip.position, flip.origin, flip.h, nx, ny, nz, cell_start, order)
    wrap = ny * flip.h if flip.y_periodic else 0.0
    with threads_for("strain_particles", n):
        strain_from_particles(
            flip.position,
            flip.velocity,
            cell_start,
            order,
            flip.origin,
            flip.h,
            nx,
            ny,
            nz,
            params.strain_radius * flip.h,
            wrap,
            q,
        )
    return q


def advance_aeolian(flip, params: TkeParameters, dt: float) -> None:
    """Stage 4: every particle's (k, eps) over dt, in place in flip.tke (n, 2). With the
    closure (k-epsilon as the sub-grid model), the production's nu_t is bounded as the
    momentum's is, by Durbin's time scale of the full strain at the particle (issue 33:
    before, the budget produced with the unbounded nu_t); without it, the thesis's.

    With the closure and the grid's strain, the particles' two strains are sampled in
    the budget's own pass (`advance_k_eps_bounded_sampled`), and at r = 1 the budget's
    Q cells are the full strain's shear; in the sorted layout the same pass gives the
    cells' mean k and eps, which the closure's transport reads next (issue 34: two
    passes over the particles and one cell_strain fewer, the same bits)."""
    flip.forget_cell_tke()
    if flip.closure is not None:
        z0 = flip.closure.wall_z0(flip)
        if params.strain == "grid":
            r = _strain_radius_cells(params)
            q_cells = _cell_strain_field(flip, r)
            shear = q_cells if r == 1 else None
            strain_cells = full_strain_sq(
                flip.u, flip.v, flip.w, flip.h, flip.y_periodic, z0, shear
            )
            constants = (params.c_mu, params.c_eps1, params.c_eps2, params.k_floor,
                         params.eps_floor, PRODUCTION_THRESHOLD)  # fmt: skip
            if flip.cell_ordered:  # the step's cell means come with it
                means = np.empty(flip.shape + (2,))
                with threads_for("k_eps", flip.particle_count):
                    advance_k_eps_bounded_slabs(
                        flip.tke, q_cells, strain_cells, flip.position, flip.slab_start,
                        flip.origin, flip.h, flip.y_periodic, dt, *constants, means,
                    )  # fmt: skip
                flip.keep_cell_tke(means)
                return
            with threads_for("k_eps", flip.particle_count):
                advance_k_eps_bounded_sampled(
                    flip.tke, q_cells, strain_cells, flip.position, flip.origin, flip.h,
                    flip.y_periodic, dt, *constants,
                )  # fmt: skip
            return
        q = particle_strain(flip, params)
        cells = full_strain_sq(flip.u, flip.v, flip.w, flip.h, flip.y_periodic, z0)
        strain_sq = np.empty(len(q))
        with threads_for("sample_cells", len(q)):
            sample_cells(cells, flip.position, flip.origin, flip.h, flip.y_periodic, strain_sq)
        with threads_for("k_eps", len(q)):
            advance_k_eps_bounded(
                flip.tke, q, strain_sq, dt, params.c_mu, params.c_eps1, params.c_eps2,
                params.k_floor, params.eps_floor, PRODUCTION_THRESHOLD,
            )  # fmt: skip
        return
    q = particle_strain(flip, params)
    with threads_for("k_eps", len(q)):
        advance_k_eps(
            flip.tke,
            q,
            dt,
            params.c_mu,
            params.c_eps1,
            params.c_eps2,
            params.k_floor,
            params.eps_floor,
            PRODUCTION_THRESHOLD,
        )


class ArborealTke:
    """Stage 6: the tke each segment holds, and the tke that drives it.

    state: `ArborealState` (k, eps (m,) m^2/s^2, m^2/s^3); n_arb the decay exponent of
    [3.6] (artist-set; None: the model's n)."""

    def __init__(self, segment_count: int, params: TkeParameters, n_arb: float | None):
        self.params = params
        self.n_arb = params.decay_exponent if n_arb is None else float(n_arb)
        self.state = ArborealState(
            np.full(segment_count, params.k_floor), np.full(segment_count, params.eps_floor)
        )

    def update(self, k_sampled: np.ndarray, eps_sampled: np.ndarray, dt: float) -> np.ndarray:
        """Advance by dt with this step's aeolian samples (m,) (0 or NaN where a segment
        has no particle); returns the driving tke max(k_aeolian, k_arb), (m,) m^2/s^2."""
        p = self.params
        advance_arboreal(
            self.state.k,
            self.state.eps,
            np.nan_to_num(k_sampled, nan=0.0),
            np.nan_to_num(eps_sampled, nan=0.0),
            dt,
            self.n_arb,
            p.k_floor,
            p.eps_floor,
        )
        return self.state.k.copy()
