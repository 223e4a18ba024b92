"""The frame loop of `treewind simulate` [DESIGN §1, §6, §7].

`Simulation(config, out_dir)` builds the trees, the branches, the wind and the noise
from a validated config; `run()` advances frame by frame, each frame split into
substeps, each substep the stages of DESIGN §1 in order (`substep`), and after each
frame hands it to the scheduled callbacks (`treewind.io.writers`: runaway guard, cache
frame, EXR slices, checkpoint) before starting the next. A crash or Ctrl-C leaves every
completed frame intact; `run(resume=True)` continues from the last checkpoint (written
every `output.checkpoint_interval` s and after the run's last frame), redoes the frames
after it, and gives the same result, bit for bit, as an uninterrupted run.

Two winds fill the same `Wind` contract (`treewind.physics.wind`):
- `wind.model: prescribed`: the event times the profile, one way, with a constant tke;
- `wind.model: flip`: the coarse FLIP wind, two-way coupled on its grid
  (`treewind.physics.exchange`), with the k-epsilon budget on its particles and the
  arboreal tke on the segments.
Either way the segment feels U = u + alpha sqrt(k) V [Selino 2011, §3.2], its drag
implicit in its own motion. Two-way, a wind step samples u at its start, the branch
substeps of the step follow, and the wind then steps with the mean of the forces they
applied taken from the air: the air loses what the branches gain, the synthesised
turbulence's extra drag included.
"""

import json
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from treewind.clock import StageClock
from treewind.config import (
    TreewindConfig,
    dump_resolved,
    event_peak_speed,
    noise_band,
    results_difference,
)
from treewind.errors import TreewindInputError, short
from treewind.guard import RunawayGuard, SimulationError
from treewind.io import cache, writers
from treewind.io.atomic import atomic_path
from treewind.io.run import check_output_folder, write_run_info
from treewind.parameters import (
    branch_parameters,
    drag_parameters,
    flip_parameters,
    inflow_box,
    mean_wind,
    noise_parameters,
    tke_parameters,
)
from treewind.physics.branches import BranchDynamics, build_forest
from treewind.physics.drag import SegmentDrag
from treewind.physics.exchange import DragPoints
from treewind.physics.flip import FlipWind
from treewind.physics.inflow import TurbulentInflow
from treewind.physics.noise import (
    CoherentNoiseSampler,
    NoiseSampler,
    build_band_field,
    build_noise_texture,
    subgrid_tke,
    synthesised_wind,
)
from treewind.physics.substeps import plan_substeps
from treewind.physics.turbulence import ArborealTke
from treewind.physics.wind import PrescribedWind
from treewind.plan import check_drag_points, check_run_size, make_plan
from treewind.scene import build_stand, check_trees_in_domain
from treewind.state import FrameLoads, NoiseState, SimState
from treewind.yamlio import load_yaml_file

__all__ = ["Simulation", "SimulationError"]


class Coupled(NamedTuple):
    """A wind step's exchange, shared by its substeps."""

    velocity: np.ndarray  #: (m, 3) m/s, the mean wind u at the segments
    tke: np.ndarray  #: (m,) m^2/s^2, the tke that drives each segment
    impulse: np.ndarray  #: (m, 3) N s, what the substeps so far applied (two-way)
    start: float  #: s, when the wind step began
    noise_tke: np.ndarray  #: (m,) m^2/s^2, the share of tke the noise carries


class Simulation:
    """One run: trees, branches, wind and noise, and the frame loop."""

    def __init__(
        self, config: TreewindConfig, out_dir: str | Path, tree_progress=None, dry_run=False
    ):
        """Set up the run of a validated `config` writing to `out_dir`; `tree_progress(i,
        n)` is called per tree built. First the run's size is checked from the config
        alone (`plan.check_run_size`: trees, particles, memory, frames, gusts), so that
        nothing big is allocated for a run that cannot fit. `dry_run`: build only what
        the plan needs (the trees, the mean wind, the substeps), never the wind's
        particles and grids or the noise texture (`treewind simulate --dry-run`); such a
        Simulation plans (`plan()`) but cannot run."""
        if not config.trees and config.stand is None:
            raise TreewindInputError(
                "the config has no trees: add a `trees:` list or a `stand:` to simulate."
            )
        self.config, self.out_dir, self.fps = config, Path(out_dir), config.time.fps
        self.clock = StageClock()
        self.size = check_run_size(config)  # before anything big is allocated
        self.dry_run = dry_run
        # sub-seeds: gusts, the noise texture, the noise samplers, the FLIP particles
        seeds = np.random.SeedSequence(config.seed).spawn(5)
        self.stand = build_stand(config, progress=tree_progress)
        self.forest = build_forest(self.stand, branch_parameters(config.branches))
        self.branches = BranchDynamics(self.forest, config.branches.model)
        self.drag = SegmentDrag(self.forest, drag_parameters(config.branches))
        self.tips = _tip_segments(self.forest.parent)
        mean = mean_wind(config, seeds[0])
        self.mean_wind = mean
        # the FLIP wind carries the k-epsilon budget when the turbulence is on
        has_budget = config.wind.model == "flip" and config.turbulence.enabled
        if config.wind.model == "flip":
            check_trees_in_domain(config, self.stand)
            check_drag_points(self.forest.length, config.domain.cell)
        self.wind = (
            None
            if dry_run
            else self._wind(
                mean, int(seeds[3].generate_state(1)[0]), int(seeds[4].generate_state(1)[0])
            )
        )
        self._noise(seeds[1], seeds[2], has_budget, build=not dry_run)
        m, tc = self.forest.segment_count, config.turbulence
        self.arboreal = None
        if has_budget:
            self.arboreal = ArborealTke(m, tke_parameters(tc), tc.arboreal_decay_exponent)
        peak = mean.peak_speed()
        if (box := inflow_box(config)) is not None:  # four standard deviations of its gusts
            peak *= 1.0 + 4.0 * box.intensity
        self.steps = self._plan_substeps(peak, has_budget)
        self.dt = 1.0 / (self.fps * self.steps.substeps)

    def _noise(self, texture_seed, sampler_seed, has_budget: bool, build: bool = True) -> None:
        """The texture V and its sampler (None without noise: turbulence off, or a grid
        that resolves the whole band, `config.noise_band`); `build` False: only the band
        and the share of k the noise carries (for a dry run's plan)."""
        c = self.config
        n, tc, m = c.noise, c.turbulence, self.forest.segment_count
        band = noise_band(c)
        self.noise_band = band
        self.noise = self.sampler = self.noise_cell = None
        self.noise_alpha = tc.alpha if tc.enabled and band is not None else 0.0
        if self.noise_alpha == 0.0:
            return
        #: the noise carries the sub-grid share of k (FLIP with the RANS budget) or all of
        #: it (the LES closure's e is the sub-grid energy itself; the prescribed wind's k)
        rans = c.turbulence.closure != "les"
        flip = c.wind.model == "flip"
        self.noise_cell = c.domain.cell if has_budget and flip and rans else None
        if not build:
            return
        seed = int(texture_seed.generate_state(1)[0])
        params = noise_parameters(n, seed, min_freq=band[0])
        if n.sampling == "independent":  # the thesis's 2D texture, a path per segment
            self.noise = build_noise_texture(params)
            self.sampler = NoiseSampler(
                self.noise, m, sampler_seed, texels_per_frame=n.texels_per_frame
            )
            return
        self.noise = build_band_field(params)  # the band in time, sampled in 3D
        texel = max(event_peak_speed(c), 0.1) / n.fps
        self.sampler = CoherentNoiseSampler(self.noise, m, c.wind.direction, texel, sampler_seed)

    def _wind(self, mean, flip_seed: int, inflow_seed: int):
        """The prescribed wind (with its turbulent inflow, `wind.inflow`), or the FLIP
        wind with the segments' drag points; `mean`: the event's mean wind
        (`parameters.mean_wind`)."""
        c = self.config
        box = inflow_box(c)
        inflow = TurbulentInflow(box, mean, inflow_seed) if box is not None else None
        if c.wind.model == "prescribed":
            tke = c.wind.prescribed_tke if c.turbulence.enabled else None
            return PrescribedWind(mean, tke, inflow)
        points = DragPoints(self.forest.length, c.domain.cell)
        tke = tke_parameters(c.turbulence) if c.turbulence.enabled else None
        params = flip_parameters(c, tke, flip_seed)
        two_way = bool(c.coupling.two_way)
        return FlipWind(params, mean, points, self.drag, two_way, self.clock, inflow=inflow)

    def _plan_substeps(self, peak: float, has_budget: bool):
        """Substeps for the branches' stiffness, and FLIP steps for its CFL number;
        `peak`: the event's largest speed, m/s; `has_budget`: the wind's k-epsilon."""
        c = self.config
        cfl_dt = None
        if c.wind.model == "flip":
            # the budget's k is not known ahead: plan for a turbulence intensity of 20%
            # (the top of the range in and behind crowns), k = 3/2 (0.2 U)^2
            tke = 1.5 * (0.2 * peak) ** 2 if has_budget else 0.0
            speed = peak + 3.0 * c.turbulence.alpha * np.sqrt(tke)
            # particles move at most time.cfl cells a wind step (1.5: speed-ups at obstacles)
            cfl_dt = c.time.cfl * c.domain.cell / max(1.5 * speed, 1e-6)
        frequency = float(self.forest.first_frequency.max())
        return plan_substeps(frequency, self.fps, c.time.max_substeps, cfl_dt)

    def plan(self, frames: int | None = None):
        return make_plan(self, frames)

    def rest_pose(self) -> BranchDynamics:
        """The branches at rest (for the cache's topology)."""
        return BranchDynamics(self.forest, self.branches.model)

    # --- state ------------------------------------------------------------------------
    def snapshot(self) -> SimState:
        """The run's time-varying state now: what a checkpoint saves."""
        arboreal = self.arboreal.state if self.arboreal is not None else None
        noise = NoiseState(self.sampler.drift) if self.coherent else None
        return SimState(self.branches.state, self.wind.state(), arboreal, noise)

    @property
    def coherent(self) -> bool:
        return isinstance(self.sampler, CoherentNoiseSampler)

    def restore(self, state: SimState) -> None:
        self.branches.load_state(state.branches)
        if state.wind is not None:
            self.wind.load_state(state.wind)
        if self.arboreal is not None:
            self.arboreal.state = state.arboreal
        if self.coherent:
            self.sampler.drift = state.noise.drift.copy()

    # --- one frame --------------------------------------------------------------------
    def advance_frame(self, frame: int) -> FrameLoads:
        """The substeps of `frame`; a wind step every `steps.every` substeps."""
        h, every = self.dt, self.steps.every
        peak = np.zeros(self.forest.tree_count)
        coupled = None
        for s in range(self.steps.substeps):
            t = (frame - 1) / self.fps + s * h
            coupled, force = self.substep(t, h, coupled if s % every else None)
            if (s + 1) % every == 0:
                # --- 2, 3. the wind's step, taking the branches' reaction from the air ---
                dt = h * every
                start = t + h - dt
                reaction = coupled.impulse / dt if self.wind.two_way else None
                self.wind.step(dt, start, reaction)
                if self.coherent:
                    self.sampler.advance(self.convection(start), dt)
            np.maximum(peak, self.branches.base_bending(), out=peak)
        return FrameLoads(drag=force, wind=coupled.velocity, tke=coupled.tke, peak_base_moment=peak)

    def convection(self, t: float) -> np.ndarray:
        """(1, 3) m/s: the one velocity that carries the coherent noise's frozen field
        over the wind step starting at t, the event's speed at the reference height
        along the wind (Taylor's hypothesis). Each segment's own resolved wind would
        part neighbouring twigs in the texture as (u_a - u_b) t, so that within seconds
        they no longer shared a gust (issue 33)."""
        return (self.mean_wind.speed(t) * np.asarray(self.mean_wind.direction))[None, :]

    def substep(self, t: float, h: float, coupled: Coupled | None):
        """One substep of DESIGN §1, the stages in order. coupled: this wind step's
        exchange, or None to start a wind step now. Returns (coupled, the drag the
        substep applied, (m, 3) N)."""
        clock, b = self.clock, self.branches
        segments = b.segments()
        clock.lap("kinematics")
        if coupled is None:
            dt = h * self.steps.every
            # --- 1, 2, 5. the wind at the segments (two-way: the air as the branches'
            #     drag slows it over the wind step); 6. the tke that drives them ---
            sample = self.wind.exchange(segments, t, dt)
            tke, eps = sample.tke, sample.eps
            if self.arboreal is not None:
                tke = self.arboreal.update(sample.tke, sample.eps, dt)
                eps = self.arboreal.state.eps
            impulse = np.zeros((self.forest.segment_count, 3))
            noise_tke = tke
            if self.noise_alpha > 0.0 and self.noise_cell is not None:
                noise_tke = subgrid_tke(tke, eps, self.noise_cell)
            coupled = Coupled(sample.velocity, tke, impulse, t, noise_tke)
            clock.lap("coupling")
        # --- 7. synthesised wind U = u + alpha sqrt(k) V [Selino 2011, §3.2], k the share
        #     the grid cannot carry ---
        wind = coupled.velocity
        if self.noise_alpha > 0.0:
            if self.coherent:
                noise = self.sampler.sample(
                    segments.mid, t - coupled.start, self.convection(coupled.start)
                )
            else:
                noise = self.sampler.sample(t * self.fps)
            wind = synthesised_wind(coupled.velocity, coupled.noise_tke, self.noise_alpha, noise)
        clock.lap("noise")
        # --- 8. drag on the moving segments, implicit in their motion ---
        force, jacobian = self.drag.linearised(wind, segments)
        clock.lap("drag")
        # --- 8. branch dynamics, returning what they take from the air (stage 2) ---
        applied = b.step(force, segments.mid, h, jacobian)
        np.add(coupled.impulse, h * applied, out=coupled.impulse)
        clock.lap("branches")
        return coupled, applied

    # --- the run ----------------------------------------------------------------------
    def callbacks(self, last: int) -> list[writers.Callback]:
        """The scheduled callbacks of a run to frame `last`, in the order they act. The
        outputs keep the config's schedule (every n frames and the config's last frame)
        when a run stops early at `last` (--frames): a run stopped and resumed writes
        the uninterrupted run's files; only the checkpoint is due at `last`."""
        o, d = self.config.output, self.config.domain
        end = self.config.time.frame_count
        out: list[writers.Callback] = [RunawayGuard()]
        if o.cache.enabled:
            out.append(writers.CacheFrames(writers.EveryFrames(o.cache.every, end)))
        if o.exr.slices:
            planes = {name: (p.axis, p.at) for name, p in o.exr.slices.items()}
            schedule = writers.EveryFrames(o.exr.every, end)
            out.append(writers.WindSlices(schedule, planes, d.origin, d.size, d.cell, o.exr.half))
        out.append(writers.Checkpoint(last, o.checkpoint_interval))
        if o.cache.enabled and o.gltf.enabled:
            g = o.gltf
            out.append(
                writers.AnimatedGltf(g.per_tree, g.quantize, g.max_joints, g.min_radius, g.rig)
            )
        if o.cache.enabled and o.usd.enabled:
            out.append(writers.UsdCache(o.usd.every, o.usd.first, o.usd.last, o.usd.skinned))
        return out

    def run(
        self, frames: int | None = None, resume: "bool | ResumePoint" = False, progress=None
    ) -> int:
        """Simulate up to frame `frames` (default: the config's); return frames written.
        resume: continue the run in out_dir (True: from `resume_point()`, or the
        ResumePoint it returned). progress(frame, last, sim_time) is called after each
        frame is written."""
        last, started = frames or self.config.time.frame_count, time.time()
        if resume:
            point = resume if isinstance(resume, ResumePoint) else self.resume_point()
            written = self._restore(point)
        else:
            written = self._start()
        callbacks = self.callbacks(last)
        self._write_info("running", written, started)
        self.clock.restart()
        try:
            for frame in range(written + 1, last + 1):
                loads = self.advance_frame(frame)
                for callback in callbacks:
                    if callback.due(frame):
                        callback.write(self, frame, loads)
                self.clock.lap("output")
                written = frame
                if progress is not None:
                    progress(frame, last, frame / self.fps)
        except KeyboardInterrupt:
            self._write_info("interrupted", written, started)
            raise
        except SimulationError as exc:
            self._write_info("failed", written, started, str(exc))
            raise
        except OSError as exc:  # disk full, unwritable folder: every completed frame stays
            reason = f"cannot write {exc.filename}: {exc.strerror}"
            self._write_info("failed", written, started, reason)
            raise
        for callback in callbacks:  # the animation of every frame so far
            callback.finish(self)
        self.clock.lap("output")
        complete = written >= self.config.time.frame_count
        self._write_info("complete" if complete else "partial", written, started)
        return written

    def _start(self) -> int:
        """A new run's head: the resolved config and the cache's topology; 0 frames."""
        check_output_folder(self.out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        with atomic_path(self.out_dir / "config.resolved.yaml") as tmp:
            tmp.write_text(dump_resolved(self.config))
        cache.write_topology(self.out_dir, writers.topology_arrays(self))
        self._remove_leftovers()
        return 0

    # --- resuming ---------------------------------------------------------------------
    def resume_point(self) -> "ResumePoint":
        """Where --resume continues, checked before anything is written.

        Refused (TreewindInputError): no config.resolved.yaml in out_dir, or another
        config than this one. Otherwise the run continues after the checkpoint's frame
        from its state, unless there is no state to continue from: no checkpoint, a
        damaged one (unreadable, or not this config's arrays and shapes,
        `_checkpoint_layout`), or a cached frame up to it missing or damaged (its zip
        directory, its arrays' headers and every byte against its CRC-32,
        `cache.npz_problem`: the frames kept are read whole, at disk speed). Then
        the run is redone from frame 1: the frames on disk are rewritten with the same
        bits (same config, same seed [DESIGN §6]), the damaged ones replaced, nothing
        deleted first. A damaged topology.npz is written again from the config. `notes`
        say what was found and what resuming does about it.
        """
        self._check_same_config()
        sizes = self._cache_sizes()
        topology = self.out_dir / "cache" / "topology.npz"
        topology_problem = cache.npz_problem(topology, cache.TOPOLOGY_LAYOUT, sizes)
        notes = [f"{topology_problem} Resuming writes it again."] if topology_problem else []
        redo = "redoing the run from frame 1 (the frames on disk come out the same bits)"
        fresh = self.snapshot()
        try:
            checkpoint = cache.read_checkpoint(self.out_dir, _checkpoint_layout(fresh))
            if checkpoint is not None:
                _check_random_state(self.out_dir, checkpoint[1], fresh)
        except TreewindInputError as exc:
            notes.append(f"{exc} No state to continue from: {redo}.")
            checkpoint = None
        if checkpoint is not None:
            frame, arrays = checkpoint
            damaged = self._damaged_frames(frame, sizes)
            if damaged is None:
                state = SimState(**SimState.parts_of(arrays))
                return ResumePoint(frame, state, bool(topology_problem), tuple(notes))
            notes.append(
                f"{self.out_dir}: {damaged}, before the checkpoint's frame {frame}; {redo}."
            )
        return ResumePoint(0, None, bool(topology_problem), tuple(notes))

    def _check_same_config(self) -> None:
        """Refuse to resume a folder without a run, or a run of another config."""
        resolved = self.out_dir / "config.resolved.yaml"
        if not resolved.is_file():
            raise TreewindInputError(
                f"{self.out_dir}: no run to resume here"
                " (no config.resolved.yaml); run without --resume."
            )
        # what defines the results, not where they are written: a run folder moved or
        # copied elsewhere resumes (its output.dir is then this one, `_restore`)
        if resolved.read_bytes() == dump_resolved(self.config).encode():
            return
        key = results_difference(
            load_yaml_file(resolved, TreewindInputError, "run's resolved config"), self.config
        )
        if key is not None:
            raise TreewindInputError(
                f"{self.out_dir}: the config differs from the one this run was started with"
                f" ({resolved}; first at {short(key)}); resuming would mix two runs. Use the"
                " same config, or start again in another folder."
            )

    def _cache_sizes(self) -> dict[str, int]:
        """The sizes of this run's cache arrays (`cache.FRAME_LAYOUT`)."""
        leaves = sum(len(tree.leaf_segment) for tree in self.stand.trees)
        f = self.forest
        return {"m": f.segment_count, "k": len(self.tips), "t": f.tree_count, "l": leaves}

    def _damaged_frames(self, last: int, sizes: dict) -> str | None:
        """'frames 5, 9 missing from cache/ and frame 7 damaged (...)': the cached frames
        up to `last` the cache's schedule wants that are missing or damaged, or None."""
        o = self.config.output.cache
        if not o.enabled:
            return None
        numbers = cache.frames_on_disk(self.out_dir)
        parts = []
        gaps = cache.cache_gaps(numbers, o.every, 1, last)
        if gaps:
            parts.append(f"{cache.describe_frames(gaps)} missing from cache/")
        damaged = {}
        for n in (n for n in numbers if n <= last):
            path = cache.frame_path(self.out_dir, n)
            if problem := cache.npz_problem(path, cache.FRAME_LAYOUT, sizes, whole=True):
                damaged[n] = problem
        if damaged:
            runs = cache.describe_frames(cache.consecutive_runs(sorted(damaged)))
            parts.append(f"{runs} damaged ({next(iter(damaged.values()))})")
        return " and ".join(parts) or None

    def _restore(self, point: "ResumePoint") -> int:
        """Continue from `point` (`resume_point`); the frame it follows."""
        self._remove_leftovers()
        resolved = self.out_dir / "config.resolved.yaml"
        if resolved.read_bytes() != dump_resolved(self.config).encode():
            # the same results placed elsewhere (a moved or copied folder): say where now
            with atomic_path(resolved) as tmp:
                tmp.write_text(dump_resolved(self.config))
        if point.rewrite_topology:
            cache.write_topology(self.out_dir, writers.topology_arrays(self))
        if point.state is not None:
            self.restore(point.state)
        return point.frame

    def _remove_leftovers(self) -> None:
        """Temporary files of a run that was killed outright (no clean-up possible)."""
        for folder in [self.out_dir] + [self.out_dir / f for f in ("cache", "exr", "gltf", "usd")]:
            if folder.is_dir():
                for path in folder.glob(".*.partial*"):
                    path.unlink(missing_ok=True)

    def _write_info(self, status: str, written: int, started: float, message=None) -> None:
        from dataclasses import asdict

        run = {
            "seed": self.config.seed,
            "frames_planned": self.config.time.frame_count,
            "frames_written": written,
            "substeps_per_frame": self.steps.substeps,
            "wind_steps_per_frame": self.steps.wind_steps,
            "wall_time_s": {k: round(v, 4) for k, v in self.clock.totals.items()},
            "started": time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(started)),
            "plan": asdict(self.plan()),
        }
        write_run_info(self.out_dir, status, message, run)


class ResumePoint(NamedTuple):
    """Where a resumed run continues (`Simulation.resume_point`): after frame `frame`
    (0: from the start) from the checkpoint's `state` (None: the state at rest);
    `rewrite_topology` when cache/topology.npz is damaged; `notes`: what was found
    damaged and what resuming does about it, a line each for the user."""

    frame: int
    state: SimState | None
    rewrite_topology: bool = False
    notes: tuple[str, ...] = ()


#: checkpoint arrays whose rows change over a run: the FLIP particles (reseeded and
#: thinned) and the random generator's state (JSON bytes)
_VARIABLE_ROWS = {"wind.position": "particles", "wind.velocity": "particles",
                  "wind.affine": "particles", "wind.tke": "particles",
                  "wind.rng": "bytes of random state"}  # fmt: skip


def _checkpoint_layout(fresh: SimState) -> dict:
    """{key: (shape, dtype kind)} of a checkpoint of this run, from its state at the
    start `fresh`: the same parts, fields, dtypes and shapes, but for the particle count
    and the random state's length (an empty array stays empty: no APIC, no budget)."""
    layout = {}
    for key, array in fresh.checkpoint().items():
        rows = _VARIABLE_ROWS.get(key) if array.shape and array.shape[0] else None
        layout[key] = (((rows,) + array.shape[1:]) if rows else array.shape, array.dtype.kind)
    return layout


def _check_random_state(out_dir: Path, arrays: dict, fresh: SimState) -> None:
    """The checkpoint's FLIP random state is a state of this run's bit generator (the
    generator itself checks it on a throwaway instance)."""
    if fresh.wind is None:
        return
    name = json.loads(bytes(fresh.wind.rng).decode())["bit_generator"]
    try:
        saved = json.loads(bytes(arrays["wind.rng"]).decode())
        getattr(np.random, name)().state = saved
    except (UnicodeDecodeError, ValueError, TypeError, KeyError) as exc:
        raise TreewindInputError(
            f"{out_dir / 'cache' / 'checkpoint.npz'}: wind.rng is not a state of the"
            f" {name} random generator ({str(exc)[:80]})."
        ) from None


def _tip_segments(parent: np.ndarray) -> np.ndarray:
    """(k,) int64: the segments with no children."""
    has_child = np.zeros(len(parent), dtype=bool)
    has_child[parent[parent >= 0]] = True
    return np.flatnonzero(~has_child)
