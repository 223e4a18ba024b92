"""The YAML configuration of a run: every key, its default, its unit, its allowed range.

This module is the one place where defaults live [STYLE §7]. Physics code never reads
these objects: launchers receive plain values taken from them.

`load_config(path)` reads a YAML file and validates it in one pass; every problem in the
file is reported together, each with its line and dotted key (`wind.profile.type`),
as a `ConfigError` (a `TreewindInputError`, so the CLI exits with status 2).

Paths of input files (tree files) are relative to the config file's folder; the output
folder `output.dir` is relative to the current directory.
"""

from __future__ import annotations

import difflib
import math
import re
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from treewind.errors import TreewindInputError

Vec3 = tuple[float, float, float]
Vec2 = tuple[float, float]


class StrictModel(BaseModel):
    """A config section: unknown keys are errors, not silently ignored."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)


# --- time ---------------------------------------------------------------------------


class TimeConfig(StrictModel):
    fps: float = Field(24.0, gt=0, le=1000, description="Output frames per second (Hz).")
    duration: float | None = Field(
        None, gt=0, description="Length of the run in s. Give this or `frames`; default 10 s."
    )
    frames: int | None = Field(None, ge=1, description="Number of frames. Give this or `duration`.")
    cfl: float = Field(
        1.0,
        gt=0,
        le=10,
        description="CFL number of the fluid: substeps move particles at most this many cells.",
    )
    max_substeps: int = Field(8, ge=1, le=1000, description="Most substeps per frame.")

    @model_validator(mode="after")
    def _one_length(self) -> TimeConfig:
        if self.duration is not None and self.frames is not None:
            raise ValueError("give one of time.duration or time.frames, not both")
        return self

    @property
    def frame_count(self) -> int:
        if self.frames is not None:
            return self.frames
        return max(1, round((self.duration if self.duration is not None else 10.0) * self.fps))


# --- domain -------------------------------------------------------------------------

#: Largest fluid grid accepted (cells); beyond this the run would not fit in memory.
MAX_CELLS = 50_000_000


class DomainConfig(StrictModel):
    size: Vec3 = Field(
        (40.0, 20.0, 20.0), description="Box extent (Lx, Ly, Lz) in m; x downwind, z up."
    )
    origin: Vec3 | None = Field(
        None,
        description="Lower corner of the box in m; default (0, -Ly/2, 0): inflow at x = 0,"
        " ground at z = 0.",
    )
    cell: float = Field(
        0.5, gt=0, description="Fluid cell size in m (1.6 for a stand, 0.25-0.5 for one tree)."
    )
    particles_per_cell: int = Field(8, ge=1, le=64, description="Target FLIP particles per cell.")
    lateral: Literal["periodic", "slip"] = Field("periodic", description="Boundary at the y faces.")

    @field_validator("size")
    @classmethod
    def _positive_size(cls, size: Vec3) -> Vec3:
        if any(not (s > 0 and math.isfinite(s)) for s in size):
            raise ValueError(f"every extent must be a positive length in m (got {list(size)})")
        return size

    @model_validator(mode="after")
    def _grid_fits(self) -> DomainConfig:
        counts = [s / self.cell for s in self.size]
        if min(counts) < 2:
            raise ValueError(
                f"domain.cell ({self.cell} m) must fit at least twice in every extent of"
                f" domain.size {list(self.size)}"
            )
        total = math.prod(math.ceil(c) for c in counts)
        if total > MAX_CELLS:
            raise ValueError(
                f"domain.size / domain.cell gives {total:,} cells, more than the {MAX_CELLS:,}"
                " that fit in memory; use a larger cell or a smaller box"
            )
        if self.origin is None:
            self.origin = (0.0, -self.size[1] / 2.0, 0.0)
        return self

    @property
    def upper(self) -> Vec3:
        return tuple(o + s for o, s in zip(self.origin, self.size, strict=True))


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
    restoring_time: float = Field(
        2.0,
        gt=0,
        description="Time scale in s relaxing slow particles toward the mean flow"
        " [Selino 2011, §3.4].",
    )
    ground_drag: bool = Field(
        True,
        description="With a log profile, the rough ground's drag holds the first layer at"
        " the log law (the coarse wind has no eddy viscosity to do it).",
    )
    transfer: Literal["flip", "apic"] = Field(
        "flip", description="Particle-grid transfer: flip (FLIP/PIC blend) or apic (affine)."
    )
    flip_ratio: float = Field(
        0.95, ge=0, le=1, description="FLIP/PIC blend of the grid-to-particle transfer."
    )
    pressure_tolerance: float = Field(
        1e-5, gt=0, lt=1, description="Relative residual at which the pressure solve stops."
    )
    prescribed_tke: float = Field(
        0.5, ge=0, description="Constant k in m^2/s^2 scaling the noise when model is prescribed."
    )

    @field_validator("profile", mode="before")
    @classmethod
    def _log_by_default(cls, profile: Any) -> Any:
        if isinstance(profile, dict) and "type" not in profile:
            return {"type": "log", **profile}
        return profile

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


class NoiseConfig(StrictModel):
    size: int = Field(512, ge=8, le=8192, description="Texture edge m in texels.")
    fps: float | None = Field(
        None, gt=0, description="Sample rate of the texture in Hz; default time.fps."
    )
    min_freq: float = Field(
        1.6, ge=0, description="Lower band edge in Hz (the FLIP grid carries lower)."
    )
    max_freq: float = Field(7.0, gt=0, description="Upper band edge in Hz.")
    kappa: float = Field(1.0, ge=0, description="Length scale kappa of eq. 3.9 in m.")
    mean_wind: float = Field(1.0, gt=0, description="u_mean of eq. 3.9 in m/s.")
    texels_per_frame: float = Field(1.0, gt=0, description="Sampler speed through the texture.")

    @model_validator(mode="after")
    def _band(self) -> NoiseConfig:
        if not self.max_freq > self.min_freq:
            raise ValueError(
                f"max_freq ({self.max_freq} Hz) must be greater than min_freq ({self.min_freq} Hz)"
            )
        return self


# --- trees --------------------------------------------------------------------------


class MaterialConfig(StrictModel):
    """Wood, varying with age: thin (young) segments are softer and lighter
    [Selino 2011, §3.4 after Akagi & Kitajima 2006; rule in treewind.trees.wood]."""

    youngs_modulus: float = Field(9.5e9, gt=0, description="E of mature green wood in Pa.")
    density: float = Field(800.0, gt=0, description="Mature green wood density in kg/m^3.")
    juvenile_stiffness_ratio: float = Field(
        0.6, gt=0, le=1, description="E of a new twig as a fraction of mature E."
    )
    juvenile_density_ratio: float = Field(
        0.85, gt=0, le=1, description="Density of a new twig as a fraction of mature density."
    )
    mature_radius: float = Field(0.05, gt=0, description="Radius in m from which wood is mature.")


class LeafRuleConfig(StrictModel):
    """Leaves for sources that have none (QSM, skeleton): twigs carry them per metre."""

    per_metre: float = Field(40.0, ge=0, description="Leaves per metre of twig (0: leafless).")
    max_radius: float = Field(0.01, gt=0, description="Segments thinner than this (m) are twigs.")
    length: float = Field(0.08, gt=0, description="Leaf blade length in m.")
    width: float = Field(0.06, gt=0, description="Leaf blade width in m.")
    petiole: float = Field(0.03, ge=0, description="Leaf base distance from the twig axis in m.")
    tilt: float = Field(45.0, ge=0, le=90, description="Angle between leaf and twig in degrees.")


class TreePlacement(StrictModel):
    position: Vec3 = Field((0.0, 0.0, 0.0), description="Base of the trunk in world m.")
    rotation: float = Field(0.0, description="Rotation about z in degrees.")
    scale: float = Field(1.0, gt=0, le=100, description="Uniform scale of the tree.")
    seed: int | None = Field(
        None, ge=0, description="Seed of this tree; default drawn from the run seed."
    )
    material: MaterialConfig | None = Field(
        None, description="Wood of this tree; default branches.material."
    )

    @field_validator("file", mode="after", check_fields=False)
    @classmethod
    def _file_exists(cls, file: Path | None, info: ValidationInfo) -> Path | None:
        if file is None:
            return None
        base = (info.context or {}).get("base_dir")
        resolved = file if file.is_absolute() or base is None else Path(base) / file
        if not resolved.is_file():
            raise ValueError(f"file not found: {resolved}")
        return resolved


class WeberPennSource(TreePlacement):
    """A Weber & Penn 1995 parametric tree: an Arbaro species file and/or parameters."""

    source: Literal["weberpenn"]
    species: str | None = Field(None, description="Name of a bundled species preset.")
    file: Path | None = Field(
        None, description="Arbaro XML species file (relative to this config)."
    )
    params: dict[str, float | int | str] = Field(
        default_factory=dict,
        description="Weber-Penn parameters overriding the species ('1Branches': 50).",
    )

    @field_validator("species")
    @classmethod
    def _known_species(cls, species: str | None) -> str | None:
        from treewind.trees.load import available_presets

        if species is not None and species not in available_presets():
            raise ValueError(
                f"unknown species preset '{species}'; available:"
                f" {', '.join(available_presets()) or 'none'}"
            )
        return species

    @model_validator(mode="after")
    def _one_base(self) -> WeberPennSource:
        if self.species is not None and self.file is not None:
            raise ValueError("give one of species or file, not both")
        if self.species is None and self.file is None and not self.params:
            raise ValueError("a weberpenn tree needs a species, a file or params")
        return self


class QsmSource(TreePlacement):
    """A cylinder model of a real tree from terrestrial LiDAR."""

    source: Literal["qsm"]
    file: Path = Field(description="TreeQSM .mat or text file, or SimpleForest CSV.")
    format: Literal["auto", "treeqsm_mat", "treeqsm_txt", "simpleforest_csv"] = "auto"
    columns: list[str] | None = Field(
        None, description="Column layout of a TreeQSM text file without a header row."
    )
    leaves: LeafRuleConfig = Field(default_factory=LeafRuleConfig)


class SkeletonSource(TreePlacement):
    """A plain skeleton CSV: id, parent, start xyz, end xyz, radius."""

    source: Literal["skeleton"]
    file: Path = Field(description="Skeleton CSV file.")
    leaves: LeafRuleConfig = Field(default_factory=LeafRuleConfig)


TreeSource = Annotated[WeberPennSource | QsmSource | SkeletonSource, Field(discriminator="source")]


class StandConfig(StrictModel):
    """Many trees from one template, placed by grid, jittered grid or list."""

    layout: Literal["grid", "jittered", "list"] = "grid"
    tree: TreeSource
    rows: int | None = Field(None, ge=1, description="Trees along x (grid layouts).")
    cols: int | None = Field(None, ge=1, description="Trees along y (grid layouts).")
    spacing: Vec2 = Field((5.0, 5.0), description="Grid spacing (dx, dy) in m.")
    jitter: float = Field(0.0, ge=0, description="Largest random offset in m (jittered layout).")
    origin: Vec2 = Field((10.0, 0.0), description="Centre of the first row in m.")
    positions: list[Vec2] | None = Field(
        None, description="Tree positions (x, y) in m (list layout)."
    )

    @model_validator(mode="after")
    def _layout_keys(self) -> StandConfig:
        if self.layout == "list":
            if not self.positions:
                raise ValueError("layout 'list' needs positions: [[x, y], ...]")
        elif self.rows is None or self.cols is None:
            raise ValueError(f"layout '{self.layout}' needs rows and cols")
        if self.layout == "jittered" and self.jitter <= 0:
            raise ValueError("layout 'jittered' needs jitter > 0 (in m)")
        return self


# --- branches, coupling -------------------------------------------------------------


class StreamliningConfig(StrictModel):
    enabled: bool = False
    vogel_exponent: float = Field(
        -0.5, ge=-1, le=0, description="Vogel exponent b: area ~ (U/U_ref)^b."
    )
    reference_speed: float = Field(
        5.0, gt=0, description="U_ref in m/s below which leaves keep their area."
    )


class BranchesConfig(StrictModel):
    model: Literal["articulated", "independent"] = Field(
        "articulated",
        description="articulated: Quigley et al. 2017; independent: the thesis's model.",
    )
    damping_ratio: float = Field(
        0.1, ge=0, le=2, description="Damping ratio of each joint's oscillator."
    )
    drag_coefficient: float = Field(
        1.2, gt=0, description="C_d of wood (a cylinder in cross flow)."
    )
    leaf_drag_coefficient: float = Field(0.3, gt=0, description="C_d of leaves per unit leaf area.")
    leaf_mass_per_area: float = Field(
        0.1, ge=0, description="Mass of leaves per one-sided area in kg/m^2 (fresh leaves)."
    )
    independent_frequency: float = Field(
        2.0, gt=0, description="Natural frequency of every joint of the independent model, Hz."
    )
    min_joint_radius: float = Field(
        0.002, ge=0, description="Joints are never thinner than this (m): a twig tip's wood."
    )
    twist_stiffness_ratio: float | None = Field(
        None,
        gt=0,
        le=10,
        description="Twist over bending joint stiffness; default from wood's shear modulus"
        " G = E/16 (1/8). Coupled stands in strong wind may need 1.",
    )
    streamlining: StreamliningConfig = Field(default_factory=StreamliningConfig)
    material: MaterialConfig = Field(default_factory=MaterialConfig)


class CouplingConfig(StrictModel):
    two_way: bool | None = Field(
        None,
        description="Trees slow the wind; default on with wind.model flip, off with prescribed.",
    )
    proxy_radius_scale: float = Field(
        1.0, gt=0, description="Proxy sphere radius as a multiple of the cell."
    )
    permeability: float = Field(
        0.5, ge=0, le=1, description="0: proxies stop the air; 1: no drag on it."
    )


# --- output -------------------------------------------------------------------------

_SLICE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")


class CacheOutput(StrictModel):
    enabled: bool = True
    every: int = Field(1, ge=1, description="Write a cache frame every N frames.")
    particle_sample: int = Field(0, ge=0, description="Particles stored per frame (0: none).")


class GltfOutput(StrictModel):
    enabled: bool = True
    per_tree: bool = Field(False, description="One .glb per tree instead of one for the stand.")
    max_joints: int | None = Field(
        None, ge=1, description="Merge segment chains down to this many joints."
    )
    quantize: bool = Field(False, description="Store rotations as normalised int16.")


class UsdOutput(StrictModel):
    enabled: bool = Field(True, description="Write usd/stand.usdc at the end of the run.")
    every: int = Field(1, ge=1, description="Keep every N-th cached frame (and the last).")
    first: int | None = Field(None, ge=1, description="First frame to keep (default: 1).")
    last: int | None = Field(None, ge=1, description="Last frame to keep (default: the end).")


class SliceConfig(StrictModel):
    axis: Literal["x", "y", "z"] = Field(description="Normal of the plane.")
    at: float = Field(description="Position of the plane along its axis in m.")


class ExrOutput(StrictModel):
    every: int = Field(1, ge=1, description="Write slices every N frames.")
    half: bool = Field(False, description="Store half floats instead of float32.")
    slices: dict[str, SliceConfig] = Field(
        default_factory=dict, description="Named planes of the wind."
    )

    @field_validator("slices")
    @classmethod
    def _names(cls, slices: dict[str, SliceConfig]) -> dict[str, SliceConfig]:
        for name in slices:
            if not _SLICE_NAME.match(name):
                raise ValueError(
                    f"slice name '{name}' must be letters, digits, '_' or '-' (it names files)"
                )
        return slices


class OutputConfig(StrictModel):
    dir: Path = Field(
        Path("out/run"), description="Output folder, relative to the current directory."
    )
    cache: CacheOutput = Field(default_factory=CacheOutput)
    gltf: GltfOutput = Field(default_factory=GltfOutput)
    exr: ExrOutput = Field(default_factory=ExrOutput)
    usd: UsdOutput = Field(default_factory=UsdOutput)


# --- the whole file -----------------------------------------------------------------


class TreewindConfig(StrictModel):
    """A treewind run, as read from YAML. Every value has a default but the trees."""

    seed: int = Field(
        0, ge=0, description="The one seed of the run; sub-seeds are spawned from it."
    )
    time: TimeConfig = Field(default_factory=TimeConfig)
    domain: DomainConfig = Field(default_factory=DomainConfig)
    wind: WindConfig = Field(default_factory=WindConfig)
    turbulence: TurbulenceConfig = Field(default_factory=TurbulenceConfig)
    noise: NoiseConfig = Field(default_factory=NoiseConfig)
    trees: list[TreeSource] = Field(default_factory=list, description="Single trees.")
    stand: StandConfig | None = Field(None, description="A stand of trees from one template.")
    branches: BranchesConfig = Field(default_factory=BranchesConfig)
    coupling: CouplingConfig = Field(default_factory=CouplingConfig)
    output: OutputConfig = Field(default_factory=OutputConfig)

    @model_validator(mode="after")
    def _resolve_defaults(self) -> TreewindConfig:
        """Fill in defaults that depend on other sections."""
        if self.coupling.two_way is None:
            self.coupling.two_way = self.wind.model == "flip"
        if self.noise.fps is None:
            self.noise.fps = self.time.fps
        return self


def combination_problems(config: TreewindConfig) -> list[tuple[tuple, str]]:
    """Values that are each valid but impossible together: [(location, message)]."""
    problems = []
    nyquist = config.noise.fps / 2
    if config.noise.max_freq > nyquist:
        problems.append(
            (
                ("noise", "max_freq"),
                f"{config.noise.max_freq} Hz is above the Nyquist frequency {nyquist:g} Hz of the"
                " noise sample rate (noise.fps, default time.fps); lower it or raise the fps",
            )
        )
    if config.coupling.two_way and config.wind.model == "prescribed":
        problems.append(
            (
                ("coupling", "two_way"),
                "two-way coupling needs wind.model: flip (a prescribed wind cannot feel the"
                " trees); set coupling.two_way: false or wind.model: flip",
            )
        )
    if config.wind.model == "flip" and config.wind.direction % 360.0 != 0.0:
        problems.append(
            (
                ("wind", "direction"),
                "the FLIP box blows along +x (inflow at x = 0); with wind.model: flip keep"
                " wind.direction: 0 and turn the trees (trees[].rotation) instead",
            )
        )
    lower, upper = config.domain.origin, config.domain.upper
    for name, plane in config.output.exr.slices.items():
        i = "xyz".index(plane.axis)
        if not lower[i] <= plane.at <= upper[i]:
            problems.append(
                (
                    ("output", "exr", "slices", name, "at"),
                    f"{plane.at} m is outside the domain, which spans {plane.axis} in"
                    f" [{lower[i]:g}, {upper[i]:g}] m",
                )
            )
    return problems


# --- loading with line numbers ------------------------------------------------------


class ConfigError(TreewindInputError):
    """A config file that does not validate; the message lists every problem."""


def load_config(path: str | Path) -> TreewindConfig:
    """Read and validate a YAML config; raise ConfigError naming file, lines and keys."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: config file not found.") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read the config file ({exc}).") from None
    return parse_config(text, source=str(path), base_dir=path.resolve().parent)


def parse_config(
    text: str, source: str = "<string>", base_dir: Path | None = None
) -> TreewindConfig:
    """Validate YAML text; `source` names it in errors, `base_dir` anchors tree files."""
    data, marks, problems = _load_yaml(text, source)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(
            f"{source}: the top level must be a mapping of sections (seed, time, ...)."
        )
    if "axes" in data and "base" in data:
        raise ConfigError(
            f"{source}: this is a sweep file (base, axes), not a run config; run it with"
            f" 'treewind sweep {source}'."
        )
    errors = [(line, key, msg) for line, key, msg in problems]
    try:
        config = TreewindConfig.model_validate(
            data, context={"base_dir": base_dir if base_dir is not None else Path.cwd()}
        )
    except ValidationError as exc:
        errors += [_describe(err, data, marks) for err in exc.errors()]
        config = None
    if config is not None:
        for loc, msg in combination_problems(config):
            errors.append(_describe({"loc": loc, "type": "combination", "msg": msg}, data, marks))
    if errors:
        errors.sort(key=lambda e: (e[0] or 0, e[1]))
        noun = "error" if len(errors) == 1 else "errors"
        lines = [f"{source}: {len(errors)} {noun} in the config:"]
        for line, key, msg in errors:
            lines.append(f"  {source}:{line or 1}: {key or '(top level)'}: {msg}")
        raise ConfigError("\n".join(lines))
    return config


def _load_yaml(text: str, source: str) -> tuple[Any, dict[tuple, int], list]:
    """Parse YAML; return (data, marks, problems).

    marks maps a location tuple (keys and list indices) to its 1-based line: of the key
    for a mapping entry, of the item for a list entry. problems lists duplicate keys.
    """
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark else source
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(f"{where}: YAML syntax error: {problem}.") from None
    marks: dict[tuple, int] = {}
    problems: list = []

    def walk(node, loc: tuple) -> None:
        if isinstance(node, yaml.MappingNode):
            seen: dict = {}
            for key_node, value_node in node.value:
                key = _scalar_key(key_node)
                here = loc + (key,)
                if key in seen:
                    problems.append(
                        (
                            key_node.start_mark.line + 1,
                            _dotted(here),
                            f"duplicate key (first given on line {seen[key]})",
                        )
                    )
                seen[key] = key_node.start_mark.line + 1
                marks[here] = key_node.start_mark.line + 1
                walk(value_node, here)
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                marks[loc + (i,)] = item.start_mark.line + 1
                walk(item, loc + (i,))

    if root is not None:
        marks[()] = root.start_mark.line + 1
        walk(root, ())
    return data, marks, problems


def _scalar_key(node) -> Any:
    """The Python value of a mapping key node, as yaml.safe_load builds it."""
    if isinstance(node, yaml.ScalarNode):
        return yaml.SafeLoader("").construct_object(node)
    return str(node.value)


def _dotted(loc: tuple) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _describe(err: dict, data: Any, marks: dict[tuple, int]) -> tuple[int | None, str, str]:
    """One pydantic error -> (line, dotted key, message) in the YAML's own terms."""
    loc = tuple(err["loc"])
    yaml_loc: tuple = ()
    node = data
    tail: list = []
    for i, part in enumerate(loc):
        if isinstance(node, dict) and part in node:
            yaml_loc += (part,)
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            yaml_loc += (part,)
            node = node[part]
        elif i == len(loc) - 1:
            tail.append(part)  # a missing key
        # else: a discriminated-union tag that pydantic inserts; not in the YAML
    line = marks.get(yaml_loc)
    key = _dotted(yaml_loc + tuple(tail))
    kind = err["type"]
    if kind == "extra_forbidden":
        allowed = _allowed_keys(loc[:-1], data)
        msg = "unknown key"
        if allowed:
            close = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
            if close:
                msg += f" (did you mean '{close[0]}'?)"
            msg += f"; allowed here: {', '.join(allowed)}"
    elif kind == "missing":
        msg = "required key is missing"
    elif kind in ("union_tag_invalid", "union_tag_not_found"):
        ctx = err.get("ctx", {})
        tag_key = ctx.get("discriminator", "").strip("'")
        key = _dotted(yaml_loc + (tag_key,))
        line = marks.get(yaml_loc + (tag_key,), line)
        expected = ctx.get("expected_tags") or ", ".join(repr(t) for t in _union_tags(loc, tag_key))
        if kind == "union_tag_invalid":
            msg = f"input should be one of {expected} (got {ctx.get('tag')!r})"
        else:
            msg = f"required key is missing; it selects the kind, one of {expected}"
    else:
        msg = err["msg"]
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, ") :]
        msg = msg[:1].lower() + msg[1:]
        echo = kind not in ("model_type", "dict_type", "value_error", "combination")
        if echo and "input" in err and not isinstance(err["input"], dict | list):
            msg += f" (got {err['input']!r})"
    return line, key, msg


def _allowed_keys(loc: tuple, data: Any) -> list[str]:
    """The field names of the model at pydantic location `loc`, for 'did you mean'."""
    annotation: Any = TreewindConfig
    for part in loc:
        annotation = _step(annotation, part)
        if annotation is None:
            return []
    model = _as_model(annotation, None)
    return list(model.model_fields) if model is not None else []


def _union_tags(loc: tuple, tag_key: str) -> list[str]:
    """The allowed values of discriminator `tag_key` of the union at `loc`."""
    annotation: Any = TreewindConfig
    for part in loc:
        annotation = _step(annotation, part)
        if annotation is None:
            return []
    tags = []
    for alt in _unwrap(annotation):
        if isinstance(alt, type) and issubclass(alt, BaseModel) and tag_key in alt.model_fields:
            tags += list(typing.get_args(alt.model_fields[tag_key].annotation))
    return tags


def _unwrap(annotation: Any) -> list[Any]:
    """The alternatives of a union/Optional/Annotated annotation."""
    origin = typing.get_origin(annotation)
    if origin is Annotated:
        return _unwrap(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType):
        return [a for arg in typing.get_args(annotation) for a in _unwrap(arg)]
    return [annotation]


def _as_model(annotation: Any, tag: Any) -> type[BaseModel] | None:
    models = [a for a in _unwrap(annotation) if isinstance(a, type) and issubclass(a, BaseModel)]
    if tag is not None:
        for model in models:
            for name in ("type", "source"):
                field = model.model_fields.get(name)
                if field is not None and tag in typing.get_args(field.annotation):
                    return model
    return models[0] if len(models) == 1 else None


def _step(annotation: Any, part: Any) -> Any:
    """Annotation one location part further in (fields, list items, dict values, tags)."""
    for alt in _unwrap(annotation):
        origin = typing.get_origin(alt)
        if isinstance(alt, type) and issubclass(alt, BaseModel):
            if part in alt.model_fields:
                return alt.model_fields[part].annotation
        elif origin is list and isinstance(part, int):
            return typing.get_args(alt)[0]
        elif origin is dict and isinstance(part, str):
            return typing.get_args(alt)[1]
    model = _as_model(annotation, part)  # a discriminator tag
    return model if model is not None and len(_unwrap(annotation)) > 1 else None


def dump_resolved(config: TreewindConfig) -> str:
    """The config with every default filled in, as YAML."""
    return yaml.safe_dump(config.model_dump(mode="json"), sort_keys=False, default_flow_style=False)
