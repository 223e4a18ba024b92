"""Damaged run folders and hostile tracks CSVs (issue 22): every damaged file of a run
is named with what is wrong (`treewind analyze`, `treewind preview`, the glTF and USD
writers), `analyze` warns about missing or damaged frames and skips them, `--resume`
after a damaged checkpoint or frame redoes the run from frame 1 without losing a frame,
and a tracks CSV with non-finite, missing or malformed cells is refused naming the row
and column.

One tiny run (one aspen of 28 segments, 10 frames, a checkpoint after every frame) is
made per module; each case damages a copy of it.
"""

import io
import shutil
import struct
import zipfile

import numpy as np
import pytest
from click.testing import CliRunner
from hostile import assert_refused

import treewind.analysis.report  # noqa: F401  (imported here, not inside a measured case)
import treewind.io.preview  # noqa: F401
from treewind.cli import cli
from treewind.config import parse_config
from treewind.errors import TreewindInputError
from treewind.io.cache import cache_gaps, frames_on_disk, open_run, read_checkpoint
from treewind.simulation import Simulation

CONFIG = """
seed: 5
time: {{fps: 24, frames: 10}}
wind:
  model: prescribed
  event: [{{t: 0, speed: 2}}, {{t: 0.5, speed: 6}}]
  prescribed_tke: 0.5
noise: {{size: 16}}
trees:
  - source: weberpenn
    species: quaking_aspen
    params: {{Levels: 2, 1Branches: 4, Leaves: 2}}
    seed: 2
output: {{dir: {out}, checkpoint_interval: 0, gltf: {{enabled: false}}, usd: {{enabled: false}}}}
"""


@pytest.fixture(scope="module")
def made_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("hostile_runs") / "run"
    assert Simulation(parse_config(CONFIG.format(out=out)), out).run() == 10
    return out


@pytest.fixture
def run_dir(made_run, tmp_path):
    """A copy of the module's run in tmp_path/run, its resolved config naming the copy's
    folder (so that --resume takes it for the same run)."""
    out = tmp_path / "run"
    shutil.copytree(made_run, out)
    resolved = out / "config.resolved.yaml"
    resolved.write_text(resolved.read_text().replace(str(made_run), str(out)))
    return out


def invoke(args):
    """`treewind ARGS` in this process, for the cases that are not refusals (no heap
    tracing: it slows matplotlib's plots tenfold)."""
    return CliRunner().invoke(cli, [str(a) for a in args])


# --- ways to damage an npz file ------------------------------------------------------


def truncated(path):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def emptied(path):
    path.write_bytes(b"")


def flipped_inside(path):
    """One byte of an array's data changed, the zip directory and the headers intact
    (issue 35, item 3: before, such a frame passed --resume's check)."""
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo("joint_rotation.npy")
    data = bytearray(path.read_bytes())
    name_and_extra = struct.unpack("<HH", data[info.header_offset + 26 : info.header_offset + 30])
    start = info.header_offset + 30 + sum(name_and_extra)  # the member's bytes
    data[start + info.file_size - 5] ^= 0xFF  # inside the last float, past the npy header
    path.write_bytes(bytes(data))


def random_bytes(path):
    path.write_bytes(np.random.default_rng(0).bytes(path.stat().st_size))


def other_arrays(path):
    with path.open("wb") as f:
        np.savez(f, a=np.zeros(3), b=np.arange(4))


def edited(drop=None, allow_pickle=False, **changes):
    """A damage: the file rewritten without the array `drop`, with `changes` applied
    (each a function of the old array)."""

    def damage(path):
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files if k != drop}
        arrays.update({k: change(arrays[k]) for k, change in changes.items()})
        with path.open("wb") as f:
            np.savez(f, **arrays, allow_pickle=allow_pickle)

    return damage


def header_claims_terabytes(key):
    """A damage: the member `key` rewritten with an npy header that declares 10^12
    float64 values over 24 bytes of data (reading it must not try to allocate 8 TB)."""

    def damage(path):
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
        buffer = io.BytesIO()
        np.lib.format.write_array_header_1_0(
            buffer, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)}
        )
        with zipfile.ZipFile(path, "w") as archive:
            for k, value in arrays.items():
                if k == key:
                    archive.writestr(f"{k}.npy", buffer.getvalue() + bytes(24))
                else:
                    with archive.open(f"{k}.npy", "w") as stream:
                        np.lib.format.write_array(stream, value)

    return damage


def nan_at(array):
    array = array.astype(array.dtype, copy=True)
    array.flat[1] = np.nan
    return array


# --- a damaged topology.npz: every reader refuses, naming it --------------------------

TOPOLOGY_DAMAGE = {
    "truncated": (truncated, "truncated"),
    "empty": (emptied, "empty (0 bytes)"),
    "random-bytes": (random_bytes, "not a readable npz file"),
    "other-arrays": (other_arrays, "lacks the array 'tree_first'"),
    "missing-key": (edited(drop="segment_parent"), "lacks the array 'segment_parent'"),
    "wrong-shape": (edited(segment_rest_tip=lambda a: a[:, :2]), "segment_rest_tip has the shape"),
    "wrong-dtype": (edited(segment_length=lambda a: a.astype(np.int64)), "not floating-point"),
    "nan": (edited(segment_rest_tip=nan_at), "segment_rest_tip holds NaN"),
    "index-out-of-range": (edited(tip_segments=lambda a: a + 1000), "tip_segments holds values"),
    "pickled-objects": (
        edited(allow_pickle=True, fps=lambda a: np.array([{"x": 1}], dtype=object)),
        "pickled Python objects",
    ),
    "header-claims-terabytes": (header_claims_terabytes("segment_length"), "declares"),
}


@pytest.mark.parametrize("damage, fragment", TOPOLOGY_DAMAGE.values(), ids=TOPOLOGY_DAMAGE)
def test_analyze_names_a_damaged_topology(run_dir, tmp_path, damage, fragment):
    damage(run_dir / "cache" / "topology.npz")
    assert_refused(["analyze", run_dir, "-o", tmp_path / "an"], "topology.npz", fragment)


# --- a damaged frame: preview and the glTF and USD writers refuse, naming it ----------

FRAME_DAMAGE = {
    "truncated": (truncated, "truncated"),
    "empty": (emptied, "empty (0 bytes)"),
    "random-bytes": (random_bytes, "not a readable npz file"),
    "other-arrays": (other_arrays, "lacks the array"),
    "missing-key": (edited(drop="segment_tip"), "lacks the array 'segment_tip'"),
    "wrong-shape": (edited(segment_base=lambda a: a[:-1]), "not (28, 3): this run has 28 segments"),
    "wrong-dtype": (edited(segment_tip=lambda a: a.astype(np.int64)), "not floating-point"),
    "nan-position": (edited(segment_tip=nan_at), "segment_tip holds NaN"),
    "header-claims-terabytes": (header_claims_terabytes("segment_tip"), "declares"),
}


@pytest.mark.parametrize("damage, fragment", FRAME_DAMAGE.values(), ids=FRAME_DAMAGE)
def test_preview_names_a_damaged_frame(run_dir, tmp_path, damage, fragment):
    damage(run_dir / "cache" / "frame.0005.npz")
    args = ["preview", run_dir, "-o", tmp_path / "p.gif", "--no-poster"]
    assert_refused(args, "frame.0005.npz", fragment, "--resume")


def test_preview_names_a_frame_copied_over_another(run_dir, tmp_path):
    cache = run_dir / "cache"
    shutil.copy(cache / "frame.0004.npz", cache / "frame.0005.npz")
    args = ["preview", run_dir, "-o", tmp_path / "p.gif", "--no-poster"]
    assert_refused(args, "frame.0005.npz", "not frame 5")


def test_gltf_and_usd_writers_name_a_damaged_frame(run_dir, tmp_path):
    from treewind.io.gltf_anim import write_animated_glb

    truncated(run_dir / "cache" / "frame.0007.npz")
    run = open_run(run_dir)
    with pytest.raises(TreewindInputError, match=r"frame\.0007\.npz: not a readable npz"):
        write_animated_glb(tmp_path / "stand.glb", run)
    pytest.importorskip("pxr")
    from treewind.io.usd import write_usd

    with pytest.raises(TreewindInputError, match=r"frame\.0007\.npz: not a readable npz"):
        write_usd(tmp_path / "stand.usdc", run, skinned=False)


# --- analyze: missing and damaged frames are skipped with a warning --------------------


def test_analyze_skips_missing_and_damaged_frames_with_a_warning(run_dir, tmp_path):
    """Frame 6 deleted, frame 8 truncated, run.json truncated (the record is not needed
    to analyse): exit 0, one warning line naming both frames, stats.json lists them."""
    import json

    cache = run_dir / "cache"
    (cache / "frame.0006.npz").unlink()
    truncated(cache / "frame.0008.npz")
    truncated(run_dir / "run.json")
    result = invoke(["analyze", run_dir, "-o", tmp_path / "an"])
    assert result.exit_code == 0, result.output
    warnings = [line for line in result.output.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1, result.output
    assert "frame 6 missing from cache/" in warnings[0]
    assert "frame 8 damaged" in warnings[0] and "frame.0008.npz" in warnings[0]
    assert "analysed the 4 others" in warnings[0]
    skipped = json.loads((tmp_path / "an" / "stats.json").read_text())["run"]["frames_skipped"]
    assert skipped["missing"] == [[6, 6]] and list(skipped["damaged"]) == ["8"]
    # the damaged record is named when it is read
    with pytest.raises(TreewindInputError, match=r"run\.json: not valid JSON"):
        _ = open_run(run_dir).info


def test_a_gap_of_a_cache_written_every_2_frames(run_dir):
    """Missing frames follow output.cache.every: 2, 4, _, 8, 10 lacks 6 only; the list of
    gaps is bounded by the files, however large a frame number."""
    assert cache_gaps([2, 4, 8, 10], 2) == [(6, 6)]
    assert cache_gaps([1, 2, 3, 10**12], 1) == [(4, 10**12 - 1)]
    assert cache_gaps([2, 4, 5], 2, 1, 5) == []  # 5: the last frame of a shorter run


def test_analyze_refuses_a_window_whose_frames_are_all_damaged(run_dir, tmp_path):
    for n in range(3, 11):
        truncated(run_dir / "cache" / f"frame.{n:04d}.npz")
    assert_refused(
        ["analyze", run_dir, "-o", tmp_path / "an"], "can be read (3 are needed)", "damaged"
    )


@pytest.mark.parametrize(
    "text, fragment",
    [("wind: [unclosed\n", "YAML syntax error"), ("wind: {direction: abc}\n", "not a finite")],
    ids=["not-yaml", "direction-not-a-number"],
)
def test_analyze_names_a_damaged_resolved_config(run_dir, tmp_path, text, fragment):
    (run_dir / "config.resolved.yaml").write_text(text)
    assert_refused(["analyze", run_dir, "-o", tmp_path / "an"], "config.resolved.yaml", fragment)


@pytest.mark.parametrize(
    "option, fragment",
    [
        (["--start", "nan"], "--start nan"),
        (["--end", "inf"], "--end inf"),
        (["--select", "above:inf"], "finite number of metres"),
    ],
    ids=["start-nan", "end-inf", "select-above-inf"],
)
def test_analyze_refuses_non_finite_options(run_dir, tmp_path, option, fragment):
    assert_refused(["analyze", run_dir, "-o", tmp_path / "an", *option], fragment)


@pytest.mark.parametrize(
    "option, fragment",
    [
        (["--fps", "0"], "--fps"),
        (["--every", "0"], "--every"),
        (["--width", "10"], "--width"),
        (["--bogus"], "no such option"),
    ],
    ids=["fps-0", "every-0", "width-10", "unknown-option"],
)
def test_preview_refuses_an_option_out_of_range_in_one_paragraph(run_dir, option, fragment):
    """Issue 35, item 6: click's usage error (usage line, hint, message) becomes one
    paragraph naming the option and the help, as every other refusal is."""
    message = assert_refused(["preview", run_dir, *option], fragment, "treewind preview --help")
    assert "\n" not in message.strip()


# --- --resume after damage: redone from frame 1, never a frame lost --------------------


def frame_arrays(run_dir):
    run = open_run(run_dir)
    return {n: run[n] for n in run.frame_numbers}


def assert_same_frames(before, run_dir):
    after = frame_arrays(run_dir)
    assert list(after) == list(before)
    for n, arrays in before.items():
        for key, value in arrays.items():
            assert np.array_equal(after[n][key], value), (n, key)


CHECKPOINT_DAMAGE = {
    "truncated": truncated,
    "random-bytes": random_bytes,
    "other-arrays": other_arrays,
    "wrong-shape": edited(**{"branches.joint_rotation": lambda a: a[:-3]}),
    "missing-part-field": edited(drop="branches.joint_accel"),
    "frame-number-0": edited(checkpoint_frame=lambda a: np.int64(0)),
}


@pytest.mark.parametrize("damage", CHECKPOINT_DAMAGE.values(), ids=CHECKPOINT_DAMAGE)
def test_resume_after_a_damaged_checkpoint_redoes_the_run(made_run, run_dir, damage):
    before = frame_arrays(made_run)
    damage(run_dir / "cache" / "checkpoint.npz")
    args = ["simulate", run_dir / "config.resolved.yaml", "-o", run_dir, "--resume"]
    result = invoke(args)
    assert result.exit_code == 0, result.output
    assert "warning:" in result.output and "checkpoint.npz" in result.output
    assert "redoing the run from frame 1" in result.output
    assert_same_frames(before, run_dir)
    assert read_checkpoint(run_dir)[0] == 10


@pytest.mark.parametrize(
    "damage, fragment",
    [
        (lambda cache: truncated(cache / "frame.0003.npz"), "frame 3 damaged"),
        (lambda cache: (cache / "frame.0004.npz").unlink(), "frame 4 missing"),
    ],
    ids=["damaged-frame", "missing-frame"],
)
def test_resume_rewrites_a_damaged_or_missing_frame_before_the_checkpoint(
    made_run, run_dir, damage, fragment
):
    before = frame_arrays(made_run)
    damage(run_dir / "cache")
    args = ["simulate", run_dir / "config.resolved.yaml", "-o", run_dir, "--resume"]
    result = invoke(args)
    assert result.exit_code == 0, result.output
    assert fragment in result.output and "redoing the run from frame 1" in result.output
    assert_same_frames(before, run_dir)


def test_resume_finds_a_frame_damaged_inside_and_redoes_the_run(tmp_path):
    """Issue 35, item 3: a kept frame with one byte changed inside an array, its zip
    directory and headers intact, is found (its CRC-32) and the run redone to the same
    bits. The whole aspen, so that the array is larger than what reading its header
    pulls in (4 kB: for the small run above that read checked the CRC by chance)."""
    out = tmp_path / "run"
    text = CONFIG.format(out=out).replace("frames: 10", "frames: 4")
    text = text.replace("    params: {Levels: 2, 1Branches: 4, Leaves: 2}\n", "")
    assert Simulation(parse_config(text), out).run() == 4
    before = frame_arrays(out)
    flipped_inside(out / "cache" / "frame.0002.npz")
    result = invoke(["simulate", out / "config.resolved.yaml", "-o", out, "--resume"])
    assert result.exit_code == 0, result.output
    assert "frame 2 damaged" in result.output and "CRC" in result.output
    assert "redoing the run from frame 1" in result.output
    assert_same_frames(before, out)


def test_resume_writes_a_damaged_topology_again(made_run, run_dir):
    random_bytes(run_dir / "cache" / "topology.npz")
    args = ["simulate", run_dir / "config.resolved.yaml", "-o", run_dir, "--resume"]
    result = invoke(args)
    assert result.exit_code == 0, result.output
    assert "topology.npz" in result.output and "writes it again" in result.output
    rewritten, original = open_run(run_dir).topology, open_run(made_run).topology
    assert all(np.array_equal(rewritten[k], original[k]) for k in original)
    assert frames_on_disk(run_dir) == list(range(1, 11))


@pytest.fixture(scope="module")
def flip_run(tmp_path_factory):
    """A FLIP run of 2 frames: its checkpoint holds particles, grids and random state."""
    from test_simulate import flip_config

    out = tmp_path_factory.mktemp("hostile_flip") / "run"
    Simulation(flip_config(out, frames=3, tke=0.3), out).run(frames=2)
    return out


FLIP_CHECKPOINT_DAMAGE = {
    "random-state-not-json": (edited(**{"wind.rng": lambda a: a[: len(a) // 2]}), "wind.rng"),
    "particle-counts-disagree": (
        edited(**{"wind.velocity": lambda a: a[:-1]}),
        "wind.velocity has the shape",
    ),
    "grid-of-another-size": (edited(**{"wind.u": lambda a: a[:-1]}), "wind.u has the shape"),
}


@pytest.mark.parametrize(
    "damage, fragment", FLIP_CHECKPOINT_DAMAGE.values(), ids=FLIP_CHECKPOINT_DAMAGE
)
def test_a_damaged_flip_checkpoint_is_named_and_the_run_redone(
    flip_run, tmp_path, damage, fragment
):
    from test_simulate import flip_config

    out = tmp_path / "run"
    shutil.copytree(flip_run, out)
    resolved = out / "config.resolved.yaml"
    resolved.write_text(resolved.read_text().replace(str(flip_run), str(out)))
    assert Simulation(flip_config(out, frames=3, tke=0.3), out).resume_point().frame == 2
    damage(out / "cache" / "checkpoint.npz")
    point = Simulation(flip_config(out, frames=3, tke=0.3), out).resume_point()
    assert point.frame == 0 and point.state is None
    assert fragment in point.notes[0] and "redoing the run from frame 1" in point.notes[0]
    assert frames_on_disk(out) == [1, 2]


def test_resume_of_a_folder_without_its_config_is_refused_and_keeps_the_frames(run_dir):
    (run_dir / "config.resolved.yaml").rename(run_dir / "kept.yaml")
    assert_refused(
        ["simulate", run_dir / "kept.yaml", "-o", run_dir, "--resume"],
        "no run to resume",
        "without --resume",
    )
    assert frames_on_disk(run_dir) == list(range(1, 11))


# --- an output folder under a file -----------------------------------------------------


@pytest.mark.parametrize("below", ["run", "run/deeper"], ids=["child", "grandchild"])
def test_an_output_folder_under_a_file_is_named(made_run, tmp_path, below):
    (tmp_path / "somefile").write_text("not a folder")
    config = made_run / "config.resolved.yaml"
    out = tmp_path / "somefile" / below
    assert_refused(["simulate", config, "-o", out], "somefile is a file, not a folder")
    assert_refused(["analyze", made_run, "-o", out], "somefile is a file, not a folder")


# --- tracks CSVs -----------------------------------------------------------------------


def tracks_csv(rows: list[str], header: str = "track,t,x,y,z") -> str:
    good = [f"tip{k},{i / 24},{0.01 * i},{0.02 * k},1" for k in range(2) for i in range(8)]
    return "\n".join([header, *rows, *good]) + "\n"


CSV_CASES = {
    "inf-time": (tracks_csv(["tip0,inf,0,0,1"]), ["row 2, column t", "finite"]),
    "nan-position": (tracks_csv(["tip0,9,nan,0,1"]), ["row 2, column x", "finite"]),
    "overflowing-number": (tracks_csv(["tip0,9,0,1e400,1"]), ["row 2, column y", "finite"]),
    "huge-position": (tracks_csv(["tip0,9,0,0,1e300"]), ["row 2, column z", "beyond"]),
    "non-numeric": (tracks_csv(["tip0,9,0,abc,1"]), ["row 2, column y", "'abc' is not a"]),
    "empty-cell": (tracks_csv(["tip0,9,0,,1"]), ["row 2, column y", "empty"]),
    "short-row": (tracks_csv(["tip0,9,0"]), ["row 2, column y", "empty"]),
    "long-value": (
        tracks_csv([f"tip0,9,0,{'7' * 50_000}x,1"]),
        ["row 2, column y", "50,001 characters"],
    ),
    "over-csv-field-limit": (
        tracks_csv([f"tip0,9,0,{'7' * 300_000},1"]),
        ["row 2", "not valid CSV"],
    ),
    "missing-column": (tracks_csv([], header="track,t,x,y"), ["missing: z", "track,t,x,y"]),
    "empty-file": ("", ["the file is empty", "track,t,x,y,z"]),
    "header-only": ("track,t,x,y,z\n", ["only a header"]),
    "duplicate-time": (tracks_csv(["tip1,0.125,0,0,1"]), ["two samples at t = 0.125", "rows"]),
    "other-times": (tracks_csv(["tip1,0.3,0,0,1"]), ["sampled at other times"]),
    "binary": (None, ["not a UTF-8 text file"]),
}


@pytest.mark.parametrize("text, fragments", CSV_CASES.values(), ids=CSV_CASES)
def test_analyze_refuses_a_hostile_tracks_csv(tmp_path, text, fragments):
    path = tmp_path / "tracks.csv"
    if text is None:
        path.write_bytes(b"track,t,x,y,z\n" + bytes(range(128, 256)))
    else:
        path.write_text(text)
    message = assert_refused(["analyze", path, "-o", tmp_path / "an"], "tracks.csv", *fragments)
    assert len(message) < 600


def test_csv_rows_may_come_in_any_order(tmp_path):
    from treewind.analysis.tracks import from_csv

    rows = tracks_csv([]).splitlines()
    (tmp_path / "sorted.csv").write_text("\n".join(rows))
    (tmp_path / "shuffled.csv").write_text("\n".join([rows[0], *rows[:0:-1]]))
    a, b = from_csv(tmp_path / "sorted.csv"), from_csv(tmp_path / "shuffled.csv")
    assert np.array_equal(a.t, b.t) and np.array_equal(a.position, b.position)
    assert np.all(np.diff(a.t) > 0)


def test_frames_load_in_many_threads_at_once(made_run):
    """CPython 3.11's ast.literal_eval (numpy's npy header parser) raised "SystemError:
    AST constructor recursion depth mismatch" when two threads parsed at once: the
    glTF writer's frame loading pool, once in four clean-clone runs (issue 35). The
    headers are parsed one at a time; the arrays are the same as read alone."""
    from concurrent.futures import ThreadPoolExecutor

    run = open_run(made_run)
    alone = {n: run.arrays(n, ("joint_rotation", "segment_tip")) for n in run.frame_numbers}
    frames = run.frame_numbers * 40
    with ThreadPoolExecutor(8) as pool:
        loaded = list(pool.map(lambda n: (n, run.arrays(n, ("joint_rotation", "segment_tip"))),
                               frames))  # fmt: skip
    for n, arrays in loaded:
        for key, value in arrays.items():
            assert np.array_equal(value, alone[n][key]) and value.flags.writeable, (n, key)
