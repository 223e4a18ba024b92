"""A sweep file: a base run config, overrides for every run, and axes of values at
dotted keys, expanded into one resolved config per run (`treewind sweep`).

    base: demo.yaml                   # a run config, relative to this file
    set: {time.duration: 2.0}         # applied to every run
    axes:                             # dotted key -> values
      wind.event[0].speed: [3, 6]     #   a list
      trees[0].seed: range(2)         #   range(stop) / range(start, stop[, step])
      branches.damping_ratio: linspace(0.05, 0.2, 4)
    combine: product                  # product (every combination) or zip (in step)
    output: out/sweep_example
    analyze: {start: 1.0, select: tips}

A dotted key walks the run config: names through mappings (missing sections are
created), [i] through lists (the item must exist in the base). The value is set before
validation, so a typo in a key or a bad value is reported as in any run config, with
the file and line of the run's own config.yaml.

Bounds, checked before anything is expanded: at most `MAX_SWEEP_RUNS` runs (the product
of the axes' lengths, or their common length with zip; an axis of range(10**9) is
counted, not listed), and at most `MAX_SWEEP_CONFIG_CHARS` characters of run configs in
all (runs x the size of the base config and the sweep file), since every run's config
is held in memory and validated before the first run starts. The sweep file and the
base config are read as any YAML config is (`treewind.config.yaml_errors`: size,
nesting and aliases bounded, UTF-8).
"""

from __future__ import annotations

import copy
import itertools
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import Field, field_validator

from treewind.config import StrictModel, TreewindConfig, parse_config
from treewind.config.base import FsPath
from treewind.config.yaml_errors import validate_yaml
from treewind.errors import TreewindInputError, excerpt, short
from treewind.yamlio import format_problems, load_yaml_with_lines, read_yaml_file

#: Most runs of one sweep: each is validated before the first starts, and each runs
#: for minutes; a larger study is several sweeps.
MAX_SWEEP_RUNS = 10_000
#: Most characters of run configs a sweep expands to (runs x (base config + sweep
#: file)): the runs' configs are held in memory together, as data and as text, about 2
#: bytes per character (500 runs of the 2 kB demo config: 2.3 MB).
MAX_SWEEP_CONFIG_CHARS = 50_000_000


class SweepError(TreewindInputError):
    """A sweep file that cannot be expanded into runs."""


class AnalyzeOptions(StrictModel):
    """What `treewind analyze` summarises of each run (its options of the same name)."""

    start: float | None = Field(None, ge=0, description="Window start, s (default: all).")
    end: float | None = Field(None, gt=0, description="Window end, s (default: all).")
    select: str = Field("tips", description="Tracks: tips | all | order:N | above:H.")
    plots: bool = Field(True, description="Each run's PNG plots too (about 3 s a run).")


class SweepSpec(StrictModel):
    """The sweep file, as read from YAML."""

    base: FsPath = Field(description="The run config every run starts from.")
    set: dict[str, Any] = Field(default_factory=dict, description="Overrides for every run.")
    axes: dict[str, Any] = Field(
        min_length=1,
        description=f"Dotted key -> values; at most {MAX_SWEEP_RUNS:,} runs in all.",
    )
    combine: Literal["product", "zip"] = Field("product", description="How axes combine.")
    output: FsPath | None = Field(None, description="Folder of the sweep (default out/<name>).")
    analyze: AnalyzeOptions = Field(default_factory=AnalyzeOptions)
    source: Path = Field(Path("<sweep>"), exclude=True, description="The sweep file (set on load).")

    @field_validator("axes")
    @classmethod
    def _values(cls, axes: dict) -> dict:
        return {key: axis_values(key, spec) for key, spec in axes.items()}

    @property
    def run_count(self) -> int:
        """The number of runs: the product of the axes' lengths, or the longest with zip."""
        lengths = [len(values) for values in self.axes.values()]
        return math.prod(lengths) if self.combine == "product" else max(lengths, default=0)


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: its name, its parameters and its config."""

    index: int
    name: str  #: folder name under <sweep>/runs/
    params: dict  #: dotted key -> value of this run
    data: dict  #: the run config as a plain mapping (base + set + params)


_RANGE = re.compile(r"^\s*range\(([^)]*)\)\s*$")
_LINSPACE = re.compile(r"^\s*linspace\(([^)]*)\)\s*$")


def axis_values(key: str, spec: Any) -> list:
    """The values of one axis: a non-empty list, 'range(...)' or 'linspace(a, b, n)' of
    finite ends, at most MAX_SWEEP_RUNS of them (counted before any is listed)."""
    axis = f"axis {excerpt(key)}"
    if isinstance(spec, list):
        if not spec:
            raise ValueError(f"{axis} has no values")
        _check_count(axis, len(spec))
        return spec
    if isinstance(spec, str):
        if m := _RANGE.match(spec):
            try:
                values = range(*(int(a) for a in m.group(1).split(",")))
            except (ValueError, TypeError):
                raise ValueError(
                    f"{axis}: {excerpt(spec)} is not range(stop), range(start, stop) or"
                    " range(start, stop, step) with integers"
                ) from None
            _check_count(axis, _length(values))
            if not values:
                raise ValueError(f"{axis}: {excerpt(spec)} is empty")
            return list(values)
        if m := _LINSPACE.match(spec):
            try:
                a, b, n = (s.strip() for s in m.group(1).split(","))
                a, b, n = float(a), float(b), int(n)
            except ValueError:
                raise ValueError(
                    f"{axis}: {excerpt(spec)} is not linspace(start, stop, count)"
                ) from None
            if not (math.isfinite(a) and math.isfinite(b)):
                raise ValueError(f"{axis}: {excerpt(spec)} needs finite start and stop")
            if n < 1:
                raise ValueError(f"{axis}: {excerpt(spec)} needs a count of at least 1")
            _check_count(axis, n)
            return [a + (b - a) * i / (n - 1) if n > 1 else a for i in range(n)]
    raise ValueError(
        f"{axis}: values must be a list, 'range(...)' or 'linspace(a, b, n)' (got {excerpt(spec)})"
    )


def _length(values: range) -> int:
    """len(values), also past the C size limit (range(10**30))."""
    try:
        return len(values)
    except OverflowError:
        return (values.stop - values.start) // values.step


def _check_count(axis: str, count: int) -> None:
    if count > MAX_SWEEP_RUNS:
        raise ValueError(
            f"{axis} has {count:,} values, more than the {MAX_SWEEP_RUNS:,} runs a sweep may have"
        )


_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


def parse_key(key: str) -> list[str | int]:
    """'wind.event[1].speed' -> ['wind', 'event', 1, 'speed']."""
    parts: list[str | int] = []
    for i, piece in enumerate(key.split(".")):
        pos = 0
        while pos < len(piece):
            m = _TOKEN.match(piece, pos)
            if m is None or (m.group(1) is not None and pos > 0):
                raise SweepError(
                    f"{excerpt(key)} is not a dotted key (names separated by dots, list items"
                    " as [i], e.g. wind.event[1].speed)"
                )
            parts.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
            pos = m.end()
        if not piece or (i == 0 and isinstance(parts[0], int)):
            raise SweepError(f"{excerpt(key)} is not a dotted key (e.g. wind.event[1].speed)")
    return parts


def set_key(data: dict, key: str, value: Any) -> None:
    """Set `value` at dotted `key` in the nested mapping `data` (in place)."""
    parts = parse_key(key)
    node: Any = data
    walked = ""
    for part, following in zip(parts[:-1], parts[1:], strict=True):
        node = _child(node, part, following, key, walked)
        walked += f"[{part}]" if isinstance(part, int) else (f".{part}" if walked else part)
    last = parts[-1]
    if isinstance(last, int):
        _check_index(node, last, key, walked)
    elif not isinstance(node, dict):
        raise SweepError(f"{short(key)}: {short(walked)} is not a mapping in the base config")
    node[last] = copy.deepcopy(value)


def _child(node: Any, part: str | int, following: str | int, key: str, walked: str) -> Any:
    if isinstance(part, int):
        _check_index(node, part, key, walked)
        return node[part]
    if not isinstance(node, dict):
        raise SweepError(
            f"{short(key)}: {short(walked) or 'the config'} is not a mapping in the base config"
        )
    if node.get(part) is None:
        if isinstance(following, int):
            at = f"{walked}.{part}" if walked else part
            raise SweepError(f"{short(key)}: the base config has no list at {short(at)}")
        node[part] = {}
    return node[part]


def _check_index(node: Any, index: int, key: str, walked: str) -> None:
    if not isinstance(node, list):
        raise SweepError(f"{short(key)}: {short(walked)} is not a list in the base config")
    if index >= len(node):
        raise SweepError(
            f"{short(key)}: {short(walked)} has {len(node)} item{'s' if len(node) != 1 else ''}"
            f" in the base config (indices 0-{len(node) - 1})"
        )


def run_count_problems(spec: SweepSpec) -> list[tuple[tuple, str]]:
    """[(location, message)] when the axes make more than MAX_SWEEP_RUNS runs, counted
    from their lengths (nothing expanded)."""
    if spec.run_count <= MAX_SWEEP_RUNS:
        return []
    lengths = " x ".join(f"{len(v):,}" for v in spec.axes.values())
    return [
        (
            ("axes",),
            f"the axes make {spec.run_count:,} runs ({spec.combine} of {lengths} values),"
            f" more than the {MAX_SWEEP_RUNS:,} a sweep may have; split it into several"
            " sweeps or give fewer values",
        )
    ]


def load_spec(path: str | Path) -> tuple[SweepSpec, dict]:
    """Read a sweep file; return the spec and the base config's mapping. Both files are
    read as YAML configs are (bounded, UTF-8, every problem with its line), and the
    sweep's size is bounded (MAX_SWEEP_RUNS, MAX_SWEEP_CONFIG_CHARS) before any run is
    expanded."""
    path = Path(path)
    text = read_yaml_file(path, SweepError, "sweep file")
    spec = validate_yaml(
        text,
        SweepSpec,
        source=str(path),
        error=SweepError,
        what="the sweep file",
        top_level="a mapping (base, axes, ...)",
        check_model=run_count_problems,
    )
    base = spec.base if spec.base.is_absolute() else (path.resolve().parent / spec.base)
    spec = spec.model_copy(update={"base": base, "source": path})
    if not base.exists():
        raise SweepError(f"{path}: base: {base} not found.")
    base_text = read_yaml_file(base, SweepError, "base config")
    base_data, _, duplicates = load_yaml_with_lines(base_text, str(base), SweepError)
    if duplicates:
        raise SweepError(format_problems(str(base), duplicates, "the base config"))
    base_data = {} if base_data is None else base_data
    if not isinstance(base_data, dict):
        raise SweepError(f"{base}: the top level must be a mapping of sections.")
    if spec.combine == "zip":
        lengths = {key: len(v) for key, v in spec.axes.items()}
        if len(set(lengths.values())) > 1:
            listed = ", ".join(f"{short(k)} ({n})" for k, n in lengths.items())
            raise SweepError(f"{path}: combine: zip needs axes of one length; got {listed}.")
    _check_config_chars(spec, len(base_text) + len(text))
    return spec, base_data


def _check_config_chars(spec: SweepSpec, chars_per_run: int) -> None:
    """Refuse a sweep whose runs' configs would total more than MAX_SWEEP_CONFIG_CHARS
    (each run's config: about the base config and the sweep file's `set` and values)."""
    total = spec.run_count * chars_per_run
    if total > MAX_SWEEP_CONFIG_CHARS:
        raise SweepError(
            f"{spec.source}: {spec.run_count:,} runs of about {chars_per_run:,} characters"
            f" of config each make {total:,}, more than the {MAX_SWEEP_CONFIG_CHARS:,} a"
            " sweep may hold (every run's config is expanded and checked before the first"
            " run); split the sweep or shorten its base config."
        )


def expand(spec: SweepSpec, base_data: dict) -> list[RunSpec]:
    """Every run of the sweep, in order: the cartesian product of the axes (the last
    axis varying fastest) or their zip."""
    keys = list(spec.axes)
    columns = [spec.axes[k] for k in keys]
    if spec.combine == "product":
        combos = list(itertools.product(*columns))
    else:  # lengths checked equal in load_spec
        combos = list(zip(*columns, strict=True))
    width = max(4, len(str(len(combos) - 1)))
    runs = []
    for i, values in enumerate(combos):
        data = copy.deepcopy(base_data)
        params = dict(zip(keys, values, strict=True))
        for section, items in (("set", spec.set), ("axes", params)):
            for key, value in items.items():
                try:
                    set_key(data, key, value)
                except SweepError as exc:
                    raise SweepError(f"{spec.source}: {section}: {exc}") from None
        runs.append(RunSpec(index=i, name=f"run-{i:0{width}d}", params=params, data=data))
    return runs


def run_config_text(run: RunSpec, spec: SweepSpec, run_dir: Path) -> str:
    """The YAML of one run's config (written as <run>/config.yaml), output.dir set to
    the run's folder; relative paths in it are relative to the base config's folder."""
    data = copy.deepcopy(run.data)
    data.setdefault("output", {})
    if not isinstance(data["output"], dict):
        data["output"] = {}
    data["output"]["dir"] = str(run_dir)
    header = (
        f"# treewind sweep, {run.name}: {spec.base} with\n"
        + "".join(f"#   {k}: {v!r}\n" for k, v in run.params.items())
        + f"# relative paths are relative to {spec.base.parent}\n"
    )
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)  # libyaml's: 300 kB values too
    return header + yaml.dump(data, Dumper=dumper, sort_keys=False, default_flow_style=None)


def validate_run(text: str, source: Path, base_dir: Path) -> TreewindConfig:
    """Parse one run's config text (ConfigError names `source` and its lines)."""
    return parse_config(text, source=str(source), base_dir=base_dir)
