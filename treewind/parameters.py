"""From a validated config to the plain values the physics takes [STYLE §7: defaults
live in the config schema; physics never reads the config].

One function per physics parameter set; `treewind.scene` does the same for the trees.
"""

import math
from dataclasses import replace

from treewind.config import (
    STANDALONE_MIN_FREQ,
    BranchesConfig,
    NoiseConfig,
    TreewindConfig,
    TurbulenceConfig,
)
from treewind.physics.branches import BranchParameters
from treewind.physics.closure import ClosureParameters, friction_velocity, log_layer_sigma_eps
from treewind.physics.drag import DragParameters
from treewind.physics.flip import FlipParameters
from treewind.physics.inflow import (
    INFLOW_LENGTH,
    MAX_INFLOW_CELLS,
    SIGMA_U_PER_USTAR,
    InflowBox,
    fft_size,
    fft_size_below,
)
from treewind.physics.mann import iec_length_scale
from treewind.physics.noise import NoiseParameters
from treewind.physics.turbulence import TkeParameters
from treewind.physics.wind import Gusts, MeanWind, Profile
from treewind.units import GRAVITY


def branch_parameters(b: BranchesConfig) -> BranchParameters:
    return BranchParameters(
        model=b.model,
        damping_ratio=b.damping_ratio,
        leaf_mass_per_area=b.leaf_mass_per_area,
        independent_frequency=b.independent_frequency,
        min_joint_radius=b.min_joint_radius,
        twist_stiffness_ratio=b.twist_stiffness_ratio,
        damping=b.damping,
        stiffness=b.stiffness,
        gravity=GRAVITY if b.gravity else 0.0,
        anchorage=b.anchorage.model,
        anchorage_class="" if b.anchorage.species_class == "auto" else b.anchorage.species_class,
        rooting=b.anchorage.rooting,
        anchorage_angle=b.anchorage.reference_angle,
    )


def drag_parameters(b: BranchesConfig) -> DragParameters:
    s = b.streamlining
    return DragParameters(
        cd_wood=b.drag_coefficient,
        cd_leaf=b.leaf_drag_coefficient,
        vogel_exponent=s.vogel_exponent if s.enabled else 0.0,
        reference_speed=s.reference_speed,
    )


def noise_parameters(
    n: NoiseConfig, seed: int, fps: float | None = None, min_freq: float | None = None
) -> NoiseParameters:
    """fps: the texture's sample rate when the section leaves it to the run (noise.fps
    unset outside a run config); min_freq: the band's lower edge the run resolved
    (`config.noise_band`; default noise.min_freq, else the standalone edge)."""
    if min_freq is None:
        min_freq = n.min_freq if n.min_freq is not None else STANDALONE_MIN_FREQ
    return NoiseParameters(
        size=n.size,
        fps=n.fps if n.fps is not None else fps,
        min_freq=min_freq,
        max_freq=n.max_freq,
        mean_wind=n.mean_wind,
        kappa=n.kappa,
        seed=seed,
    )


def tke_parameters(t: TurbulenceConfig) -> TkeParameters:
    return TkeParameters(
        c_mu=t.c_mu,
        c_eps1=t.c_eps1,
        c_eps2=t.c_eps2,
        k_floor=t.k_floor,
        eps_floor=t.eps_floor,
        strain=t.strain,
        strain_radius=t.strain_radius,
        inflow=t.inflow,
    )


def profile(p) -> Profile:
    """The vertical profile of a `wind.profile` section (log, power or uniform)."""
    if p.type == "log":
        return Profile.log(p.roughness_length, p.reference_height, p.displacement_height)
    if p.type == "power":
        return Profile.power(p.exponent, p.reference_height)
    return Profile.uniform()


def mean_wind(config: TreewindConfig, seed) -> MeanWind:
    """The event's mean wind, its gusts drawn for the run's length from `seed`."""
    w = config.wind
    gusts = None
    if w.gusts is not None:
        until = config.time.frame_count / config.time.fps
        gusts = Gusts.draw(w.gusts.mean_interval, w.gusts.duration, w.gusts.amplitude, until, seed)
    return MeanWind(
        [k.t for k in w.event],
        [k.speed for k in w.event],
        profile(w.profile),
        direction=w.direction,
        gusts=gusts,
    )


def flip_parameters(config: TreewindConfig, tke: TkeParameters | None, seed: int):
    d, w = config.domain, config.wind
    return FlipParameters(
        origin=tuple(d.origin),
        size=tuple(d.size),
        cell=d.cell,
        particles_per_cell=d.particles_per_cell,
        lateral=d.lateral,
        transfer=w.transfer,
        flip_ratio=w.flip_ratio,
        pressure_rtol=w.pressure_tolerance,
        pressure_solver=w.pressure_solver,
        particle_layout=w.particle_layout,
        restoring_time=w.restoring_time if w.restoring_time is not None else math.inf,
        ground_drag=w.ground_drag,
        tke=tke,
        seed=seed,
        closure=closure_parameters(config.turbulence) if w.eddy_viscosity else None,
        closure_model=config.turbulence.closure or "rans",
    )


def closure_parameters(t: TurbulenceConfig) -> ClosureParameters:
    c = t.canopy
    sigma_eps = t.sigma_eps
    if sigma_eps is None:
        sigma_eps = log_layer_sigma_eps(t.c_mu, t.c_eps1, t.c_eps2)
    return ClosureParameters(
        sigma_k=t.sigma_k,
        sigma_eps=sigma_eps,
        max_length_scale=t.max_length_scale if t.max_length_scale is not None else math.inf,
        beta_p=c.beta_p,
        beta_d=c.beta_d,
        c_eps4=c.c_eps4,
        c_eps5=c.c_eps5,
    )


# --- the schema's defaults, for parameter sets built by hand ----------------------------
#: Tests, benchmarks and validation cases that build one stage by hand (a wind box
#: without trees, a noise texture, a cantilever) take the config's defaults from here, so
#: that no default is written twice.


def default_flip_parameters(**values) -> FlipParameters:
    """FlipParameters at the config's defaults (no tke budget, seed 0), `values` replaced."""
    return replace(flip_parameters(TreewindConfig(), None, 0), **values)


def default_tke_parameters(**values) -> TkeParameters:
    return replace(tke_parameters(TurbulenceConfig()), **values)


def default_noise_parameters(**values) -> NoiseParameters:
    """NoiseParameters at the config's defaults (at the default fps, seed 0)."""
    return replace(noise_parameters(NoiseConfig(), 0, TreewindConfig().time.fps), **values)


def default_branch_parameters(**values) -> BranchParameters:
    return replace(branch_parameters(BranchesConfig()), **values)


def default_drag_parameters(**values) -> DragParameters:
    return replace(drag_parameters(BranchesConfig()), **values)


def inflow_box(config: TreewindConfig) -> InflowBox | None:
    """The turbulent inflow's box of `config` (`wind.inflow`; `physics.inflow`), or
    None without one: INFLOW_LENGTH (or four domain lengths) downwind and the domain
    across the wind and up, in 5-smooth numbers of cells (at most MAX_INFLOW_CELLS);
    sigma_u / U from the log profile's u* unless given; IEC's L at the reference
    height unless given."""
    w, d = config.wind, config.domain
    inflow = w.inflow
    if inflow.model == "none":
        return None
    cell = inflow.cell or d.cell
    lx, ly, lz = d.size
    flip = w.model == "flip"
    if flip:  # the FLIP box's own cells across (periodic) and up (ground to lid)
        n2, n3 = max(2, round(ly / cell)), max(2, round(lz / cell))
    else:
        n2, n3 = fft_size(ly / cell), fft_size(lz / cell)
    n1 = fft_size(max(INFLOW_LENGTH, 4.0 * lx) / cell)
    made = n2 * n3 * (2 if flip else 1)  # the walls' box is made twice as tall
    if n1 * made > MAX_INFLOW_CELLS:
        n1 = max(8, fft_size_below(MAX_INFLOW_CELLS / made))
    intensity = inflow.intensity
    if intensity is None:
        intensity = SIGMA_U_PER_USTAR * friction_velocity(profile(w.profile), 1.0)
    reference = getattr(w.profile, "reference_height", 10.0)
    length = inflow.length_scale or iec_length_scale(reference)
    grid_cell = d.cell if flip else None
    return InflowBox((n1, n2, n3), cell, length, inflow.gamma, intensity, grid_cell, flip)
