"""The `wind:`, `turbulence:` and `noise:` sections of a run config: the mean wind's
profile and event schedule, gusts, the FLIP solver's settings, the sub-grid turbulence
model and the noise texture."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from treewind.config.base import StrictModel

# --- wind ---------------------------------------------------------------------------


class LogProfile(StrictModel):
    """u(z) = u_ref ln((z - d)/z0) / ln((z_ref - d)/z0), the neutral surface layer."""

    type: Literal["log"] = "log"
    roughness_length: float = Field(0.1, gt=0, description="z0 in m.")
    reference_height: float = Field(
        10.0, gt=0, description="z_ref in m, where the event speed applies."
    )
    displacement_height: float = Field(0.0, ge=0, description="Zero-plane displacement d in m.")

    @model_validator(mode="after")
    def _above_roughness(self) -> LogProfile:
        if self.reference_height <= self.displacement_height + self.roughness_length:
            raise ValueError(
                "reference_height must be above displacement_height + roughness_length"
            )
        return self


class PowerProfile(StrictModel):
    """u(z) = u_ref (z / z_ref)^exponent."""

    type: Literal["power"] = "power"
    exponent: float = Field(
        1.0 / 7.0, gt=0, lt=1, description="Power-law exponent (1/7 open terrain)."
    )
    reference_height: float = Field(
        10.0, gt=0, description="z_ref in m, where the event speed applies."
    )


class UniformProfile(StrictModel):
    """u(z) = u_ref at every height."""

    type: Literal["uniform"] = "uniform"


WindProfile = Annotated[LogProfile | PowerProfile | UniformProfile, Field(discriminator="type")]


class WindKey(StrictModel):
    t: float = Field(ge=0, description="Time of the key in s.")
    speed: float = Field(
        ge=0, le=100, description="Mean wind speed at the reference height in m/s."
    )


class GustConfig(StrictModel):
    mean_interval: float = Field(8.0, gt=0, description="Mean time between gust onsets in s.")
    duration: float = Field(3.0, gt=0, description="Length of one gust in s.")
    amplitude: float = Field(
        0.4, ge=0, le=5, description="Peak gust speed as a fraction of the event speed."
    )


class InflowConfig(StrictModel):
    """A turbulent inflow: a Mann box of surface-layer turbulence carried by the mean
    wind (issue 33): the prescribed wind samples it at the segments; the FLIP wind takes
    it in through its inflow face and starts with its box full of it."""

    model: Literal["none", "mann"] = Field(
        "none",
        description="mann: Mann's sheared spectral tensor (Mann 1994; IEC 61400-1 Annex C),"
        " carried by the mean wind (Taylor's hypothesis): sampled at the segments"
        " (prescribed), or entering through the inflow face (flip, with the LES closure by"
        " default); none: the mean wind alone.",
    )
    intensity: float | None = Field(
        None,
        gt=0,
        le=1,
        description="sigma_u / U at the reference height; default from the log profile's"
        " u*: sigma_u = 2.4 u* (Panofsky & Dutton 1984). Required with a power or uniform"
        " profile.",
    )
    length_scale: float | None = Field(
        None,
        gt=0,
        description="Mann's L in m; default IEC 61400-1's 0.8 x 0.7 x min(z_ref, 60 m).",
    )
    gamma: float = Field(3.9, ge=0, le=10, description="Mann's shear distortion Gamma (IEC: 3.9).")
    cell: float | None = Field(None, gt=0, description="The box's cell in m; default domain.cell.")


class WindConfig(StrictModel):
    model: Literal["flip", "prescribed"] = Field(
        "flip",
        description="flip: the coupled FLIP wind; prescribed: event x profile + noise, one way.",
    )
    direction: float = Field(
        0.0,
        ge=-360,
        le=360,
        description="Azimuth the wind blows toward, degrees from +x toward +y.",
    )
    profile: WindProfile = Field(default_factory=LogProfile)
    event: list[WindKey] = Field(
        default_factory=lambda: [WindKey(t=0.0, speed=5.0)],
        min_length=1,
        description="Piecewise-linear schedule of the mean speed at the reference height.",
    )
    gusts: GustConfig | None = Field(
        None, description="Random gusts on top of the event; none by default."
    )
    restoring_time: float | None = Field(
        None,
        gt=0,
        description="Time scale in s relaxing slow air toward the mean flow [Selino 2011,"
        " §3.4]; none (the default): off, the eddy viscosity mixes wakes back.",
    )
    ground_drag: bool = Field(
        True,
        description="With a log profile, the surface layer's stress: the rough ground's wall"
        " stress on the first layer and, with the eddy viscosity, the same stress entering"
        " through the sky (Richards & Hoxey 1993), which hold the inflow's log layer.",
    )
    eddy_viscosity: bool = Field(
        True,
        description="k-epsilon as the resolved wind's sub-grid model: eddy viscosity"
        " nu_t = C_mu k^2/eps diffusing the grid's momentum, transport of k and eps, the"
        " branches' wake tke (issue 19). false: the thesis's coarse wind, closed only by"
        " the particle transfers' numerical diffusion.",
    )
    transfer: Literal["flip", "apic"] = Field(
        "flip", description="Particle-grid transfer: flip (FLIP/PIC blend) or apic (affine)."
    )
    flip_ratio: float | None = Field(
        None,
        ge=0,
        le=1,
        description="FLIP/PIC blend of the grid-to-particle transfer. Default 0.95; 0.99"
        " with a turbulent inflow, whose eddies the blend's numerical viscosity"
        " (1 - r) h^2 / (6 dt) would damp (0.05 m^2/s at 0.95 in the demo, 3x Deardorff's"
        " sub-grid K_m: a 4 m eddy lost half its amplitude over 16 m).",
    )
    pressure_tolerance: float = Field(
        1e-3,
        gt=0,
        lt=1,
        description="Relative residual |r|/|b| at which the pressure solve stops. 1e-3 (5"
        " multigrid iterations on the 64 x 32 x 32 box, against 9 at 1e-5) changed the"
        " porous fence's wake by at most 0.001 u0 and the canopy's mean profile by"
        " 0.0007 u_h (attenuation 2.268 against 2.270), less than the round-off of float32"
        " particles does (issue 20).",
    )
    pressure_solver: Literal["multigrid", "mic0"] = Field(
        "multigrid",
        description="Preconditioner of the pressure solve's conjugate gradients: multigrid"
        " (one V-cycle, McAdams et al. 2010; ~10 iterations at any grid size) or mic0 (the"
        " first release's modified incomplete Cholesky; tens to hundreds of iterations)."
        " Same solution to the tolerance; kept for comparison.",
    )
    particle_layout: Literal["sorted", "chunked"] = Field(
        "sorted",
        description="The wind particles' storage: sorted (float32, kept in cell order, P2G"
        " without private grid copies; issue 20) or chunked (the first release's float64"
        " particles in arrival order). Same physics; kept for comparison.",
    )
    inflow: InflowConfig = Field(default_factory=InflowConfig)
    prescribed_tke: float = Field(
        0.5, ge=0, description="Constant k in m^2/s^2 scaling the noise when model is prescribed."
    )

    @field_validator("profile", mode="before")
    @classmethod
    def _log_by_default(cls, profile: Any) -> Any:
        if isinstance(profile, dict) and "type" not in profile:
            return {"type": "log", **profile}
        return profile

    @model_validator(mode="after")
    def _inflow_is_known(self) -> WindConfig:
        i = self.inflow
        if i.model == "mann" and i.intensity is None and self.profile.type != "log":
            raise ValueError(
                "wind.inflow.intensity is needed with a power or uniform profile (only a"
                " log profile gives u*, from which sigma_u = 2.4 u*)"
            )
        return self

    @field_validator("event")
    @classmethod
    def _increasing(cls, event: list[WindKey]) -> list[WindKey]:
        for earlier, later in zip(event, event[1:], strict=False):
            if not later.t > earlier.t:
                raise ValueError(
                    f"event keys must have strictly increasing t (t = {earlier.t} then {later.t})"
                )
        return event


# --- turbulence and noise -----------------------------------------------------------


class CanopySourcesConfig(StrictModel):
    """The branches' drag in the k and eps equations [Sanz 2003; Katul et al. 2004]."""

    beta_p: float = Field(1.0, ge=0, description="Wake production of mean kinetic energy.")
    beta_d: float = Field(5.03, ge=0, description="Shortcut of the cascade (Sanz 2003).")
    c_eps4: float = Field(0.78, ge=0, description="C_eps4 of the eps source (Sanz 2003).")
    c_eps5: float = Field(0.78, ge=0, description="C_eps5 of the eps sink (Sanz 2003).")


class TurbulenceConfig(StrictModel):
    enabled: bool = Field(
        True, description="Synthesise sub-grid turbulence U = u + alpha sqrt(k) V."
    )
    c_mu: float = Field(
        0.09, gt=0, description="C_mu of nu_t = C_mu k^2/eps [Selino 2011, eq. 3.4]."
    )
    c_eps1: float = Field(1.44, gt=0, description="C_eps1 [Selino 2011, eq. 3.2].")
    c_eps2: float = Field(1.92, gt=1, description="C_eps2 > 1; decay exponent n = 1/(C_eps2 - 1).")
    k_floor: float = Field(1e-6, gt=0, description="Smallest k in m^2/s^2.")
    eps_floor: float = Field(1e-8, gt=0, description="Smallest epsilon in m^2/s^3.")
    strain: Literal["particles", "grid"] = Field(
        "grid",
        description="grid: central differences on the grid, interpolated (fast); particles:"
        " the thesis's six-point sampling of particle neighbourhoods (exact to the thesis,"
        " 60-250x the cost of grid).",
    )
    strain_radius: float = Field(1.0, gt=0, le=4, description="Sampling distance r in cells.")
    inflow: Literal["equilibrium", "floor"] = Field(
        "equilibrium",
        description="tke of the approaching wind: equilibrium (a log profile's surface"
        " layer, k = u*^2/sqrt(C_mu)) or floor (the thesis: none until the trees make it).",
    )
    arboreal_decay_exponent: float | None = Field(
        None, gt=0, description="n_arb of the arboreal tke decay; default n = 1/(C_eps2 - 1)."
    )
    alpha: float = Field(
        math.sqrt(2.0 / 3.0),
        ge=0,
        description="Noise gain alpha; sqrt(2/3) gives variance 2k/3 per axis.",
    )
    sigma_k: float = Field(1.0, gt=0, description="Turbulent Prandtl number of k.")
    sigma_eps: float | None = Field(
        None,
        gt=0,
        description="Turbulent Prandtl number of eps; default kappa^2/((C_eps2 - C_eps1)"
        " sqrt(C_mu)) = 1.17, the value that holds a log layer (Richards & Hoxey 1993).",
    )
    max_length_scale: float | None = Field(
        None,
        gt=0,
        description="Largest turbulence length C_mu^(3/4) k^(3/2)/eps aloft in m; none: only"
        " the ground's bound kappa (z + z0).",
    )
    canopy: CanopySourcesConfig = Field(default_factory=lambda: CanopySourcesConfig())
    closure: Literal["rans", "les"] | None = Field(
        None,
        description="The FLIP wind's sub-grid closure (with wind.eddy_viscosity): rans, the"
        " k-epsilon of the whole turbulence (a steady mean flow); les, Deardorff's"
        " one-equation model of the sub-grid tke (K_m = 0.1 l sqrt(e)), so the resolved"
        " gusts of a turbulent inflow live. Default: les with wind.inflow.model mann, rans"
        " otherwise.",
    )


#: Lower band edge of a texture made without a grid (`treewind noise`, a prescribed
#: wind), Hz [Selino 2011, §4: 1.6-7 Hz].
STANDALONE_MIN_FREQ = 1.6


class NoiseConfig(StrictModel):
    size: int = Field(512, ge=8, le=8192, description="Texture edge m in texels.")
    fps: float | None = Field(
        None, gt=0, le=1000, description="Sample rate of the texture in Hz; default time.fps."
    )
    min_freq: float | None = Field(
        None,
        ge=0,
        description="Lower band edge in Hz. Default: with wind.model flip, the grid's cutoff"
        " U/(2 cell) at the event's peak speed (the grid carries lower frequencies, and the"
        " noise only what it cannot; no noise when the cutoff is above max_freq); with a"
        f" prescribed wind, and for `treewind noise`, {STANDALONE_MIN_FREQ} Hz.",
    )
    max_freq: float = Field(7.0, gt=0, description="Upper band edge in Hz.")
    kappa: float = Field(1.0, ge=0, description="Length scale kappa of eq. 3.9 in m.")
    mean_wind: float = Field(1.0, gt=0, le=100, description="u_mean of eq. 3.9 in m/s.")
    texels_per_frame: float = Field(
        1.0, gt=0, description="Sampler speed through the texture (sampling: independent)."
    )
    sampling: Literal["coherent", "independent"] = Field(
        "coherent",
        description="coherent: the texture is a frozen field carried by the resolved wind,"
        " so nearby twigs share a gust; independent: the thesis's own straight path through"
        " the texture for each segment [Selino 2011, App. A].",
    )

    @model_validator(mode="after")
    def _band(self) -> NoiseConfig:
        if self.min_freq is not None and not self.max_freq > self.min_freq:
            raise ValueError(
                f"max_freq ({self.max_freq} Hz) must be greater than min_freq ({self.min_freq} Hz)"
            )
        return self


#: Smallest spectrum P_v (eq. 3.9) the texture can be built from, (m/s) Hz^-2 per unit:
#: far above float64's underflow once filtered, squared and averaged over 8192^2 texels.
MIN_SPECTRUM = 1e-200


def noise_problems(
    noise: NoiseConfig, fps: float, min_freq: float | None = None
) -> list[tuple[str, str]]:
    """(key, message) for a band the texture cannot hold at sample rate fps (Hz): above
    the Nyquist frequency fps / 2, or holding no frequency of the size x size grid (the
    radial frequencies |(f_x, f_y)|, f on the DFT grid of spacing fps / size, 0
    excluded, as `treewind.physics.noise.band_mask` builds them), or a spectrum that
    underflows in the band (`spectrum_problem`: an all-NaN texture otherwise).
    min_freq: the band's lower edge when noise.min_freq leaves it to the run (default
    the standalone one)."""
    import numpy as np

    if min_freq is None:
        min_freq = noise.min_freq if noise.min_freq is not None else STANDALONE_MIN_FREQ
    if problem := spectrum_problem(noise):
        return [problem]

    nyquist = fps / 2
    if noise.max_freq > nyquist:
        return [
            (
                "max_freq",
                f"{noise.max_freq} Hz is above the Nyquist frequency {nyquist:g} Hz of the"
                " noise sample rate (noise.fps, default time.fps); lower it or raise the fps",
            )
        ]
    f1d = np.fft.fftfreq(noise.size, d=1.0 / fps)
    for fx in np.unique(np.abs(f1d)):  # a row of the radial grid at a time
        f = np.hypot(fx, f1d)
        if np.any((f >= min_freq) & (f <= noise.max_freq) & (f > 0)):
            return []
    return [
        (
            "min_freq",
            f"the band [{min_freq:g}, {noise.max_freq}] Hz holds no frequency of a"
            f" {noise.size} x {noise.size} texture at {fps:g} Hz (spacing"
            f" {fps / noise.size:g} Hz); widen the band or raise noise.size",
        )
    ]


def spectrum_problem(noise: NoiseConfig) -> tuple[str, str] | None:
    """(key, message) when P_v = u_mean / (1 + kappa f / u_mean)^(5/3) [Selino 2011,
    eq. 3.9] falls below MIN_SPECTRUM at the band's top, max_freq (it decreases with f):
    a kappa of 1e300 m or a mean_wind of 1e-300 m/s leaves nothing to normalise. In
    logarithms, so that no power overflows."""
    ratio = noise.kappa * noise.max_freq / noise.mean_wind
    log_spectrum = math.log10(noise.mean_wind) - 5.0 / 3.0 * math.log10(1.0 + ratio)
    if log_spectrum >= math.log10(MIN_SPECTRUM):
        return None
    key = "mean_wind" if math.log10(noise.mean_wind) < math.log10(MIN_SPECTRUM) else "kappa"
    value = f"1e{log_spectrum:.0f}" if math.isfinite(log_spectrum) else "0"
    return (
        key,
        f"with kappa {noise.kappa:g} m and mean_wind {noise.mean_wind:g} m/s the spectrum"
        f" P_v is {value} at max_freq ({noise.max_freq:g} Hz), too small to"
        " make a texture from; bring kappa * max_freq / mean_wind nearer 1",
    )
