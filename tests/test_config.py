"""Config validation: every problem of a file in one pass, each with file, line and
dotted key, and what is allowed."""

import json
from pathlib import Path

import pytest
import yaml

from treewind.config import (
    ConfigError,
    TreewindConfig,
    dump_resolved,
    load_config,
    parse_config,
)

SHIPPED = sorted((Path(__file__).resolve().parents[1] / "configs").glob("*.yaml"))
#: sweep files (`treewind sweep`) have top-level axes; the others are run configs
SWEEPS = [p for p in SHIPPED if "axes" in (yaml.safe_load(p.read_text()) or {})]
CONFIGS = [p for p in SHIPPED if p not in SWEEPS]


def errors_of(text: str, tmp_path: Path) -> str:
    path = tmp_path / "run.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    return str(info.value)


def test_typo_key_names_line_and_suggests(tmp_path):
    msg = errors_of("seed: 1\ntiem:\n  fps: 30\n", tmp_path)
    assert f"{tmp_path / 'run.yaml'}:2: tiem: unknown key (did you mean 'time'?)" in msg
    assert "allowed here: seed, time, domain" in msg


def test_nested_typo_lists_allowed_keys(tmp_path):
    msg = errors_of("domain:\n  size: [10, 10, 10]\n  cel: 0.5\n", tmp_path)
    assert "run.yaml:3: domain.cel: unknown key (did you mean 'cell'?)" in msg
    assert "particles_per_cell" in msg


def test_bad_enum_lists_allowed_values(tmp_path):
    msg = errors_of("branches:\n  model: springy\n", tmp_path)
    assert "run.yaml:2: branches.model: input should be 'articulated' or 'independent'" in msg
    assert "(got 'springy')" in msg


def test_bad_discriminator_points_at_its_key(tmp_path):
    msg = errors_of("wind:\n  profile:\n    type: lgo\n", tmp_path)
    assert "run.yaml:3: wind.profile.type: input should be one of 'log', 'power', 'uniform'" in msg


def test_negative_size(tmp_path):
    msg = errors_of("domain:\n  size: [10, -5, 10]\n", tmp_path)
    assert "run.yaml:2: domain.size: every extent must be a positive length in m" in msg


def test_negative_scalar(tmp_path):
    msg = errors_of("domain:\n  cell: -0.5\n", tmp_path)
    assert "run.yaml:2: domain.cell: input should be greater than 0 (got -0.5)" in msg


def test_list_item_errors_name_their_index(tmp_path):
    text = "wind:\n  event:\n    - {t: 0, speed: 3}\n    - {t: 1, sped: 4}\n    - {t: 2}\n"
    msg = errors_of(text, tmp_path)
    assert "run.yaml:4: wind.event[1].sped: unknown key (did you mean 'speed'?)" in msg
    assert "run.yaml:5: wind.event[2].speed: required key is missing" in msg


def test_all_errors_in_one_pass(tmp_path):
    text = "tiem: 1\ndomain:\n  cell: -1\nbranches:\n  model: x\n"
    msg = errors_of(text, tmp_path)
    assert msg.splitlines()[0].endswith("3 errors in the config:")
    assert [line.split(":")[1] for line in msg.splitlines()[1:]] == ["1", "3", "5"]


@pytest.mark.parametrize(
    "text,line,key,fragment",
    [
        ("noise:\n  max_freq: 13\n", 2, "noise.max_freq", "Nyquist"),
        (
            "noise:\n  size: 8\n  min_freq: 3.1\n  max_freq: 3.2\n",
            3,
            "noise.min_freq",
            "holds no frequency of a 8 x 8 texture at 24 Hz",
        ),
        (
            "wind:\n  model: prescribed\ncoupling:\n  two_way: true\n",
            4,
            "coupling.two_way",
            "needs wind.model: flip",
        ),
        (
            "output:\n  exr:\n    slices:\n      top: {axis: z, at: 99}\n",
            4,
            "output.exr.slices.top.at",
            "outside the domain",
        ),
        ("time: {frames: 10, duration: 2}\n", 1, "time", "not both"),
        (
            "wind:\n  event: [{t: 1, speed: 2}, {t: 1, speed: 3}]\n",
            2,
            "wind.event",
            "strictly increasing",
        ),
        ("domain: {size: [10, 10, 10], cell: 6}\n", 1, "domain", "at least twice"),
        (
            "stand:\n  layout: list\n  tree: {source: weberpenn, species: quaking_aspen}\n",
            1,
            "stand",
            "needs positions",
        ),
        ("trees:\n  - source: qsm\n    file: missing.mat\n", 3, "trees[0].file", "file not found"),
        ("trees:\n  - file: a.csv\n", 2, "trees[0].source", "'weberpenn', 'qsm', 'skeleton'"),
        ("seed: 1\nseed: 2\n", 2, "seed", "duplicate key (first given on line 1)"),
        ("wind:\n  model: flip\n  direction: 30\n", 3, "wind.direction", "blows along +x"),
        (
            "trees:\n  - source: weberpenn\n    species: aspen\n",
            3,
            "trees[0].species",
            "unknown species preset 'aspen'; available: black_tupelo, ca_black_oak, quaking_aspen",
        ),
    ],
)
def test_impossible_combinations_and_bad_values(tmp_path, text, line, key, fragment):
    msg = errors_of(text, tmp_path)
    located = [row for row in msg.splitlines() if f"run.yaml:{line}: {key}:" in row]
    assert located, msg
    assert fragment in located[0]


def test_yaml_syntax_error_names_line(tmp_path):
    msg = errors_of("seed: 1\ntime: {fps: 24\n", tmp_path)
    assert "run.yaml:3:1: YAML syntax error" in msg


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(tmp_path / "nope.yaml")


def test_top_level_must_be_a_mapping(tmp_path):
    assert "top level must be a mapping" in errors_of("- 1\n- 2\n", tmp_path)


def test_defaults_resolved():
    config = parse_config("")
    assert config.time.frame_count == 240  # 10 s at 24 fps
    assert config.domain.origin == (0.0, -10.0, 0.0)
    assert config.noise.fps == 24.0  # follows time.fps
    assert config.coupling.two_way is True  # flip wind
    assert parse_config("wind: {model: prescribed}").coupling.two_way is False
    assert parse_config("wind: {profile: {roughness_length: 0.3}}").wind.profile.type == "log"


def test_the_noise_band_starts_at_the_grids_cutoff():
    """Issue 19: the noise carries what the grid cannot, so its band starts at U/(2h)
    (the event's mean speed, the cell); with no sub-grid band left below max_freq, no
    noise; a prescribed wind keeps the standalone 1.6 Hz; a given min_freq is kept."""
    from treewind.config import noise_band

    config = parse_config("domain: {cell: 0.5}\nwind: {event: [{t: 0, speed: 4.0}]}")
    assert noise_band(config) == (4.0, 7.0)
    assert (
        noise_band(parse_config("domain: {cell: 0.25}\nwind: {event: [{t: 0, speed: 4.0}]}"))
        is None
    )
    assert noise_band(parse_config("wind: {model: prescribed}")) == (1.6, 7.0)
    assert noise_band(parse_config("noise: {min_freq: 2.0}")) == (2.0, 7.0)
    # the restorative force of the thesis is an option, off by default
    assert parse_config("").wind.restoring_time is None


def test_tree_files_are_relative_to_the_config(tmp_path):
    (tmp_path / "trees").mkdir()
    (tmp_path / "trees" / "t.csv").write_text("id,parent\n")
    path = tmp_path / "run.yaml"
    path.write_text("trees:\n  - source: skeleton\n    file: trees/t.csv\n")
    assert load_config(path).trees[0].file == tmp_path / "trees" / "t.csv"


def test_resolved_dump_reloads_to_the_same_config():
    config = parse_config("seed: 4\nwind: {model: prescribed}\n")
    again = parse_config(dump_resolved(config))
    assert again == config


@pytest.mark.parametrize("path", CONFIGS, ids=[p.name for p in CONFIGS])
def test_shipped_configs_validate(path):
    assert isinstance(load_config(path), TreewindConfig)


@pytest.mark.parametrize("path", CONFIGS, ids=[p.name for p in CONFIGS])
def test_shipped_configs_plan_without_warnings(path, tmp_path):
    """Each shipped config sets up (trees built, inside the wind box) and plans with
    enough substeps for its drag: `simulate --dry-run` succeeds without a warning."""
    from click.testing import CliRunner

    from treewind.cli import cli

    result = CliRunner().invoke(cli, ["simulate", str(path), "-o", str(tmp_path), "--dry-run"])
    assert result.exit_code == 0, result.output
    assert "warning" not in result.output


@pytest.mark.parametrize("path", SWEEPS, ids=[p.name for p in SWEEPS])
def test_shipped_sweeps_expand_into_valid_runs(path, tmp_path):
    from treewind.sweep.engine import prepare

    sweep = prepare(path, tmp_path / "sweep")
    assert len(sweep.runs) >= 2
    for text in sweep.texts:
        assert parse_config(text, base_dir=path.parent).wind.model in ("flip", "prescribed")


def test_schema_is_json_and_forbids_extra_keys():
    schema = json.loads(json.dumps(TreewindConfig.model_json_schema()))
    assert schema["additionalProperties"] is False
    assert "wind" in schema["properties"]
    # every shipped config is an instance of its own schema's top-level keys
    for path in CONFIGS:
        assert set(yaml.safe_load(path.read_text())) <= set(schema["properties"])
