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
"""

from __future__ import annotations

import copy
import itertools
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import Field, ValidationError, field_validator

from treewind.config import StrictModel, TreewindConfig, parse_config
from treewind.errors import TreewindInputError


class SweepError(TreewindInputError):
    """A sweep file that cannot be expanded into runs."""


class AnalyzeOptions(StrictModel):
    """What `treewind analyze` summarises of each run (its options of the same name)."""

    start: float | None = Field(None, ge=0, description="Window start, s (default: all).")
    end: float | None = Field(None, gt=0, description="Window end, s (default: all).")
    select: str = Field("tips", description="Tracks: tips | all | order:N | above:H.")


class SweepSpec(StrictModel):
    """The sweep file, as read from YAML."""

    base: Path = Field(description="The run config every run starts from.")
    set: dict[str, Any] = Field(default_factory=dict, description="Overrides for every run.")
    axes: dict[str, Any] = Field(min_length=1, description="Dotted key -> values.")
    combine: Literal["product", "zip"] = Field("product", description="How axes combine.")
    output: Path | None = Field(None, description="Folder of the sweep (default out/<name>).")
    analyze: AnalyzeOptions = Field(default_factory=AnalyzeOptions)
    source: Path = Field(Path("<sweep>"), exclude=True, description="The sweep file (set on load).")

    @field_validator("axes")
    @classmethod
    def _values(cls, axes: dict) -> dict:
        return {key: axis_values(key, spec) for key, spec in axes.items()}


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
    """The values of one axis: a non-empty list, 'range(...)' or 'linspace(a, b, n)'."""
    if isinstance(spec, list):
        if not spec:
            raise ValueError(f"axis {key!r} has no values")
        return spec
    if isinstance(spec, str):
        if m := _RANGE.match(spec):
            try:
                args = [int(a) for a in m.group(1).split(",")]
                values = list(range(*args))
            except (ValueError, TypeError):
                raise ValueError(
                    f"axis {key!r}: {spec!r} is not range(stop), range(start, stop) or"
                    " range(start, stop, step) with integers"
                ) from None
            if not values:
                raise ValueError(f"axis {key!r}: {spec!r} is empty")
            return values
        if m := _LINSPACE.match(spec):
            try:
                a, b, n = (s.strip() for s in m.group(1).split(","))
                a, b, n = float(a), float(b), int(n)
            except ValueError:
                raise ValueError(
                    f"axis {key!r}: {spec!r} is not linspace(start, stop, count)"
                ) from None
            if n < 1:
                raise ValueError(f"axis {key!r}: {spec!r} needs a count of at least 1")
            return [a + (b - a) * i / (n - 1) if n > 1 else a for i in range(n)]
    raise ValueError(
        f"axis {key!r}: values must be a list, 'range(...)' or 'linspace(a, b, n)' (got {spec!r})"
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
                    f"{key!r} is not a dotted key (names separated by dots, list items as"
                    " [i], e.g. wind.event[1].speed)"
                )
            parts.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
            pos = m.end()
        if not piece or (i == 0 and isinstance(parts[0], int)):
            raise SweepError(f"{key!r} is not a dotted key (e.g. wind.event[1].speed)")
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
        raise SweepError(f"{key}: {walked} is not a mapping in the base config")
    node[last] = copy.deepcopy(value)


def _child(node: Any, part: str | int, following: str | int, key: str, walked: str) -> Any:
    if isinstance(part, int):
        _check_index(node, part, key, walked)
        return node[part]
    if not isinstance(node, dict):
        raise SweepError(f"{key}: {walked or 'the config'} is not a mapping in the base config")
    if node.get(part) is None:
        if isinstance(following, int):
            raise SweepError(
                f"{key}: the base config has no list at {walked + '.' + part if walked else part}"
            )
        node[part] = {}
    return node[part]


def _check_index(node: Any, index: int, key: str, walked: str) -> None:
    if not isinstance(node, list):
        raise SweepError(f"{key}: {walked} is not a list in the base config")
    if index >= len(node):
        raise SweepError(
            f"{key}: {walked} has {len(node)} item{'s' if len(node) != 1 else ''} in the"
            f" base config (indices 0-{len(node) - 1})"
        )


def load_spec(path: str | Path) -> tuple[SweepSpec, dict]:
    """Read a sweep file; return the spec and the base config's mapping."""
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SweepError(f"{path}: sweep file not found.") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepError(f"{path}: cannot read the sweep file ({exc}).") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark else str(path)
        raise SweepError(f"{where}: YAML syntax error: {getattr(exc, 'problem', exc)}.") from None
    if not isinstance(raw, dict):
        raise SweepError(f"{path}: the sweep file must be a mapping (base, axes, ...).")
    try:
        spec = SweepSpec.model_validate(raw)
    except ValidationError as exc:
        n = len(exc.errors())
        lines = [f"{path}: {n} error{'s' if n > 1 else ''} in the sweep file:"]
        for err in exc.errors():
            where = ".".join(str(p) for p in err["loc"]) or "(top level)"
            msg = err["msg"].removeprefix("Value error, ")
            lines.append(f"  {where}: {msg}")
        raise SweepError("\n".join(lines)) from None
    base = spec.base if spec.base.is_absolute() else (path.resolve().parent / spec.base)
    spec = spec.model_copy(update={"base": base, "source": path})
    try:
        base_data = yaml.safe_load(base.read_text(encoding="utf-8")) or {}
    except FileNotFoundError:
        raise SweepError(f"{path}: base: {base} not found.") from None
    except yaml.YAMLError as exc:
        raise SweepError(f"{base}: YAML syntax error: {exc}.") from None
    if not isinstance(base_data, dict):
        raise SweepError(f"{base}: the top level must be a mapping of sections.")
    if spec.combine == "zip":
        lengths = {key: len(v) for key, v in spec.axes.items()}
        if len(set(lengths.values())) > 1:
            listed = ", ".join(f"{k} ({n})" for k, n in lengths.items())
            raise SweepError(f"{path}: combine: zip needs axes of one length; got {listed}.")
    return spec, base_data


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
    return header + yaml.safe_dump(data, sort_keys=False, default_flow_style=None)


def validate_run(text: str, source: Path, base_dir: Path) -> TreewindConfig:
    """Parse one run's config text (ConfigError names `source` and its lines)."""
    return parse_config(text, source=str(source), base_dir=base_dir)
