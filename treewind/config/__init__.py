"""The YAML configuration of a run: every key, its default, its unit, its allowed range.

This package is the one place where defaults live [STYLE §7]. Physics code never reads
these objects: launchers receive plain values taken from them.

`load_config(path)` reads a YAML file and validates it in one pass; every problem in the
file is reported together, each with its line and dotted key (`wind.profile.type`),
as a `ConfigError` (a `TreewindInputError`, so the CLI exits with status 2).

Paths of input files (tree files) are relative to the config file's folder; the output
folder `output.dir` is relative to the current directory.

The schema, by subject: `base` (StrictModel), `time_domain` (time:, domain:), `wind`
(wind:, turbulence:, noise:), `trees` (trees:, stand:, branches:, coupling:), `output`
(output:) and `run` (the whole file, loading and dumping it). `yaml_errors` turns YAML
and pydantic errors into messages with file, line and dotted key, for any model.
"""

from treewind.config.base import StrictModel, Vec2, Vec3
from treewind.config.output import (
    CacheOutput,
    ExrOutput,
    GltfOutput,
    OutputConfig,
    SliceConfig,
    UsdOutput,
)
from treewind.config.run import (
    ConfigError,
    TreewindConfig,
    combination_problems,
    dump_resolved,
    event_peak_speed,
    load_config,
    noise_band,
    parse_config,
    results_difference,
)
from treewind.config.time_domain import MAX_CELLS, DomainConfig, TimeConfig
from treewind.config.trees import (
    BranchesConfig,
    CouplingConfig,
    LeafRuleConfig,
    MaterialConfig,
    QsmSource,
    SkeletonSource,
    StandConfig,
    StreamliningConfig,
    TreePlacement,
    TreeSource,
    WeberPennSource,
)
from treewind.config.wind import (
    STANDALONE_MIN_FREQ,
    GustConfig,
    LogProfile,
    NoiseConfig,
    PowerProfile,
    TurbulenceConfig,
    UniformProfile,
    WindConfig,
    WindKey,
    WindProfile,
    noise_problems,
)

__all__ = [
    "noise_problems",
    "noise_band",
    "event_peak_speed",
    "STANDALONE_MIN_FREQ",
    "MAX_CELLS",
    "BranchesConfig",
    "CacheOutput",
    "ConfigError",
    "CouplingConfig",
    "DomainConfig",
    "ExrOutput",
    "GltfOutput",
    "GustConfig",
    "LeafRuleConfig",
    "LogProfile",
    "MaterialConfig",
    "NoiseConfig",
    "OutputConfig",
    "PowerProfile",
    "QsmSource",
    "SkeletonSource",
    "SliceConfig",
    "StandConfig",
    "StrictModel",
    "StreamliningConfig",
    "TimeConfig",
    "TreePlacement",
    "TreeSource",
    "TreewindConfig",
    "TurbulenceConfig",
    "UniformProfile",
    "UsdOutput",
    "Vec2",
    "Vec3",
    "WeberPennSource",
    "WindConfig",
    "WindKey",
    "WindProfile",
    "combination_problems",
    "dump_resolved",
    "load_config",
    "parse_config",
    "results_difference",
]
