"""The plan of a run before it starts (`treewind simulate --dry-run` prints it, run.json
keeps it): frames, substeps, the size of the trees and the wind, memory and output.

The plan is made in two steps, so that nothing big is allocated for a run that cannot
fit:

- `check_run_size(config)` estimates the run from its config alone (`RunSize`): the
  trees' segments and leaves from their parameters or files (nothing grown,
  `scene.estimate_stand_size`), the FLIP particles and grids from `domain:`, the noise
  texture, the frames, the gusts, the cache, checkpoint and slices; it refuses a run
  above `MAX_RUN_SEGMENTS`, `MAX_GUSTS` or the memory limit (`memory_limit`). The
  `Simulation` calls it before building anything.
- `make_plan(sim)` describes the run as set up: its substeps and its real tree counts,
  the rest estimated as above (a `--dry-run` builds the trees, never the wind's
  particles and grids or the noise texture).
"""

import math
import os
from dataclasses import dataclass

import numpy as np

from treewind.errors import TreewindInputError, excerpt

#: Most segments of all the trees of a run: each costs ~2 kB (`SEGMENT_BYTES`: the
#: tree model and the branches' working arrays), so five million are ~10 GB, and a
#: branch substep takes seconds; the 18-tree stand of `configs/stand18.yaml` has ~70,000.
MAX_RUN_SEGMENTS = 5_000_000
#: Most gusts drawn for a run (its length over `wind.gusts.mean_interval`): the gust
#: table is drawn in a Python loop and every wind sample sums over it; 100,000 gusts are
#: a gust every 8 s for nine days of simulated time.
MAX_GUSTS = 100_000
#: Most drag points where the trees meet the wind grid (`physics.exchange.DragPoints`:
#: one per cell length of segment, ~100 B each with the exchange's per-point arrays):
#: 20 million are ~2 GB; the 18-tree stand at 1.6 m cells has ~75,000.
MAX_DRAG_POINTS = 20_000_000
#: Share of the machine's physical memory (os.sysconf) a run may plan to use; the rest
#: is for the operating system, the interpreter, numba's code and the estimate's error.
MEMORY_FRACTION = 0.8
#: Environment variable that sets the memory limit in MB instead (a batch slot smaller
#: than the machine; or more, to let a run swap).
MEMORY_LIMIT_ENV = "TREEWIND_MEMORY_LIMIT_MB"

#: bytes of working memory per segment: the branches' arrays (joints, Newmark, the
#: articulated solve), the implicit drag's jacobians (two: the substep's and the
#: solver's zeros), applied forces and the wind step's impulse, and the tree model
_BRANCH_BYTES = 8 * (4 + 3 + 3 + 3 + 4) * 3 + 8 * (18 + 6 + 6 + 36 + 6 + 18 + 9 + 3 + 6) + 8 * 40
SEGMENT_BYTES = _BRANCH_BYTES + 8 * (9 + 9 + 3 + 3) + 120
#: bytes per leaf while its tree is built and in the run (tree model ~76 B, growth's)
LEAF_BYTES = 300
#: bytes per texel at the peak of building the noise texture (3 components: white noise
#: float64, its spectrum, the filtered spectrum and its inverse complex128)
NOISE_TEXEL_BYTES = 3 * (8 + 16 + 16 + 16)
#: bytes per cell of the coherent sampler's band field while it is made: the field (3
#: float32) and one component's white noise (float64), half-spectrum (complex128 over
#: half the cells) and inverse (float64)
BAND_CELL_BYTES = 12 + 8 + 8 + 8
#: bytes of a cache frame per segment (FRAME_KEYS: rotation 16, base 12, tip 12, tke 4,
#: drag 12) and per tip segment (tip position and wind, 24), per tree (56) and fixed
CACHE_SEGMENT_BYTES, CACHE_TIP_BYTES, CACHE_TREE_BYTES = 16 + 12 + 12 + 4 + 12, 24, 56
#: bytes of the checkpoint per segment: joint rotation, velocity and acceleration
CHECKPOINT_SEGMENT_BYTES = 8 * (4 + 3 + 3)


@dataclass(frozen=True)
class RunSize:
    """The size of a run, estimated from its config (`run_size`). Counts are floats: a
    hostile config may exceed any integer."""

    trees: int
    segments: float  #: of all trees (an upper estimate until they are built)
    leaves: float
    cells: int  #: of the FLIP grid (0: prescribed wind)
    particles: int  #: FLIP particles (0: prescribed wind)
    frames: int
    gusts: float  #: expected number of gusts drawn (0: none)
    memory: dict  #: bytes by part: 'trees', 'particles', 'grids', 'noise', 'inflow'
    checkpoint_bytes: float
    output_bytes: float  #: cache frames and EXR slices of the whole run

    @property
    def memory_bytes(self) -> float:
        return sum(self.memory.values())


@dataclass(frozen=True)
class Plan:
    frames: int
    substeps: int
    dt: float
    trees: int
    segments: int
    leaves: int
    memory_mb: float
    output_mb: float
    wind_model: str
    branch_model: str
    particles: int = 0
    substeps_needed: int = 0
    wind_steps: int = 0  #: FLIP steps per frame (0: prescribed wind)
    noise: str = ""  #: the synthesised turbulence's band and sampling, or why there is none
    inflow: str = "none"  #: the turbulent inflow's box (`physics.inflow.InflowBox.describe`)
    memory_limit_mb: float = 0.0  #: the limit `check_run_size` applies (`memory_limit`)
    checkpoint_mb: float = 0.0  #: one cache/checkpoint.npz

    def describe(self) -> str:
        rows = [
            ("frames", f"{self.frames:,} at {1.0 / (self.dt * self.substeps):g} fps"),
            (
                "substeps per frame",
                f"{self.substeps} (dt = {self.dt * 1e3:.2f} ms)"
                + (
                    f"; {self.substeps_needed} needed, capped by time.max_substeps"
                    if self.substeps_needed > self.substeps
                    else ""
                ),
            ),
            ("trees", f"{self.trees:,}"),
            ("segments", f"{self.segments:,}"),
            ("leaves", f"{self.leaves:,}"),
            (
                "particles",
                "none (prescribed wind)"
                if self.wind_model == "prescribed"
                else f"{self.particles:,} ({self.wind_steps} wind steps per frame)",
            ),
            ("wind / branches", f"{self.wind_model} / {self.branch_model}"),
            ("noise", self.noise),
            ("turbulent inflow", self.inflow),
            (
                "memory (estimate)",
                f"{self.memory_mb:,.0f} MB (limit {self.memory_limit_mb:,.0f} MB)",
            ),
            (
                "output (estimate)",
                f"{self.output_mb:,.0f} MB (and a {self.checkpoint_mb:,.0f} MB checkpoint)",
            ),
        ]
        width = max(len(k) for k, _ in rows)
        return "\n".join(f"  {k:<{width}}  {v}" for k, v in rows)


# --- the size of a run, from its config ----------------------------------------------


def memory_limit() -> tuple[float, str]:
    """(bytes a run may plan to use, where that limit comes from): `MEMORY_LIMIT_ENV` in
    MB when set, else `MEMORY_FRACTION` of the machine's physical memory."""
    text = os.environ.get(MEMORY_LIMIT_ENV)
    if text is not None:
        try:
            mb = float(text)
        except ValueError:
            mb = math.nan
        if not (math.isfinite(mb) and mb > 0):
            raise TreewindInputError(
                f"the environment variable {MEMORY_LIMIT_ENV} is {excerpt(text)}; it must be"
                " a positive number of MB (or unset: a share of the machine's memory)."
            )
        return mb * 2**20, f"{MEMORY_LIMIT_ENV}={text}"
    try:
        physical = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):  # not a POSIX system: 16 GB
        physical = 16 * 2**30
    return (
        MEMORY_FRACTION * physical,
        f"{MEMORY_FRACTION:.0%} of this machine's {physical / 2**20:,.0f} MB;"
        f" {MEMORY_LIMIT_ENV} sets another",
    )


def flip_grid_shape(config) -> tuple[int, int, int]:
    """(nx, ny, nz) cells of the FLIP grid, as `physics.flip.FlipWind` makes it."""
    d = config.domain
    return tuple(max(2, int(round(s / d.cell))) for s in d.size)


def particle_row_bytes(config) -> int:
    """Bytes of one FLIP particle (`FlipWind`'s store): position and velocity (float32
    sorted, float64 chunked), APIC's affine (3, 3) and the budget's k and eps float64."""
    w = config.wind
    row = 2 * 3 * (4 if w.particle_layout == "sorted" else 8)
    row += 9 * 8 if w.transfer == "apic" else 0
    row += 2 * 8 if config.turbulence.enabled else 0
    return row


def run_size(config, frames=None, trees=None) -> RunSize:
    """The size of the run of `config` to frame `frames` (default: the config's).
    `trees`: (count, segments, leaves, tip segments) of the built trees, or None to
    estimate them from the config (`scene.estimate_stand_size`)."""
    from treewind.config import noise_band

    if trees is None:
        from treewind.scene import estimate_stand_size

        count, segments, leaves = estimate_stand_size(config)
        tips = segments
    else:
        count, segments, leaves, tips = trees
    frames = frames or config.time.frame_count
    memory = {"trees": segments * SEGMENT_BYTES + leaves * LEAF_BYTES}
    cells = particles = 0
    checkpoint = segments * CHECKPOINT_SEGMENT_BYTES
    if config.wind.model == "flip":
        nx, ny, nz = flip_grid_shape(config)
        cells = nx * ny * nz
        particles = cells * config.domain.particles_per_cell
        row = particle_row_bytes(config)
        # the store (10% spare), the step's copies or the sorted layout's second buffers,
        # and the sort's two int64 indices a particle
        memory["particles"] = 2 * 1.1 * particles * row + 16 * particles
        faces = (nx + 1) * ny * nz + nx * (ny + 1) * nz + nx * ny * (nz + 1)
        private = 0 if config.wind.particle_layout == "sorted" else 2 * 2 * faces * 8
        memory["grids"] = 12 * 8 * faces + private + 16 * cells
        checkpoint += particles * row + 8 * (faces + cells)
    if config.turbulence.enabled and config.turbulence.alpha > 0 and noise_band(config):
        if config.noise.sampling == "independent":
            memory["noise"] = NOISE_TEXEL_BYTES * config.noise.size**2
        else:  # the band field, made a component at a time (`build_band_field`)
            from treewind.physics.noise import BAND_FIELD_ACROSS

            memory["noise"] = BAND_CELL_BYTES * config.noise.size * BAND_FIELD_ACROSS**2
    from treewind.parameters import inflow_box

    box = inflow_box(config)
    if box is not None:
        memory["inflow"] = box.memory_bytes
    gusts = 0.0
    if config.wind.gusts is not None:
        gusts = frames / config.time.fps / config.wind.gusts.mean_interval
    return RunSize(
        trees=count,
        segments=segments,
        leaves=leaves,
        cells=cells,
        particles=particles,
        frames=frames,
        gusts=gusts,
        memory=memory,
        checkpoint_bytes=checkpoint,
        output_bytes=_output_bytes(config, frames, count, segments, tips, particles),
    )


def _output_bytes(config, frames, trees, segments, tips, particles) -> float:
    """Bytes the run writes: cache frames and EXR slices (u.x u.y u.z k eps a texel)."""
    o = config.output
    out = 0.0
    if o.cache.enabled:
        frame = segments * CACHE_SEGMENT_BYTES + tips * CACHE_TIP_BYTES
        out += (frames // o.cache.every + 1) * (frame + trees * CACHE_TREE_BYTES + 64)
    if o.exr.slices:
        nx, ny, nz = flip_grid_shape(config)
        plane = {"x": ny * nz, "y": nx * nz, "z": nx * ny}
        texels = sum(plane[s.axis] for s in o.exr.slices.values())
        out += (frames // o.exr.every + 1) * texels * 5 * (2 if o.exr.half else 4)
    return out


def drag_point_count(length, cell: float) -> float:
    """Drag points `physics.exchange.DragPoints` puts on segments of `length` (m,) m for
    wind cells of `cell` m: one per cell length, at least one a segment."""
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        per_segment = np.maximum(1.0, np.ceil(np.asarray(length, dtype=np.float64) / cell))
    return float(per_segment.sum())


def check_drag_points(length, cell: float, key: str = "domain.cell") -> float:
    """`drag_point_count`, refused above `MAX_DRAG_POINTS` before the points are made."""
    count = drag_point_count(length, cell)
    if not count <= MAX_DRAG_POINTS:
        raise TreewindInputError(
            f"{key} {cell:g} m puts about {_count(count)} drag points on the trees'"
            f" {float(np.sum(length)):,.1f} m of segments (one per cell length); at most"
            f" {MAX_DRAG_POINTS:,} (`MAX_DRAG_POINTS`). Use a larger {key}."
        )
    return count


def check_frames(frames: int | None) -> None:
    """A frame count asked for (`--frames`) within 1..`MAX_FRAMES` (None: the config's)."""
    from treewind.config.time_domain import MAX_FRAMES

    if frames is not None and not 1 <= frames <= MAX_FRAMES:
        raise TreewindInputError(
            f"--frames {frames:,} is outside 1..{MAX_FRAMES:,} (`MAX_FRAMES`, the longest run)."
        )


def check_run_size(config, frames=None, trees=None) -> RunSize:
    """`run_size`, refused with TreewindInputError when the run is above a bound:
    `MAX_FRAMES` (a `--frames` beyond it), `MAX_RUN_SEGMENTS`, `MAX_GUSTS` or the memory
    limit (`memory_limit`). Each message gives the estimate, the limit and what to lower."""
    check_frames(frames)
    size = run_size(config, frames, trees)
    if size.segments > MAX_RUN_SEGMENTS:
        raise TreewindInputError(
            f"the run's {size.trees:,} trees would have about {_count(size.segments)}"
            f" segments; a run may have at most {MAX_RUN_SEGMENTS:,} (`MAX_RUN_SEGMENTS`:"
            " ~2 kB a segment). Use fewer trees (stand.rows/cols) or smaller ones."
        )
    if size.gusts > MAX_GUSTS:
        g = config.wind.gusts
        raise TreewindInputError(
            f"wind.gusts: a gust every {g.mean_interval:g} s over the run's"
            f" {size.frames / config.time.fps:,.0f} s draws about {_count(size.gusts)} gusts;"
            f" a run may have at most {MAX_GUSTS:,} (`MAX_GUSTS`). Raise"
            " wind.gusts.mean_interval or shorten time.duration."
        )
    limit, source = memory_limit()
    if size.memory_bytes > limit:
        parts = ", ".join(
            f"{name} {bytes_ / 2**20:,.0f} MB" for name, bytes_ in size.memory.items() if bytes_
        )
        what = f"{size.particles:,} FLIP particles, " if size.particles else ""
        raise TreewindInputError(
            f"the run would need about {size.memory_bytes / 2**20:,.0f} MB of memory"
            f" ({what}{_count(size.segments)} segments: {parts}), more than the limit of"
            f" {limit / 2**20:,.0f} MB ({source}). Use a larger domain.cell, fewer"
            " domain.particles_per_cell, a smaller domain.size or fewer trees."
        )
    return size


def _count(x: float) -> str:
    """A count for a message (`weberpenn.count_text`)."""
    from treewind.trees.weberpenn import count_text

    return count_text(x)


# --- the plan of a set-up run ---------------------------------------------------------


def make_plan(sim, frames: int | None = None) -> Plan:
    """The plan of `sim` (a Simulation, set up or `dry_run`) for `frames` frames (default:
    the config's): its trees as built, the rest estimated (`run_size`; the Simulation
    checked the bounds before building anything, `check_run_size`)."""
    f = sim.forest
    leaves = sum(tr.leaf_count for tr in sim.stand.trees)
    trees = (f.tree_count, f.segment_count, leaves, len(sim.tips))
    check_frames(frames)
    size = run_size(sim.config, frames, trees)
    steps = sim.steps
    return Plan(
        frames=size.frames,
        substeps=steps.substeps,
        dt=sim.dt,
        trees=f.tree_count,
        segments=f.segment_count,
        leaves=leaves,
        memory_mb=size.memory_bytes / 2**20,
        output_mb=size.output_bytes / 2**20,
        wind_model=sim.config.wind.model,
        branch_model=sim.config.branches.model,
        particles=size.particles,
        substeps_needed=steps.needed,
        wind_steps=steps.wind_steps,
        noise=_noise_text(sim),
        inflow=_inflow_text(sim.config),
        memory_limit_mb=memory_limit()[0] / 2**20,
        checkpoint_mb=size.checkpoint_bytes / 2**20,
    )


def _inflow_text(config) -> str:
    from treewind.parameters import inflow_box

    box = inflow_box(config)
    if box is None:
        return "none (wind.inflow.model: none)"
    return f"{box.describe()}, {box.memory_bytes / 2**20:,.0f} MB while made"


def _noise_text(sim) -> str:
    c = sim.config
    if not c.turbulence.enabled:
        return "none (turbulence.enabled: false)"
    if sim.noise_band is None:
        return (
            f"none: the grid's cutoff U/(2 cell) is above noise.max_freq {c.noise.max_freq:g} Hz"
            " (the grid resolves the branches' band; set noise.min_freq to force a band)"
        )
    low, high = sim.noise_band
    share = "the sub-grid share of k" if sim.noise_cell is not None else "all of k"
    if c.wind.model == "flip" and c.turbulence.closure == "les":
        share = "the LES closure's sub-grid e"
    return f"{low:.2f}-{high:.2f} Hz, {c.noise.sampling} sampling, carrying {share}"
