"""The coarse FLIP wind [DESIGN §1 stages 1 and 3; Zhu & Bridson 2005; Selino 2011, §3].

A MAC grid over the wind box, every cell air (no free surface), and particles carrying
the velocity. One step: particles to grid, boundary faces, save the grid velocity, grid
forces (the branches' reaction; the sub-grid closure of `physics.closure`: eddy
viscosity and the surface layer's stresses; the thesis's optional restorative force,
§3.4), pressure projection by multigrid-preconditioned CG, grid to particles as a
FLIP/PIC blend, RK2 advection, the particle count kept in a band per cell (reseeding
sparse cells with the grid velocity, thinning crowded ones; the inflow column refills
this way), and the particles' k and eps (the budget, then the closure's transport,
canopy sources and length limiter).

Boundaries: inflow at x = 0 with the event's profile, open outflow at x = L (p = 0),
slip ground and sky (w = 0), lateral sides periodic or slip (v = 0).

As a `Wind`, it exchanges with the segments on the grid (`treewind.physics.exchange`):
their drag points sample the faces (the air slowed implicitly by the branches' drag over
the step, two-way), and the branches' reaction over the step is spread back to the same
faces as a body force before the projection.
"""

import json
from dataclasses import dataclass

import numpy as np

from treewind.clock import StageClock
from treewind.kernels.threads import threads_for
from treewind.kernels.transfer import (
    P2G_CHUNKS,
    advect_rk2,
    classify_cells,
    count_cells,
    finish_p2g,
    g2p_advect_sorted,
    grid_to_particles_and_advect,
    grid_to_particles_apic,
    max_abs,
    order_rows_by_cell,
    particles_to_grid,
    particles_to_grid_sorted,
    sample_velocity,
    sort_into_cells,
)
from treewind.kernels.turbulence import (
    cell_mean_tke,
    cell_mean_tke_sorted,
    sample_cell_pairs,
    sample_cells,
)
from treewind.physics.closure import ClosureParameters, SubgridClosure
from treewind.physics.exchange import (
    DragPoints,
    GridExchange,
    norms,
    secant_rate,
    sheltered_faces,
)
from treewind.physics.grid_forces import ground_drag, restore
from treewind.physics.les import DeardorffClosure, inflow_subgrid_energy
from treewind.physics.particles import (
    ParticleStore,
    mark_thinned,
    neighbour_means,
    thin_crowded,
)
from treewind.physics.pressure import Projection
from treewind.physics.turbulence import TkeParameters, advance_aeolian, inflow_tke
from treewind.physics.wind import MeanWind, Wind, WindSample
from treewind.state import FlipState


@dataclass(frozen=True)
class FlipParameters:
    """Plain values of the FLIP wind (from the config's `domain` and `wind` sections)."""

    origin: tuple  #: (3,) m, lower corner of the box
    size: tuple  #: (3,) m, extent of the box
    cell: float  #: m
    particles_per_cell: int
    lateral: str  #: 'periodic' | 'slip'
    transfer: str  #: 'flip' (FLIP/PIC blend) | 'apic' (affine particle-in-cell)
    flip_ratio: float
    pressure_rtol: float  #: relative residual at which the projection stops
    restoring_time: float  #: s [Selino 2011, §3.4]; inf: no restorative force
    ground_drag: bool  #: the rough ground's wall stress (and the sky's; log profiles only)
    tke: TkeParameters | None  #: aeolian k-epsilon on the particles, or none
    seed: int
    #: k-epsilon as the resolved flow's sub-grid model (`physics.closure`), or None: the
    #: thesis's coarse wind (no eddy viscosity; the ground relaxed toward the log law)
    closure: ClosureParameters | None = None
    #: the projection's preconditioner: 'multigrid' or 'mic0' (`physics.pressure`)
    pressure_solver: str = "multigrid"
    #: the closure's model when `closure` is set: 'rans' (k-epsilon, `physics.closure`)
    #: or 'les' (Deardorff's sub-grid e, `physics.les`; with a turbulent inflow)
    closure_model: str = "rans"
    #: 'sorted': float32 particles kept in cell order, P2G in slabs three apart, G2P with
    #: shared stencils (`kernels.transfer`); 'chunked': the first release's float64
    #: particles in arrival order and P2G into private copies of the grids
    particle_layout: str = "sorted"


PARTICLE_LAYOUTS = ("sorted", "chunked")

#: A cell with fewer than this times the target particle count is refilled ...
RESEED_BELOW = 0.75
#: ... and one with more than this times the target is thinned.
THIN_ABOVE = 1.5


class FlipWind(Wind):
    """Grid and particles of the wind box, and the step that advances them.

    u (nx+1, ny, nz), v (nx, ny+1, nz), w (nx, ny, nz+1): face velocities, m/s
    position (n, 3) m, velocity (n, 3) m/s: particles
    pressure (nx, ny, nz): the last projection's s = dt p / (rho h), warm start

    mean_wind: the event's mean wind (the inflow); points: the segments' drag points
    (None: a box without trees, sampled at the segments' mid-points); drag: the drag law
    of the segments (`SegmentDrag` or `PorousDrag`: its `linearised`), needed when
    two_way; two_way: the trees slow the air; clock: where the step's stages are timed
    (shared with the frame loop).

    momentum_lost: (3,) kg m/s, the free faces' momentum the exchange's body force has
    taken from the air since the start (the branches' gain, `physics.exchange`).
    """

    def __init__(
        self,
        params: FlipParameters,
        mean_wind: MeanWind,
        points: DragPoints | None = None,
        drag=None,
        two_way: bool = False,
        clock: StageClock | None = None,
        t: float = 0.0,
        inflow=None,
    ):
        self.params = params
        self.mean_wind = mean_wind
        self.turbulent_inflow = inflow
        self.points = points
        self.drag = drag
        self.two_way = two_way
        if two_way and (points is None or drag is None):
            raise ValueError("a two-way FlipWind needs the segments' drag points and drag law")
        self.clock = clock if clock is not None else StageClock()
        self.has_budget = params.tke is not None
        if params.closure_model not in ("rans", "les"):
            raise ValueError(f"unknown closure {params.closure_model!r}; 'rans' or 'les'")
        self.les = params.closure is not None and params.closure_model == "les"
        if self.les and params.tke is None:
            raise ValueError(
                "the LES closure carries the sub-grid e on the particles: it needs tke"
            )
        closure_type = DeardorffClosure if self.les else SubgridClosure
        self.closure = (
            closure_type(params.closure, params.ground_drag) if params.closure is not None else None
        )
        # the last exchange's drag points and their sheltered wind (P, 3), for the
        # canopy sources of the closure
        self.canopy_points = None
        self._point_wind = None
        h = params.cell
        self.h = h
        self.origin = np.asarray(params.origin, dtype=np.float64)
        self.shape = tuple(max(2, int(round(s / h))) for s in params.size)
        nx, ny, nz = self.shape
        self.y_periodic = params.lateral == "periodic"
        if params.transfer not in ("flip", "apic"):
            raise ValueError(f"unknown transfer {params.transfer!r}; 'flip' or 'apic'")
        self.apic = params.transfer == "apic"
        if params.particle_layout not in PARTICLE_LAYOUTS:
            raise ValueError(
                f"unknown particle layout {params.particle_layout!r}; one of {PARTICLE_LAYOUTS}"
            )
        self.sorted = params.particle_layout == "sorted"
        self.u = np.zeros((nx + 1, ny, nz))
        self.v = np.zeros((nx, ny + 1, nz))
        self.w = np.zeros((nx, ny, nz + 1))
        self._cell_ordered = False  # the sorted layout's rows are in cell order (after a sort)
        # `cell_tke` kept from the end of a step until the particles next change (the
        # segments' samples, the next step's viscosity and the slices read the same
        # particles); None: not computed since
        self._cell_tke_kept = None
        self._keep_cell_tke = False  # only between steps: inside one, the tke changes
        self._hi = self.origin + np.array(self.shape) * h  # (3,) m, the box's far corner
        self._moved_cells = None  # (n,) int32: the sorted G2P's cells of the moved particles
        if self.sorted:
            # P2G's weighted sums and weights, (*face grid, 2) each; slab_start (nx + 1,):
            # the first particle row of each x slab of cells in the stored order
            self._sums = tuple(np.zeros(g.shape + (2,)) for g in (self.u, self.v, self.w))
            self._p2g_private = np.zeros((0, 0))
            self.slab_start = np.zeros(nx + 1, dtype=np.int64)
        else:
            self._weights = tuple(np.zeros_like(g) for g in (self.u, self.v, self.w))
            # P2G's private copies of the face grids (values and weights), one per chunk
            faces = self.u.size + self.v.size + self.w.size
            self._p2g_private = np.zeros((P2G_CHUNKS, 2 * faces))
        self.projection = Projection(
            self.shape, self.y_periodic, params.pressure_rtol, params.pressure_solver
        )
        self.grid_exchange = GridExchange(self.origin, h, self.shape, self.y_periodic)
        self._exchange_points = None  # the drag points of the current wind step
        self.momentum_lost = np.zeros(3)
        self.rng = np.random.default_rng(params.seed)
        self._cell_z = self.origin[2] + (np.arange(nz) + 0.5) * h
        if inflow is not None:  # (ny nz, 3) m: the inflow face's u faces, where it is read
            y = self.origin[1] + (np.arange(ny) + 0.5) * h
            yy, zz = np.meshgrid(y, self._cell_z, indexing="ij")
            self._inflow_faces = np.column_stack(
                [np.full(yy.size, self.origin[0]), yy.ravel(), zz.ravel()]
            )
        # fill the box: jittered particles with the inflow profile, and the grid from them
        fields = {"position": (3,), "velocity": (3,)}
        if self.apic:
            fields["affine"] = (3, 3)
        if params.tke is not None:
            fields["tke"] = (2,)
        cells = nx * ny * nz
        # 10% spare: the count per cell moves within the band without regrowing buffers
        dtypes = {"position": np.float32, "velocity": np.float32} if self.sorted else None
        self.particles = ParticleStore(
            fields, capacity=int(1.1 * cells * params.particles_per_cell), dtypes=dtypes
        )
        for first in range(0, cells, 1 << 12):  # in chunks: small temporaries
            chunk = np.arange(first, min(first + (1 << 12), cells))
            position, velocity = self._seed_cells(chunk, params.particles_per_cell, t)
            self._append(position, velocity, self._inflow_tke(position[:, 2], t))
        if self.sorted:
            self._sort_by_cell()
        self._to_grid()
        self._boundaries(t)

    # --- helpers --------------------------------------------------------------------
    @property
    def particle_count(self) -> int:
        return self.particles.count

    @property
    def position(self) -> np.ndarray:
        """(n, 3) m, a view of the live particles."""
        return self.particles["position"]

    @property
    def velocity(self) -> np.ndarray:
        """(n, 3) m/s, a view of the live particles."""
        return self.particles["velocity"]

    @property
    def affine(self) -> np.ndarray:
        """(n, 3, 3) 1/s, the APIC velocity gradients, or (0, 3, 3) without APIC."""
        return self.particles["affine"] if self.apic else np.zeros((0, 3, 3))

    @property
    def tke(self) -> np.ndarray:
        """(n, 2): each particle's k (m^2/s^2) and epsilon (m^2/s^3), or (0, 2) without
        the k-epsilon budget."""
        return self.particles["tke"] if self.params.tke is not None else np.zeros((0, 2))

    def _inflow_tke(self, z: np.ndarray, t: float):
        """(n, 2) k and eps of the approaching wind at heights z, or None without tke."""
        if self.params.tke is None:
            return None
        if self.les:
            cut = 0.0 if self.turbulent_inflow is None else self.turbulent_inflow.subgrid_energy(t)
            return inflow_subgrid_energy(
                z - self.origin[2], self.mean_wind.profile, self.mean_wind.speed(t),
                self.params.tke, self.h, cut,
            )  # fmt: skip
        return inflow_tke(
            z - self.origin[2], self.mean_wind.profile, self.mean_wind.speed(t), self.params.tke
        )

    def _append(self, position: np.ndarray, velocity: np.ndarray, tke=None) -> None:
        """New particles (APIC ones start without a velocity gradient; tke (m, 2), or
        the floors when not given)."""
        self._cell_ordered = False
        self.forget_cell_tke()
        fields = {"position": position, "velocity": velocity}
        if self.apic:
            fields["affine"] = np.zeros((len(position), 3, 3))
        if self.params.tke is not None:
            if tke is None:
                floor = (self.params.tke.k_floor, self.params.tke.eps_floor)
                tke = np.tile(np.array(floor), (len(position), 1))
            fields["tke"] = tke
        self.particles.append(**fields)

    def cell_tke(self) -> np.ndarray:
        """(nx, ny, nz, 2): mean k and epsilon of the particles in each cell (the
        floors in an empty cell), for the segments' samples, slices and diagnostics."""
        p = self.params.tke
        if p is None:
            raise ValueError("this wind carries no tke (turbulence off)")
        if self._cell_tke_kept is not None:
            return self._cell_tke_kept.copy()
        out = np.empty(self.shape + (2,))
        if self.cell_ordered:
            with threads_for("cell_mean_tke", self.particle_count):
                cell_mean_tke_sorted(
                    self.position, self.tke, self.slab_start, self.origin, self.h,
                    p.k_floor, p.eps_floor, out,
                )  # fmt: skip
        else:
            cell_mean_tke(self.position, self.tke, self.origin, self.h, p.k_floor, p.eps_floor, out)
        if self._keep_cell_tke:
            self._cell_tke_kept = out.copy()
        return out

    @property
    def cell_ordered(self) -> bool:
        """The rows are in cell order, slab_start set (the sorted layout, after a sort)."""
        return self.sorted and self._cell_ordered

    def keep_cell_tke(self, cells: np.ndarray) -> None:
        """cells (nx, ny, nz, 2): `cell_tke` of the particles as they are now (computed
        with a kernel that changed them): `cell_tke` returns it until they change."""
        self._cell_tke_kept = cells

    def forget_cell_tke(self) -> None:
        """The particles (or their tke) are about to change: `cell_tke` computes again,
        and keeps nothing until the next step ends. Everything that changes them calls
        it (the step, `load_state`, the tke budget's and the closure's stages)."""
        self._cell_tke_kept = None
        self._keep_cell_tke = False

    def state(self) -> FlipState:
        """Everything a checkpoint needs to continue the wind bit for bit."""
        rng = json.dumps(self.rng.bit_generator.state).encode()
        return FlipState(
            position=self.position.copy(),
            velocity=self.velocity.copy(),
            affine=self.affine.copy(),
            tke=self.tke.copy(),
            u=self.u.copy(),
            v=self.v.copy(),
            w=self.w.copy(),
            pressure=self.projection.pressure.copy(),
            rng=np.frombuffer(rng, dtype=np.uint8),
            momentum_lost=self.momentum_lost.copy(),
        )

    def load_state(self, state: FlipState) -> None:
        """Inverse of `state`."""
        fields = {"position": state.position, "velocity": state.velocity}
        if self.apic:
            fields["affine"] = state.affine
        if self.params.tke is not None:
            fields["tke"] = state.tke
        self.forget_cell_tke()
        self.particles.replace(**fields)
        if self.sorted:
            self._sort_by_cell()  # the saved order already is: the identity
        self.u[:], self.v[:], self.w[:] = state.u, state.v, state.w
        self.projection.pressure[:] = state.pressure
        self.rng.bit_generator.state = json.loads(bytes(state.rng).decode())
        self.momentum_lost[:] = state.momentum_lost

    def inflow(self, z: np.ndarray, t: float) -> np.ndarray:
        """(n, 3) m/s: the event's mean wind at heights z."""
        points = np.zeros((len(z), 3))
        points[:, 2] = z
        return self.mean_wind.velocity(points, t)

    def _seed_cells(self, cells: np.ndarray, per_cell: int, t: float):
        nx, ny, nz = self.shape
        cells = np.repeat(cells, per_cell)
        i, rem = np.divmod(cells, ny * nz)
        j, k = np.divmod(rem, nz)
        jitter = self.rng.random((len(cells), 3))
        position = self.origin + (np.column_stack([i, j, k]) + jitter) * self.h
        return position, self._approaching(position, t)

    def _approaching(self, position: np.ndarray, t: float) -> np.ndarray:
        """(n, 3) m/s: the approaching wind at positions (n, 3) m at time t: the inflow
        profile as the grid holds it (its values at the cell-centre heights, linear
        between them and constant below the first and above the last: the trilinear
        sampling of the faces; point values of a log law near z0 would put particles
        far slower than the first face into the bottom cells), and the turbulent
        inflow's gusts there when there is one (Taylor's frozen box: the air that
        reaches `position` by t)."""
        profile = self.inflow(self._cell_z, t)
        velocity = np.column_stack(
            [np.interp(position[:, 2], self._cell_z, profile[:, c]) for c in range(3)]
        )
        if self.turbulent_inflow is not None:
            velocity += self.turbulent_inflow.velocity(position, t)
        return velocity

    def cfl_dt(self, cfl: float) -> float:
        """Largest step moving nothing more than `cfl` cells, s (grid and particles)."""
        particles = 0.0
        if self.particle_count:
            with threads_for("max_abs", self.particle_count):
                particles = float(max_abs(self.velocity, np.empty(P2G_CHUNKS)))
        speed = max(
            np.abs(self.u).max(), np.abs(self.v).max(), np.abs(self.w).max(), particles, 1e-6
        )
        return cfl * self.h / speed

    def divergence(self) -> np.ndarray:
        """(nx, ny, nz) 1/s, the grid's divergence."""
        return self.projection.divergence(self.u, self.v, self.w) / self.h

    # --- stages -----------------------------------------------------------------------
    def _boundaries(self, t: float) -> None:
        """Fixed faces: inflow profile at x = 0, slip ground and sky, slip or periodic y."""
        nx, ny, nz = self.shape
        if self.turbulent_inflow is None:
            self.u[0, :, :] = self.inflow(self._cell_z, t)[:, 0][None, :]
        else:
            gusts = self.turbulent_inflow.velocity(self._inflow_faces, t)[:, 0]
            mean = self.inflow(self._cell_z, t)[:, 0][None, :]
            self.u[0, :, :] = mean + gusts.reshape(ny, nz)
        self.w[:, :, 0] = 0.0
        self.w[:, :, nz] = 0.0
        if self.y_periodic:
            self.v[:, ny, :] = self.v[:, 0, :]
        else:
            self.v[:, 0, :] = 0.0
            self.v[:, ny, :] = 0.0

    def project(self) -> None:
        """Make the grid divergence-free [Bridson 2015, ch. 5] (preconditioned CG, warm
        start: `physics.pressure`)."""
        self.projection(self.u, self.v, self.w)

    def _sort_by_cell(self) -> None:
        """Put the particles in cell order (the sorted layout) and set slab_start."""
        cell_of = np.empty(self.particle_count, dtype=np.int32)
        with threads_for("sort_cells", len(cell_of)):
            classify_cells(
                self.position, self.origin, self._hi, self.y_periodic, 1e-6 * self.h, self.origin,
                self.h, self.shape, cell_of,
            )  # fmt: skip
        self._reorder(cell_of)

    def _reorder(self, cell_of: np.ndarray) -> None:
        """The store's rows with cell_of (rows,) >= 0, in cell order and within a cell in
        row order; the others dropped; the slabs' first rows set."""
        nx, ny, nz = self.shape
        cells = nx * ny * nz
        chunk_counts = np.empty((P2G_CHUNKS, cells), dtype=np.int64)
        order = np.empty(len(cell_of), dtype=np.int32)
        cell_start = np.empty(cells + 1, dtype=np.int64)
        with threads_for("sort_cells", len(cell_of)):
            count_cells(cell_of, chunk_counts)
            kept = order_rows_by_cell(cell_of, order, cell_start, chunk_counts)
        with threads_for("gather_rows", kept):
            self.particles.reorder(order[:kept])
        self.slab_start[:] = cell_start[:: ny * nz]
        self._cell_ordered = True

    def _keep_particles(self, t: float) -> None:
        """Delete particles past the outflow; wrap or clamp y; clamp z; keep the count
        per cell in [reseed_below, thin_above] x target; in the sorted layout, leave
        the particles in cell order."""
        if self.sorted:
            self._keep_sorted(t)
            return
        p, h = self.params, self.h
        lo = self.origin
        hi = self.origin + np.array(self.shape) * h
        n = self.particle_count
        source = np.empty(n, dtype=np.int64)
        cell_of = np.empty(n, dtype=np.int64)
        counts = np.zeros(self.shape, dtype=np.int64)
        kept = sort_into_cells(
            self.position, lo, hi, self.y_periodic, 1e-6 * h, self.origin, h, source,
            counts, cell_of,
        )  # fmt: skip
        source, cell_of = source[:kept], cell_of[:kept]
        target = p.particles_per_cell
        flat = counts.ravel()
        # thin crowded cells: keep `target` of each, chosen at random
        crowded = np.flatnonzero(flat > THIN_ABOVE * target)
        if crowded.size:
            keep = thin_crowded(cell_of, crowded, flat.size, target, self.rng)
            source, cell_of = source[keep], cell_of[keep]
        self.particles.keep(source)
        # refill sparse cells with the grid velocity
        self._reseed(flat, cell_of, self.tke, t)

    def _keep_sorted(self, t: float) -> None:
        """`_keep_particles` in the sorted layout, with the same choices (the same
        random numbers, the same particles kept and made): every particle's cell in one
        parallel pass (-1 for those leaving), crowded cells thinned by marking, the new
        particles appended, then one counting sort of the rows by cell."""
        p, h = self.params, self.h
        cells = int(np.prod(self.shape))
        n = self.particle_count
        cell_of = self._moved_cells  # the G2P's classification of the moved particles
        self._moved_cells = None
        chunk_counts = np.empty((P2G_CHUNKS, cells), dtype=np.int64)
        with threads_for("sort_cells", n):
            if cell_of is None or len(cell_of) != n:
                cell_of = np.empty(n, dtype=np.int32)
                classify_cells(
                    self.position, self.origin, self._hi, self.y_periodic, 1e-6 * h,
                    self.origin, h, self.shape, cell_of,
                )  # fmt: skip
            flat = count_cells(cell_of, chunk_counts)
        target = p.particles_per_cell
        crowded = flat > THIN_ABOVE * target
        if crowded.any():
            # one draw per row of a crowded cell, as `thin_crowded` draws them
            draws = self.rng.random(int(flat[crowded].sum()))
            mark_thinned(cell_of, crowded, draws, target)
        # the neighbour means of the reseeding skip the rows marked -1
        new_cells = self._reseed(flat, cell_of, self.tke if p.tke is not None else None, t)
        # the kept rows and the new ones (appended after row n), in cell order
        self._reorder(np.concatenate([cell_of, new_cells.astype(np.int32)]))

    def _reseed(self, flat, cell_of, kept_tke, t: float) -> np.ndarray:
        """Append particles to the cells below the band (flat (cells,): their counts),
        with the grid velocity and, with tke, the neighbour means of the particles'
        kept_tke (n, 2) in their cells cell_of (n,) (< 0: not kept); returns the new
        particles' cells."""
        p, h = self.params, self.h
        nx, ny, nz = self.shape
        target = p.particles_per_cell
        sparse = np.flatnonzero(flat < RESEED_BELOW * target)
        if not sparse.size:
            return np.zeros(0, dtype=np.int64)
        missing = target - flat[sparse]
        cells = np.repeat(sparse, missing)
        i, rem = np.divmod(cells, ny * nz)
        j, k = np.divmod(rem, nz)
        new = self.origin + (np.column_stack([i, j, k]) + self.rng.random((len(cells), 3))) * h
        vel = np.empty_like(new)
        with threads_for("sample_velocity", len(new)):
            sample_velocity(self.u, self.v, self.w, new, self.origin, h, self.y_periodic, vel)
        entering = i == 0
        if self.turbulent_inflow is not None:
            # the inflow column's new air is the approaching wind's, gusts (u, v, w) and
            # all: they enter with it (the grid there holds only what P2G left)
            vel[entering] = self._approaching(new[entering], t)
        tke = None
        if p.tke is not None:
            # from the neighbours; in the inflow column, the approaching wind's
            floors = (p.tke.k_floor, p.tke.eps_floor)
            tke = neighbour_means(kept_tke, cell_of, cells, self.shape, self.y_periodic, floors)
            tke[entering] = self._inflow_tke(new[entering, 2], t)
        self._append(new, vel, tke)
        return cells

    def grid_velocity(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) m/s: the grid velocity at points (n, 3) m."""
        out = np.empty((len(points), 3))
        with threads_for("sample_velocity", len(out)):
            sample_velocity(
                self.u,
                self.v,
                self.w,
                np.ascontiguousarray(points, dtype=np.float64),
                self.origin,
                self.h,
                self.y_periodic,
                out,
            )
        return out

    # --- as a Wind (stages 2 and 5 on the grid) ---------------------------------------
    def exchange(self, segments, t: float, dt: float) -> WindSample:
        """The mean wind, k and eps at each segment: the mean over its drag points of
        the faces (and the cells' k and eps) by the exchange stencil. Two-way, the faces
        are first slowed implicitly by the segments' drag over dt (step 1 of
        `physics.exchange`); the points are kept for the reaction `step` spreads."""
        m = len(segments.mid)
        if self.points is None:
            velocity = self.grid_velocity(segments.mid)
            if not self.has_budget:
                return WindSample(velocity, np.zeros(m), np.zeros(m))
            tke = self._sample_tke(np.ascontiguousarray(segments.mid))
            return WindSample(velocity, tke[:, 0], tke[:, 1])
        points, ex = self.points, self.grid_exchange
        at = points.positions(segments)
        velocity = points.segment_mean(ex.sample(self.u, self.v, self.w, at))
        if self.two_way:
            force, _ = self.drag.linearised(velocity, segments)
            rate = secant_rate(force, velocity - segments.velocity)
            spread_force, spread_rate = ex.spread_pair(
                at, points.per_point(force), points.per_point(rate)
            )
            sheltered = [
                sheltered_faces(grid, g, r, dt, ex.cell_mass)
                for grid, g, r in zip(
                    (self.u, self.v, self.w), spread_force, spread_rate, strict=True
                )
            ]
            point_wind = ex.sample(*sheltered, at)
            velocity = points.segment_mean(point_wind)
            self._exchange_points = at
            self._point_wind = point_wind
        if not self.has_budget:
            return WindSample(velocity, np.zeros(m), np.zeros(m))
        tke = points.segment_mean(self._sample_tke(at))
        return WindSample(velocity, tke[:, 0], tke[:, 1])

    def _sample_tke(self, points: np.ndarray) -> np.ndarray:
        """(P, 2): the cells' mean k and eps at points (P, 3) m (trilinear between the
        cell centres)."""
        out = np.empty((len(points), 2))
        with threads_for("sample_cells", len(points)):
            sample_cell_pairs(self.cell_tke(), points, self.origin, self.h, self.y_periodic, out)
        return out

    def _apply_reaction(self, reaction: np.ndarray, dt: float) -> None:
        """Step 3 of `physics.exchange`: the branches' reaction (m, 3) N over dt, spread
        to the faces from the wind step's drag points and taken from the air."""
        ex, at = self.grid_exchange, self._exchange_points
        before = ex.momentum(self.u, self.v, self.w)
        per_point = self.points.per_point(reaction)
        spread = ex.spread(at, per_point)
        for grid, g in zip((self.u, self.v, self.w), spread, strict=True):
            grid -= (dt / ex.cell_mass) * g
        self.momentum_lost += before - ex.momentum(self.u, self.v, self.w)
        if self.closure is not None and self.has_budget:
            # for the canopy sources: each point's drag and its air's speed
            self._canopy_force = norms(per_point)
            self._canopy_speed = norms(self._point_wind)
            self.canopy_points = at

    def slice(self, points: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, str]:
        tke = np.zeros((len(points), 2))
        velocity = self.grid_velocity(points)
        if not self.has_budget:
            return velocity, tke, "none"
        cells = self.cell_tke()
        for c in range(2):
            with threads_for("sample_cells", len(points)):
                sample_cells(
                    np.ascontiguousarray(cells[..., c]), points, self.origin, self.h,
                    self.y_periodic, tke[:, c],
                )  # fmt: skip
        return velocity, tke, "budget"

    def peak_speed(self) -> float:
        """The event's peak, and four standard deviations of the inflow's gusts."""
        gusts = 0.0 if self.turbulent_inflow is None else 4.0 * self.turbulent_inflow.box.intensity
        return self.mean_wind.peak_speed() * (1.0 + gusts)

    def memory_bytes(self) -> int:
        """The particles (twice: the step's copies, or the sorted layout's second
        buffers), the grids, P2G's copies and the turbulent inflow's box."""
        grids = self.u.nbytes + self.v.nbytes + self.w.nbytes
        particles = self.particle_count * self.particles.nbytes
        box = 0 if self.turbulent_inflow is None else self.turbulent_inflow.velocity_box.nbytes
        return 2 * particles + 12 * grids + self._p2g_private.nbytes + int(box)

    # --- the step ----------------------------------------------------------------------
    def _to_grid(self) -> None:
        """P2G; faces no particle touches keep their last velocity."""
        if self.sorted:
            with threads_for("p2g", self.particle_count):
                particles_to_grid_sorted(
                    self.position, self.velocity, self.slab_start, self.origin, self.h,
                    self.y_periodic, *self._sums, self.affine,
                )  # fmt: skip
                for sums, grid in zip(self._sums, (self.u, self.v, self.w), strict=True):
                    finish_p2g(sums, grid)
            return
        prev = (self.u.copy(), self.v.copy(), self.w.copy())
        wu, wv, ww = self._weights
        with threads_for("p2g", self.particle_count):
            particles_to_grid(
                self.position,
                self.velocity,
                self.origin,
                self.h,
                self.y_periodic,
                self.u,
                self.v,
                self.w,
                wu,
                wv,
                ww,
                self._p2g_private,
                self.affine,
            )
        for grid, weight, old in zip((self.u, self.v, self.w), self._weights, prev, strict=True):
            empty = weight == 0.0
            grid[empty] = old[empty]

    def step(self, dt: float, t: float, reaction: np.ndarray | None = None) -> None:
        """Advance the wind by dt seconds from time t (DESIGN §1 stage 3); reaction
        (m, 3) N: the mean force the branches took from the air over the step (two-way:
        spread to the faces from the points of the step's `exchange`)."""
        clock = self.clock
        # --- particles to grid (faces without particles keep the last velocity) ---
        self._to_grid()
        self._boundaries(t)
        # --- save the grid velocity for the FLIP difference ---
        saved = (self.u.copy(), self.v.copy(), self.w.copy())
        clock.lap("p2g")
        # --- the branches' reaction (the exchange's body force) ---
        if reaction is not None:
            if self._exchange_points is None:
                raise ValueError("a reaction needs the drag points of this step's exchange")
            self._apply_reaction(reaction, dt)
            self._exchange_points = None
            clock.lap("coupling")
        # --- grid forces: restorative force, the closure (or the ground's drag) ---
        if np.isfinite(self.params.restoring_time):
            restore(self.u, self.inflow(self._cell_z, t)[:, 0], dt, self.params.restoring_time)
        nu = None
        if self.closure is not None:
            nu = self.closure.viscosity(self, t)
            self.closure.surface_stresses(self, t, dt)
            self._boundaries(t + dt)
            self.closure.diffuse_momentum(self, nu, dt)
        elif self.params.ground_drag:
            z1 = float(self._cell_z[0] - self.origin[2])
            target = float(self.inflow(self._cell_z[:1], t)[0, 0])
            ground_drag(self.u, self.mean_wind.profile, z1, target, dt)
        self._boundaries(t + dt)
        clock.lap("forces")
        # --- pressure projection ---
        self.project()
        clock.lap("projection")
        # --- grid to particles (FLIP/PIC blend or APIC), then advection (RK2) ---
        self._cell_ordered = False  # until the reseeding sorts them again
        self.forget_cell_tke()  # the particles move, and their tke changes below
        with threads_for("g2p", self.particle_count):
            self._grid_to_particles_and_advect(saved, dt)
        clock.lap("g2p+advection")
        # --- particle count per cell ---
        self._keep_particles(t + dt)
        clock.lap("reseeding")
        # --- aeolian tke (DESIGN §1 stage 4) ---
        if self.params.tke is not None:
            if self.les:
                self.closure.advance_tke(self, nu, dt)
            else:
                advance_aeolian(self, self.params.tke, dt)
                if self.closure is not None:
                    self._close_tke(nu, dt)
            clock.lap("tke")
        # the particles rest until the next step: the first `cell_tke` is kept
        self._keep_cell_tke = True

    def _close_tke(self, nu: np.ndarray, dt: float) -> None:
        """Steps 4-6 of `physics.closure` on the particles' k and eps."""
        closure, profile = self.closure, self.mean_wind.profile
        log_layer = (
            closure.surface_layer
            and profile.kind == "log"
            and self.params.tke.inflow == "equilibrium"
        )
        canopy = None
        if self.canopy_points is not None:
            canopy = (self.canopy_points, self._canopy_force, self._canopy_speed)
            self.canopy_points = None
        closure.close_tke(self, nu, dt, log_layer, canopy)

    def _grid_to_particles_and_advect(self, saved: tuple, dt: float) -> None:
        """G2P (FLIP/PIC blend from the saved pre-projection grid, or APIC) and RK2
        advection through the new grid velocity."""
        h = self.h
        if self.apic:
            grid_to_particles_apic(
                self.u,
                self.v,
                self.w,
                self.position,
                self.velocity,
                self.affine,
                self.origin,
                h,
                self.y_periodic,
            )
            advect_rk2(
                self.u,
                self.v,
                self.w,
                self.position,
                self.origin,
                h,
                self.y_periodic,
                dt,
                self.velocity,
            )
        elif self.sorted:
            self._moved_cells = np.empty(self.particle_count, dtype=np.int32)
            g2p_advect_sorted(
                self.u, self.v, self.w, *saved, self.position, self.velocity, self.origin, h,
                self.y_periodic, self.params.flip_ratio, dt, self.origin, self._hi, 1e-6 * h,
                self._moved_cells,
            )  # fmt: skip
        else:
            grid_to_particles_and_advect(
                self.u,
                self.v,
                self.w,
                *saved,
                self.position,
                self.velocity,
                self.origin,
                h,
                self.y_periodic,
                self.params.flip_ratio,
                dt,
            )
