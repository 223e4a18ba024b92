"""Hostile config files, sweep files and `treewind noise` options (issue 22): YAML bombs
and deep nesting, bytes that are not UTF-8 text, non-finite numbers, values of 300 kB,
sweeps of a million runs. Each is refused by `treewind config check` (or `sweep
--dry-run`, `noise`) with exit status 2 and one paragraph naming the file, the line and
the key, quickly and in bounded memory (`hostile.assert_refused`); the inputs that are
not refusals (an empty file, anchors used as intended) are checked for what they do.
"""

import pytest
from click.testing import CliRunner
from hostile import assert_refused

import treewind.simulation  # noqa: F401  (imported here: a case times its refusal, not numba's import)
from treewind.cli import cli
from treewind.sweep.spec import MAX_SWEEP_RUNS
from treewind.yamlio import MAX_YAML_BYTES, MAX_YAML_DEPTH

TREE = "{source: weberpenn, species: quaking_aspen}"


def billion_laughs(levels: int = 9, width: int = 9) -> str:
    """The classic alias bomb: each line `width` aliases of the line before; ~400 bytes
    that expand to width**levels values."""
    lines = [f"a0: &a0 [{', '.join(['lol'] * width)}]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]")
    return "\n".join(lines) + "\n"


def deep_block(levels: int) -> str:
    """`levels` block mappings nested by indentation."""
    return "".join(f"{'  ' * i}a:\n" for i in range(levels)) + f"{'  ' * levels}b: 1\n"


#: id -> (file contents, fragments the message must hold)
CONFIG_CASES = {
    # --- YAML: bombs, nesting, size
    "billion_laughs": (billion_laughs(), ["run.yaml:", "expands to more than", "alias"]),
    "wide_alias_bomb": (
        "a: &a [" + ", ".join(["x"] * 1000) + "]\nb: [" + ", ".join(["*a"] * 200) + "]\n",
        ["run.yaml:2:", "expands to more than"],
    ),
    "recursive_alias": ("wind: &w {profile: *w}\n", ["run.yaml:1:", "inside its own anchor"]),
    "flow_lists_10000_deep": ("seed: " + "[" * 10_000 + "]" * 10_000 + "\n", ["nest"]),
    "flow_mappings_10000_deep": ("seed: " + "{a: " * 10_000 + "1" + "}" * 10_000, ["nest"]),
    "block_mappings_60_deep": (deep_block(60), ["run.yaml:", "nested more than"]),
    "aliases_nesting_too_deep": (
        f"a: &a {'[' * 40}1{']' * 40}\nb: {'[' * 20}*a{']' * 20}\n",
        ["run.yaml:2:", "alias *a", "nested more than"],
    ),
    "larger_than_the_bound": (
        "seed: 1\n" + "# padding\n" * (MAX_YAML_BYTES // 10 + 1),
        ["run.yaml", "larger than 1,000,000 bytes"],
    ),
    # --- bytes that are not UTF-8 YAML text
    "binary_bytes": (bytes(range(256)) * 8, ["run.yaml:", "not UTF-8"]),
    "latin1_comment": (b"seed: 1\n# caf\xe9\n", ["run.yaml:2:", "not UTF-8", "0xe9"]),
    "utf16": ("seed: 1\n".encode("utf-16"), ["run.yaml:1:", "not UTF-8"]),
    "nul_byte": (b"seed: 1\x00\n", ["run.yaml:1:", "#x0000", "not allowed"]),
    "control_character": ("seed: 1\nwind: \x07\n", ["run.yaml:2:", "#x0007"]),
    # --- YAML that is not a mapping of sections, or not plain data
    "tabs": ("time:\n\tfps: 24\n", ["run.yaml:2:", "tabs"]),
    "top_level_list": ("- seed\n- time\n", ["top level must be a mapping", "a list"]),
    "top_level_scalar": ("just words\n", ["top level must be a mapping", "a string"]),
    "duplicate_key": (
        "seed: 1\ntime: {}\nseed: 2\n",
        ["run.yaml:3:", "seed: duplicate key", "line 1"],
    ),  # fmt: skip
    "two_documents": ("seed: 1\n---\nseed: 2\n", ["run.yaml:2:", "single document"]),
    "python_tag": ("seed: !!python/object/apply:os.system [ls]\n", ["run.yaml:1:", "tag"]),
    "impossible_date": ("seed: 2020-13-01\n", ["run.yaml:1:", "month must be in 1..12"]),
    "undefined_alias": ("seed: *nowhere\n", ["run.yaml:1:", "undefined alias"]),
    "hex_integer_of_20000_digits": (
        "seed: 0x" + "f" * 20_000 + "\n",
        ["run.yaml:1:", "larger than a config takes", "20,002 characters"],
    ),
    "integer_of_5000_digits": ("seed: " + "9" * 5000 + "\n", ["run.yaml:1:", "128 bits"]),
    "key_read_as_true": ("yes: 1\n", ["run.yaml:1:", "the key True is not text"]),
    "unhashable_key": ("? [a, b]\n: 1\n", ["run.yaml:1:", "unhashable key"]),
    # --- non-finite numbers, wherever a finite one is meant
    "duration_inf": ("time: {duration: .inf}\n", ["run.yaml:1:", "time.duration", "finite"]),
    "duration_string_1e999": (
        "time: {duration: '1e999'}\n",
        ["time.duration", "finite number (got '1e999')"],
    ),
    "noise_mean_wind_inf": ("noise: {mean_wind: .inf}\n", ["noise.mean_wind", "finite"]),
    "turbulence_alpha_nan": (
        "turbulence:\n  alpha: .nan\n",
        ["run.yaml:2:", "turbulence.alpha", "finite"],
    ),  # fmt: skip
    "tree_position_nan": (
        f"trees:\n  - {TREE[:-1]}, position: [.nan, 0, 0]}}\n",
        ["run.yaml:2:", "trees[0].position[0]", "finite number (got nan)"],
    ),
    "tree_position_inf": (
        f"trees:\n  - {TREE[:-1]}, position: [0, -.inf, 0]}}\n",
        ["trees[0].position[1]", "finite"],
    ),
    "weberpenn_param_inf": (
        f"trees:\n  - {TREE[:-1]}, params: {{1Branches: .inf}}}}\n",
        ["trees[0].params.1Branches", "finite"],
    ),
    "domain_size_inf": ("domain: {size: [.inf, 20, 20]}\n", ["domain.size[0]", "finite"]),
    "wind_event_speed_nan": (
        "wind:\n  event: [{t: 0, speed: .nan}]\n",
        ["run.yaml:2:", "wind.event[0].speed", "finite"],
    ),  # fmt: skip
    "slice_at_nan": (
        "output: {exr: {slices: {mid: {axis: y, at: .nan}}}}\n",
        ["output.exr.slices.mid.at", "finite"],
    ),
    "noise_kappa_1e300": (
        "noise: {kappa: 1.0e+300}\n",
        ["noise.kappa", "too small to make a texture"],
    ),
    # --- messages: a long value is quoted as an excerpt, long lists are cut
    "seed_string_300kB": (
        'seed: "' + "x" * 300_000 + '"\n',
        ["run.yaml:1:", "seed", "… (300,000 characters)"],
    ),
    "species_300kB": (
        f'trees:\n  - {{source: weberpenn, species: "{"q" * 300_000}"}}\n',
        ["trees[0].species", "unknown species preset", "(300,000 characters)", "quaking_aspen"],
    ),
    "unknown_key_300kB": (
        '? "' + "k" * 300_000 + '"\n: 1\n',
        ["run.yaml:1:", "unknown key", "(300,000 characters)"],
    ),
    "slice_name_300kB": (
        'output:\n  exr:\n    slices:\n      ? "' + "-" * 300_000 + '"\n      : {axis: y, at: 0}\n',
        ["output.exr.slices", "slice name", "(300,000 characters)"],
    ),
    "5000_unknown_keys": (
        "".join(f"junk{i}: 1\n" for i in range(5000)),
        ["5000 errors", "junk0: unknown key", "more"],
    ),
    "nul_in_output_dir": ('output: {dir: "out/\\0run"}\n', ["output.dir", "NUL"]),
}


@pytest.mark.parametrize("contents,fragments", CONFIG_CASES.values(), ids=CONFIG_CASES.keys())
def test_config_check_refuses(tmp_path, contents, fragments):
    path = tmp_path / "run.yaml"
    if isinstance(contents, bytes):
        path.write_bytes(contents)
    else:
        path.write_text(contents, encoding="utf-8")
    assert_refused(["config", "check", path], *fragments)


def test_simulate_dry_run_refuses_a_nan_tree_position(tmp_path):
    """Refused before the run: not met as "advice about wood stiffness" mid-run."""
    path = tmp_path / "run.yaml"
    path.write_text(f"trees:\n  - {TREE[:-1]}, position: [.nan, 0, 0]}}\n")
    assert_refused(["simulate", path, "--dry-run", "-o", tmp_path / "out"],
                   "trees[0].position[0]", "finite")  # fmt: skip
    assert not (tmp_path / "out").exists()


def test_a_device_of_endless_zeros_is_refused_by_size():
    assert_refused(["config", "check", "/dev/zero"], "/dev/zero", "larger than")


# --- what is not refused -------------------------------------------------------------


def check(path):
    result = CliRunner().invoke(cli, ["config", "check", str(path)])
    assert result.exception is None or isinstance(result.exception, SystemExit), result.output
    return result


@pytest.mark.parametrize(
    "contents",
    [
        "",
        "# only a comment\n",
        "\ufeffseed: 1\n",  # a byte-order mark
        f"seed: {2**128 - 1}\n",  # a 128-bit seed (numpy SeedSequence entropy)
        f"seed: [{'[' * (MAX_YAML_DEPTH - 2)}{']' * (MAX_YAML_DEPTH - 2)}]\n",
    ],
    ids=["empty", "comment_only", "byte_order_mark", "seed_of_128_bits", "nesting_at_bound"],
)
def test_bounds_leave_ordinary_files_alone(tmp_path, contents):
    """An empty file is every default (decided: a wind-only run); the bounds are not met
    by a BOM, a 128-bit seed, or nesting at MAX_YAML_DEPTH (refused for its type)."""
    path = tmp_path / "run.yaml"
    path.write_text(contents, encoding="utf-8")
    result = check(path)
    if "[[" in contents:
        assert result.exit_code == 2 and "seed: input should be a valid integer" in result.output
    else:
        assert result.exit_code == 0, result.output
        assert "particles_per_cell: 8" in result.output


def test_anchors_used_as_intended_are_read_and_their_errors_located(tmp_path):
    """A shared tree by an alias and a merge key are plain YAML: accepted; an error in
    an alias's expansion is named with its own key, at the line of the alias's key (in
    a mapping) or of the anchor (a list item: where the value is written)."""
    good = tmp_path / "good.yaml"
    good.write_text(
        f"trees:\n  - &aspen {TREE[:-1]}, position: [5, 0, 0]}}\n"
        "  - {<<: *aspen, position: [9, 0, 0]}\n"
    )
    result = check(good)
    assert result.exit_code == 0, result.output
    assert "- 9.0" in result.output and "- 5.0" in result.output
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        f"trees:\n  - &aspen {TREE[:-1]}, scale: -1}}\n  - *aspen\n"
        "wind: {event: [&key {t: 0, speed: -1}]}\nnoise:\n  mean_wind: *key\n"
    )
    result = check(bad)
    assert result.exit_code == 2
    assert "bad.yaml:2: trees[0].scale: input should be greater than 0" in result.output
    assert "bad.yaml:2: trees[1].scale: input should be greater than 0" in result.output
    assert "bad.yaml:4: wind.event[0].speed: input should be greater than or" in result.output
    assert "bad.yaml:6: noise.mean_wind: input should be a valid number" in result.output


# --- treewind noise: its float options are finite and make a texture ------------------

NOISE_CASES = {
    "mean_wind_inf": (["--mean-wind", "inf"], ["--mean-wind inf", "finite"]),
    "mean_wind_nan": (["--mean-wind", "nan"], ["--mean-wind nan", "finite"]),
    "kappa_inf": (["--kappa", "inf"], ["--kappa inf", "finite"]),
    "min_freq_nan": (["--min-freq", "nan"], ["--min-freq nan", "finite"]),
    "max_freq_inf": (["--max-freq", "inf"], ["--max-freq inf", "finite"]),
    "fps_inf": (["--fps", "inf"], ["--fps inf", "positive number of Hz"]),
    "fps_1e300": (["--fps", "1e300"], ["--fps 1e+300", "at most 1000"]),
    "kappa_1e300": (["--kappa", "1e300"], ["--kappa 1e+300", "too small to make a texture"]),
    "mean_wind_1e-300": (["--mean-wind", "1e-300"], ["--mean-wind 1e-300", "too small"]),
    "mean_wind_1e300": (["--mean-wind", "1e300"], ["--mean-wind 1e+300", "less than or equal"]),
}


@pytest.mark.parametrize("args,fragments", NOISE_CASES.values(), ids=NOISE_CASES.keys())
def test_noise_refuses(tmp_path, args, fragments):
    out = tmp_path / "v.npy"
    assert_refused(["noise", "--size", "32", *args, "-o", out], *fragments)
    assert not out.exists()


# --- sweeps: bounded before anything is expanded --------------------------------------

BASE = f"""seed: 3
time: {{fps: 24, frames: 2}}
domain: {{size: [12.0, 6.0, 8.0], cell: 1.0, particles_per_cell: 4}}
trees:
  - {TREE}
"""

#: id -> (sweep file, base config, fragments)
SWEEP_CASES = {
    "million_runs": (
        "axes:\n  seed: range(1000)\n  trees[0].seed: range(1000)\n",
        BASE,
        ["sweep.yaml:2:", "axes", "1,000,000 runs", f"{MAX_SWEEP_RUNS:,}"],
    ),
    "zip_of_a_million": (
        "combine: zip\naxes:\n  seed: range(1000000)\n  trees[0].seed: range(1000000)\n",
        BASE,
        ["sweep.yaml:3:", "axis 'seed' has 1,000,000 values"],
    ),
    "range_of_1e30": (
        "axes:\n  seed: range(1000000000000000000000000000000)\n",
        BASE,
        ["axis 'seed' has 1,000,000,000,000,000,000,000,000,000,000 values"],
    ),
    "linspace_of_1e11": (
        "axes:\n  turbulence.alpha: linspace(0, 1, 100000000000)\n",
        BASE,
        ["turbulence.alpha", "100,000,000,000 values"],
    ),
    "linspace_to_inf": (
        "axes:\n  turbulence.alpha: linspace(0, inf, 3)\n",
        BASE,
        ["turbulence.alpha", "finite start and stop"],
    ),
    "axis_values_nan": (
        "axes:\n  turbulence.alpha: [.nan, .inf]\n",
        BASE,
        ["2 of 2 runs", "turbulence.alpha: input should be a finite number"],
    ),
    "set_duration_inf": (
        "set: {time.duration: .inf}\naxes:\n  seed: [1]\n",
        BASE.replace(", frames: 2", ""),
        ["time.duration", "finite"],
    ),
    "base_of_binary_bytes": (
        "axes:\n  seed: [1, 2]\n",
        bytes(range(256)) * 8,
        ["base.yaml:", "base config is not UTF-8"],
    ),
    "sweep_of_binary_bytes": (
        bytes(range(128, 256)) * 8,
        BASE,
        ["sweep.yaml:1:", "sweep file is not UTF-8"],
    ),
    "sweep_alias_bomb": (
        "axes:\n  seed: [1]\n" + billion_laughs(),
        BASE,
        ["sweep.yaml:", "expands"],
    ),  # fmt: skip
    "base_alias_bomb": (
        "axes:\n  seed: [1]\n",
        BASE + billion_laughs(),
        ["base.yaml:", "expands"],
    ),  # fmt: skip
    "base_nested_10000_deep": (
        "axes:\n  seed: [1]\n",
        "seed: " + "[" * 10_000,
        ["base.yaml", "nest"],
    ),  # fmt: skip
    "base_duplicate_key": (
        "axes:\n  seed: [1]\n",
        BASE + "seed: 4\n",
        ["base.yaml:6:", "duplicate key"],
    ),  # fmt: skip
    "base_a_list": ("axes:\n  seed: [1]\n", "- 1\n", ["base.yaml", "top level must be a mapping"]),
    "configs_too_large_together": (
        "axes:\n  seed: range(100)\n",
        BASE + "# padding\n" * 90_000,
        ["sweep.yaml", "100 runs", "more than the 50,000,000"],
    ),
    "axis_value_300kB": (
        f'axes:\n  trees[0].species: ["{"q" * 300_000}"]\n',
        BASE,
        ["run-0000", "unknown species preset", "(300,000 characters)"],
    ),
    "axis_spec_300kB": (
        f'axes:\n  seed: "{"r" * 300_000}"\n',
        BASE,
        ["axis 'seed'", "(300,000 characters)"],
    ),
    "set_key_300kB": (
        f'set:\n  ? "{"k" * 300_000}"\n  : 1\naxes:\n  seed: [1]\n',
        BASE,
        ["unknown key", "(300,000 characters)"],
    ),
}


@pytest.mark.parametrize("dry_run", [True, False], ids=["dry_run", "run"])
@pytest.mark.parametrize("sweep,base,fragments", SWEEP_CASES.values(), ids=SWEEP_CASES.keys())
def test_sweep_refuses(tmp_path, sweep, base, fragments, dry_run):
    """Refused before anything is expanded, allocated or run; --dry-run the same."""
    (tmp_path / "base.yaml").write_bytes(base if isinstance(base, bytes) else base.encode())
    path = tmp_path / "sweep.yaml"
    head = b"base: base.yaml\n" if not isinstance(sweep, bytes) else b""
    path.write_bytes(head + (sweep if isinstance(sweep, bytes) else sweep.encode()))
    out = tmp_path / "out"
    assert_refused(["sweep", path, "-o", out, *(["--dry-run"] if dry_run else [])], *fragments)
    assert not (out / "sweep.json").exists() and not (out / "runs").exists()
