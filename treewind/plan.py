"""The plan of a run before it starts (`treewind simulate --dry-run` prints it, run.json
keeps it): frames, substeps, the size of the trees and the wind, memory and output."""

from dataclasses import dataclass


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
            ("memory (estimate)", f"{self.memory_mb:,.0f} MB"),
            ("output (estimate)", f"{self.output_mb:,.0f} MB"),
        ]
        width = max(len(k) for k, _ in rows)
        return "\n".join(f"  {k:<{width}}  {v}" for k, v in rows)


def make_plan(sim, frames: int | None = None) -> Plan:
    """The plan of `sim` (a Simulation) for `frames` frames (default: the config's)."""
    f = sim.forest
    m, t = f.segment_count, f.tree_count
    frames = frames or sim.config.time.frame_count
    # bytes: a cache frame (the FRAME_KEYS), and the branches' working arrays
    per_frame = m * (16 + 12 + 12 + 4 + 12) + len(sim.tips) * 24 + t * 56 + 64
    memory = (
        m * (8 * (4 + 3 + 3 + 3 + 4) * 3 + 8 * (18 + 6 + 6 + 36 + 6 + 18 + 9 + 3 + 6) + 8 * 40)
        # the implicit drag: jacobians (two: the substep's and the solver's zeros),
        # applied forces and the wind step's impulse
        + m * 8 * (9 + 9 + 3 + 3)
        + (sim.noise.velocity.nbytes if sim.noise is not None else 0)
    )
    steps = sim.steps
    return Plan(
        frames=frames,
        substeps=steps.substeps,
        dt=sim.dt,
        trees=t,
        segments=m,
        leaves=sum(tr.leaf_count for tr in sim.stand.trees),
        memory_mb=(memory + sim.wind.memory_bytes()) / 2**20,
        output_mb=per_frame * frames / 2**20,
        wind_model=sim.config.wind.model,
        branch_model=sim.config.branches.model,
        particles=sim.wind.particle_count,
        substeps_needed=steps.needed,
        wind_steps=steps.wind_steps,
        noise=_noise_text(sim),
    )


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
    return f"{low:.2f}-{high:.2f} Hz, {c.noise.sampling} sampling, carrying {share}"
