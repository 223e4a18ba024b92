"""The whole run config: `TreewindConfig` (its sections and the defaults that depend on
other sections), `combination_problems` (values each valid but impossible together),
reading it from YAML (`load_config`, `parse_config`, raising `ConfigError`) and writing
it back resolved (`dump_resolved`)."""

from __future__ import annotations

from pathlib import Path

import yaml
from pydantic import Field, model_validator

from treewind.config.base import StrictModel
from treewind.config.output import OutputConfig
from treewind.config.time_domain import DomainConfig, TimeConfig
from treewind.config.trees import BranchesConfig, CouplingConfig, StandConfig, TreeSource
from treewind.config.wind import (
    STANDALONE_MIN_FREQ,
    NoiseConfig,
    TurbulenceConfig,
    WindConfig,
    noise_problems,
)
from treewind.config.yaml_errors import validate_yaml
from treewind.errors import TreewindInputError
from treewind.yamlio import read_yaml_file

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
        turbulent = self.wind.inflow.model != "none" and self.wind.model == "flip"
        if self.turbulence.closure is None:
            self.turbulence.closure = "les" if turbulent else "rans"
        if self.wind.flip_ratio is None:
            self.wind.flip_ratio = 0.99 if turbulent else 0.95
        return self


def event_peak_speed(config: TreewindConfig) -> float:
    """The event's largest speed at the reference height, m/s (its keys; gusts not
    counted). The noise's band and texel follow it: a property of the event, not of
    the run's length, so a run stopped early or extended gives the same frames."""
    return float(max(key.speed for key in config.wind.event))


def noise_band(config: TreewindConfig) -> tuple[float, float] | None:
    """The run's noise band (Hz): (noise.min_freq, noise.max_freq) when set; by default,
    with the FLIP wind, from the grid's cutoff U / (2 cell) at the event's peak speed
    (the noise carries only what the grid cannot, issue 19; `event_peak_speed`; U / (4
    cell) with a turbulent inflow, whose box keeps wavelengths of four cells up), and
    None when that cutoff
    leaves no frequency of the texture below max_freq (the grid holds the whole band:
    no noise); with a prescribed wind from the standalone edge."""
    n = config.noise
    if n.min_freq is not None:
        return n.min_freq, n.max_freq
    if config.wind.model != "flip":
        return STANDALONE_MIN_FREQ, n.max_freq
    cutoff = event_peak_speed(config) / (2.0 * config.domain.cell)
    if config.wind.inflow.model != "none":
        # the turbulent inflow's box keeps wavelengths of four cells and more
        # (`physics.mann`, grid_cell): the noise carries the rest, from U / (4 cell)
        cutoff = event_peak_speed(config) / (4.0 * config.domain.cell)
    if cutoff >= n.max_freq or noise_problems(n, n.fps, cutoff):
        return None
    return cutoff, n.max_freq


def combination_problems(config: TreewindConfig) -> list[tuple[tuple, str]]:
    """Values that are each valid but impossible together: [(location, message)]."""
    band = noise_band(config)
    problems = [
        (("noise", key), message)
        for key, message in noise_problems(config.noise, config.noise.fps, band and band[0])
        if band is not None or key != "min_freq"
    ]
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
    if config.wind.model == "flip" and config.turbulence.closure == "les":
        if not config.turbulence.enabled:
            problems.append(
                (
                    ("turbulence", "enabled"),
                    "the LES closure (turbulence.closure: les, the default with a turbulent"
                    " inflow) carries the sub-grid tke on the wind particles, so it needs"
                    " turbulence.enabled: true; for no noise on top set turbulence.alpha: 0,"
                    " or choose turbulence.closure: rans",
                )
            )
        if not config.wind.eddy_viscosity:
            problems.append(
                (
                    ("wind", "eddy_viscosity"),
                    "the LES closure is an eddy viscosity: with turbulence.closure: les keep"
                    " wind.eddy_viscosity: true",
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
    """Read and validate a YAML config; raise ConfigError naming file, lines and keys
    (a file too large, not UTF-8, or beyond the YAML bounds of `yaml_errors` too)."""
    path = Path(path)
    text = read_yaml_file(path, ConfigError, "config file")
    return parse_config(text, source=str(path), base_dir=path.resolve().parent)


def parse_config(
    text: str, source: str = "<string>", base_dir: Path | None = None
) -> TreewindConfig:
    """Validate YAML text; `source` names it in errors, `base_dir` anchors tree files."""

    def sweep_file(data: dict) -> str | None:
        if "axes" in data and "base" in data:
            return (
                "this is a sweep file (base, axes), not a run config; run it with"
                f" 'treewind sweep {source}'."
            )
        return None

    return validate_yaml(
        text,
        TreewindConfig,
        source=source,
        context={"base_dir": base_dir if base_dir is not None else Path.cwd()},
        error=ConfigError,
        what="the config",
        top_level="a mapping of sections (seed, time, ...)",
        check_data=sweep_file,
        check_model=combination_problems,
    )


def dump_resolved(config: TreewindConfig) -> str:
    """The config with every default filled in, as YAML."""
    return yaml.safe_dump(config.model_dump(mode="json"), sort_keys=False, default_flow_style=False)


#: Keys of a resolved config that say where a run is written, not what it computes: a
#: run folder moved or copied elsewhere (and so its output.dir) is still the same run.
PLACEMENT_KEYS = (("output", "dir"),)


def results_config(data: dict) -> dict:
    """The resolved config `data` (a mapping, as `dump_resolved` writes it) without its
    `PLACEMENT_KEYS`: what defines a run's results."""
    out = dict(data)
    for path in PLACEMENT_KEYS:
        node = out
        for key in path[:-1]:
            if not isinstance(node.get(key), dict):
                break
            node[key] = node = dict(node[key])
        else:
            node.pop(path[-1], None)
    return out


def results_difference(recorded: object, config: TreewindConfig) -> str | None:
    """None when the resolved config `recorded` (a run's config.resolved.yaml, loaded)
    defines the same results as `config`; else the dotted key of the first difference
    ('wind.event[0].speed', or '(top level)' when `recorded` is not a mapping)."""
    if not isinstance(recorded, dict):
        return "(top level)"
    current = config.model_dump(mode="json")
    return _first_difference(results_config(recorded), results_config(current), "")


def _first_difference(a: object, b: object, where: str) -> str | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in list(a) + [k for k in b if k not in a]:
            here = f"{where}.{key}" if where else str(key)
            if key not in a or key not in b:
                return here
            found = _first_difference(a[key], b[key], here)
            if found:
                return found
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return where or "(top level)"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            found = _first_difference(x, y, f"{where}[{i}]")
            if found:
                return found
        return None
    return None if a == b else (where or "(top level)")
