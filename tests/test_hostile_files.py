"""Hostile foreign files (issue 22): EXR slices, TreeQSM, SimpleForest and skeleton tree
files, and output paths, each refused with one paragraph naming the file and what is
wrong, before any work on it and without a numpy warning.

- `treewind slices RUN`: every slice's header is checked before the first PNG is
  written (`io.exr.read_exr_header`: the EXR magic number, a header OpenEXR parses, at
  most `MAX_EXR_VALUES` values; `io.slices.check_slice`: the channels u.x u.y u.z k eps
  and the treewind attributes). What the OpenEXR C library prints about a damaged file
  goes into the message, not the terminal. A NaN or infinite pixel is rendered blank,
  with a warning line.
- Tree files (`treewind tree FILE`, or `trees: [{source: qsm, file: ...}]` in a config):
  a .mat file's fields are checked for shape, type and finiteness before a segment is
  made (`trees.qsm`), the variables' unpacked size before scipy unpacks them; every
  tree file's ids, parents, coordinates, radii and branch orders by
  `trees.skeleton.check_segments`, naming the cylinder or segment.
- A file to write whose parent is a file: "'X' is a file, not a folder"
  (`cli.base.reports_input_errors`), for every command.
"""

import struct

import h5py
import numpy as np
import OpenEXR
import pytest
import scipy.io as sio
from hostile import assert_refused, run_cli

from treewind.errors import TreewindInputError
from treewind.io.exr import write_exr
from treewind.io.slices import CHANNELS, write_slice
from treewind.io.texture import write_texture


@pytest.fixture(scope="module", autouse=True)
def warmed_up():
    """Import what the commands import (scipy, h5py, matplotlib, the tree builder's numba
    kernels: seconds under tracemalloc) once for the module, so a case's time and memory
    are its own work."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401

    import treewind.analysis.plots  # noqa: F401
    import treewind.simulation  # noqa: F401
    from treewind.scene import default_leaves, default_wood
    from treewind.trees.load import TreeSpec, build_tree

    build_tree(TreeSpec("weberpenn", default_leaves(), default_wood(), params={"Levels": 1}), 0)


# --- EXR slices ------------------------------------------------------------------------

SLICE = "exr/xz.0001.exr"


def good_slice(path, velocity=None, tke=None, rows=7, cols=9):
    """A slice as `treewind simulate` writes it (random values unless given)."""
    rng = np.random.default_rng(0)
    if velocity is None:
        velocity = rng.normal(size=(rows, cols, 3)).astype(np.float32)
    if tke is None:
        tke = rng.random((rows, cols, 2)).astype(np.float32)
    corner = np.array([0.25, 0.0, 0.25])
    return write_slice(path, velocity, tke, corner, "y", 0.0, 0.5, 1 / 24, 1, "budget")


def plain_exr(path, channels: dict, attributes: dict | None = None):
    """An EXR written with OpenEXR directly (no treewind attributes unless given)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    header.update(attributes or {})
    with OpenEXR.File(header, channels) as exr:
        exr.write(str(path))


def random_bytes(path, size=4000):
    path.write_bytes(np.random.default_rng(2).bytes(size))
    return path


def truncated(path, keep: int):
    """`path` cut to its first `keep` bytes."""
    path.write_bytes(path.read_bytes()[:keep])
    return path


def damaged(path, transform):
    """A good slice at `path`, its bytes then replaced by transform(bytes)."""
    good_slice(path, rows=64, cols=64)
    path.write_bytes(transform(path.read_bytes()))


def forged_window(data: bytes) -> bytes:
    """The slice's header claiming a 100,000 x 100,000 image (its dataWindow patched)."""
    at = data.index(b"dataWindow\0box2i\0") + len(b"dataWindow\0box2i\0") + 4
    return data[:at] + struct.pack("<4i", 0, 0, 99_999, 99_999) + data[at + 16 :]


def attributes(**changes):
    """The treewind attributes of a good slice, with `changes` (None removes one)."""
    attrs = {
        "treewind:axis": "y",
        "treewind:at": 0.0,
        "treewind:cell": 0.5,
        "treewind:origin": np.array([0.25, 0.0, 0.25]),
        "treewind:columns": "x",
        "treewind:rows": "z",
        "treewind:time": 0.0,
        "treewind:frame": 1,
        "treewind:tke": "budget",
    }
    attrs.update({f"treewind:{k}": v for k, v in changes.items()})
    return {k: v for k, v in attrs.items() if v is not None}


def zeros(*names):
    return {name: np.zeros((4, 4), np.float32) for name in names}


SLICE_CASES = {
    "random_bytes": (
        random_bytes,
        ["xz.0001.exr", "not an OpenEXR file"],
    ),
    "zero_bytes": (lambda p: p.write_bytes(b""), ["xz.0001.exr", "empty (0 bytes)"]),
    "truncated_pixels": (
        lambda p: damaged(p, lambda b: b[: len(b) // 2]),
        ["xz.0001.exr", "damaged EXR file", "EXR_ERR"],
    ),
    "truncated_header": (
        lambda p: damaged(p, lambda b: b[:200]),
        ["xz.0001.exr", "damaged EXR file"],
    ),
    "header_declares_ten_billion_pixels": (
        lambda p: damaged(p, forged_window),
        ["xz.0001.exr", "100000 x 100000", "50,000,000,000 values"],
    ),
    "rgb_not_wind_channels": (
        lambda p: plain_exr(p, zeros("R", "G", "B"), attributes()),
        ["xz.0001.exr", "lacks the channel(s) u.x, u.y, u.z, k, eps", "'B', 'G', 'R'"],
    ),
    "no_eps_channel": (
        lambda p: plain_exr(p, zeros("u.x", "u.y", "u.z", "k"), attributes()),
        ["xz.0001.exr", "lacks the channel(s) eps"],
    ),
    "no_treewind_attributes": (
        lambda p: write_exr(p, zeros(*CHANNELS)),
        ["xz.0001.exr", "lacks the attribute(s) treewind:axis", "treewind:cell"],
    ),
    "cell_infinite": (
        lambda p: write_exr(p, zeros(*CHANNELS), attributes(cell=float("inf"))),
        ["xz.0001.exr", "treewind:cell is inf", "positive finite length"],
    ),
    "origin_text": (
        lambda p: write_exr(p, zeros(*CHANNELS), attributes(origin="x" * 5000)),
        ["xz.0001.exr", "treewind:origin", "three finite coordinates"],
    ),
    "axis_unknown": (
        lambda p: write_exr(p, zeros(*CHANNELS), attributes(axis="w")),
        ["treewind:axis is 'w'", "x, y or z"],
    ),
    "rows_not_the_planes": (
        lambda p: write_exr(p, zeros(*CHANNELS), attributes(rows="y")),
        ["treewind:rows is 'y'", "'z' for a plane normal to y"],
    ),
    "slice_is_a_folder": (lambda p: p.mkdir(parents=True), ["xz.0001.exr", "is a folder"]),
}


@pytest.mark.parametrize("case", SLICE_CASES)
def test_a_bad_slice_is_named(tmp_path, case):
    make, fragments = SLICE_CASES[case]
    run = tmp_path / "run"
    (run / "exr").mkdir(parents=True)
    make(run / SLICE)
    assert_refused(["slices", run], *fragments)
    assert not (run / "exr_png").exists()


def test_a_bad_slice_among_good_ones_stops_before_any_png(tmp_path):
    run = tmp_path / "run"
    for frame in (1, 2, 3):
        good_slice(run / f"exr/xz.{frame:04d}.exr")
    (run / "exr/xz.0004.exr").write_bytes(b"\x76\x2f\x31\x01" + b"\0" * 100)
    assert_refused(["slices", run], "xz.0004.exr", "damaged")
    assert not (run / "exr_png").exists()


@pytest.mark.parametrize(
    "case",
    ["run_folder_missing", "no_exr_folder", "no_slice_of_that_name", "png_folder_is_a_file"],
)
def test_slices_of_a_run_without_them(tmp_path, case):
    run = tmp_path / "run"
    args = ["slices", run]
    if case == "run_folder_missing":
        fragments = ["no EXR slices", "no such folder"]
    elif case == "no_exr_folder":
        run.mkdir()
        fragments = ["no EXR slices", "output.exr.slices"]
    elif case == "no_slice_of_that_name":
        good_slice(run / SLICE)
        args += ["--name", "canopy"]
        fragments = ["no EXR slices named canopy", "it has xz"]
    else:
        good_slice(run / SLICE)
        (run / "exr_png").write_text("a file")
        fragments = ["exr_png: is a file, not a folder"]
    assert_refused(args, *fragments)


def test_nan_and_infinite_pixels_are_left_blank_with_a_warning(tmp_path):
    """Not a refusal: a slice of a run whose wind went NaN in a few cells is drawn, those
    pixels blank, a warning line saying how many, and no numpy or matplotlib warning."""
    velocity = np.ones((7, 9, 3), np.float32)
    velocity[2, 3] = np.nan
    velocity[0, 0, 1] = np.inf
    tke = np.ones((7, 9, 2), np.float32)
    tke[1, 1, 0] = -np.inf
    run = tmp_path / "run"
    good_slice(run / SLICE, velocity, tke)
    result, _, _, caught = run_cli(["slices", run])
    assert result.exit_code == 0, result.output
    assert not caught, [str(w.message) for w in caught]
    assert "2 pixel(s) of the velocity and 1 of k are NaN or infinite" in result.output
    assert (run / "exr_png/xz.0001.png").stat().st_size > 0


# --- TreeQSM .mat, v7.3, text; SimpleForest and skeleton CSV ---------------------------


def cylinders(n=3, **changes):
    """TreeQSM's cylinder fields of a straight n-cylinder stem; `changes` replace fields
    (None removes one)."""
    fields = {
        "radius": np.full(n, 0.1),
        "length": np.ones(n),
        "start": np.array([[0.0, 0.0, i] for i in range(n)]).reshape(n, 3),
        "axis": np.tile([0.0, 0.0, 1.0], (n, 1)),
        "parent": np.arange(n, dtype=float),  # 1-based, 0 = none
        "BranchOrder": np.zeros(n),
        "branch": np.ones(n),
    }
    fields.update(changes)
    return {k: v for k, v in fields.items() if v is not None}


def mat(tmp_path, fields=None, name="qsm.mat", **savemat):
    path = tmp_path / name
    sio.savemat(path, {"QSM": {"cylinder": cylinders() if fields is None else fields}}, **savemat)
    return path


def v73(tmp_path, fields, name="qsm73.mat"):
    """A MATLAB v7.3 file (HDF5 after a 512-byte MATLAB header) with QSM.cylinder."""
    path = tmp_path / name
    with h5py.File(path, "w", userblock_size=512) as f:
        group = f.create_group("QSM").create_group("cylinder")
        for key, value in fields.items():
            group[key] = np.atleast_2d(value).T if np.ndim(value) == 1 else np.asarray(value).T
    header = b"MATLAB 7.3 MAT-file, HDF5 schema 1.00 .".ljust(124, b" ") + b"\x00\x02IM"
    with path.open("r+b") as f:
        f.write(header)
    return path


def text(tmp_path, name, body):
    path = tmp_path / name
    path.write_text(body)
    return path


TXT_HEADER = "radius length start_x start_y start_z axis_x axis_y axis_z parent branch order\n"
TXT_ROWS = ["0.1 1 0 0 0 0 0 1 0 1 0", "0.05 1 0 0 1 0 0 1 1 1 0", "0.02 1 0 0 1 1 0 0 1 2 1"]
SF_HEADER = (
    "ID, parentID, startX, startY, startZ, endX, endY, endZ, radius, branchOrder, branchID\n"
)
SF_ROWS = ["0,-1,0,0,0,0,0,1,0.1,0,0", "1,0,0,0,1,0,0,2,0.05,0,0", "2,0,0,0,1,1,0,2,0.02,1,1"]
SK_HEADER = "id,parent,x0,y0,z0,x1,y1,z1,radius\n"
SK_ROWS = ["10,-1,0,0,0,0,0,1,0.1", "20,10,0,0,1,0,0,2,0.05", "30,10,0,0,1,1,0,2,0.02"]


def rows(header, lines, change=None):
    lines = list(lines)
    if change is not None:
        index, line = change
        lines[index] = line
    return header + "\n".join(lines) + "\n"


def mat_bomb(tmp_path, monkeypatch):
    """A .mat whose compressed variable unpacks past the bound (lowered here to 64 kB):
    refused before scipy unpacks it."""
    import treewind.trees.qsm as qsm

    monkeypatch.setattr(qsm, "MAX_TREE_FILE_BYTES", 64 * 1024)
    return mat(tmp_path, cylinders(20_000), do_compression=True)


def too_many_segments(tmp_path, monkeypatch):
    import treewind.trees.skeleton as skeleton

    monkeypatch.setattr(skeleton, "MAX_TREE_SEGMENTS", 2)
    return text(tmp_path, "s.csv", rows(SK_HEADER, SK_ROWS))


TREE_CASES = {
    # the issue's: arrays that disagree in shape
    "mat_start_of_9_rows_for_10_radii": (
        lambda t: mat(t, cylinders(10, start=np.zeros((9, 3)))),
        ["qsm.mat", "field start has shape (9, 3)", "(10, 3)", "radius has 10"],
    ),
    "mat_parent_shorter": (
        lambda t: mat(t, cylinders(10, parent=np.arange(5.0))),
        ["field parent has shape (5,)", "one value per cylinder"],
    ),
    "mat_branch_order_shorter": (
        lambda t: mat(t, cylinders(3, BranchOrder=np.zeros(2))),
        ["field BranchOrder has shape (2,)"],
    ),
    "mat_missing_axis": (lambda t: mat(t, cylinders(axis=None)), ["lacks field(s) axis"]),
    "mat_no_qsm_struct": (
        lambda t: (sio.savemat(t / "x.mat", {"x": np.ones(3)}), t / "x.mat")[1],
        ["x.mat", "no TreeQSM struct with a 'cylinder' field"],
    ),
    "mat_cylinder_not_a_struct": (
        lambda t: (sio.savemat(t / "x.mat", {"QSM": {"cylinder": np.ones(3)}}), t / "x.mat")[1],
        ["QSM.cylinder is not a struct"],
    ),
    "mat_radius_is_text": (
        lambda t: mat(t, cylinders(radius="abc")),
        ["field radius holds text, not numbers"],
    ),
    "mat_nan_radius": (
        lambda t: mat(t, cylinders(radius=np.array([0.1, np.nan, 0.1]))),
        ["cylinder 2: its radius is not a finite number"],
    ),
    "mat_infinite_length": (
        lambda t: mat(t, cylinders(length=np.array([1, np.inf, 1.0]))),
        ["cylinder 2: its length is not a finite number"],
    ),
    "mat_negative_radius": (
        lambda t: mat(t, cylinders(radius=np.array([0.1, 0.1, -0.1]))),
        ["cylinder 3: its radius must be positive"],
    ),
    "mat_negative_length": (
        lambda t: mat(t, cylinders(length=np.array([1, -1, 1.0]))),
        ["cylinder 2: its length must be positive"],
    ),
    "mat_zero_axis": (
        lambda t: mat(t, cylinders(axis=np.zeros((3, 3)))),
        ["cylinder 1 (and 2 more): its axis is zero"],
    ),
    "mat_parent_out_of_range": (
        lambda t: mat(t, cylinders(parent=np.array([0, 1, 99.0]))),
        ["cylinder 3: its parent is 99", "1 to 3, or 0 for none"],
    ),
    "mat_parent_not_whole": (
        lambda t: mat(t, cylinders(parent=np.array([0, 1, 1.5]))),
        ["cylinder 3: its parent is 1.5"],
    ),
    "mat_parent_nan": (
        lambda t: mat(t, cylinders(parent=np.array([0, np.nan, 1]))),
        ["cylinder 2: its parent is nan"],
    ),
    "mat_parent_cycle": (
        lambda t: mat(t, cylinders(parent=np.array([0, 3, 2.0]))),
        ["2 segment(s), cylinder 2 the first, are not connected to the root", "cycle"],
    ),
    "mat_own_parent": (
        lambda t: mat(t, cylinders(parent=np.array([0, 2, 2.0]))),
        ["cylinder 2: it is its own parent"],
    ),
    "mat_branch_order_of_a_billion": (  # stems_per_order looped a billion times
        lambda t: mat(t, cylinders(BranchOrder=np.array([0, 0, 1e9]))),
        ["cylinder 3: its branch order is 1000000000", "from 0 to 2"],
    ),
    "mat_empty_model": (
        lambda t: mat(t, cylinders(0, start=np.zeros((0, 3)), axis=np.zeros((0, 3)))),
        ["qsm.mat", "no cylinders"],
    ),
    "mat_random_bytes": (
        lambda t: random_bytes(t / "x.mat"),
        ["x.mat", "cannot read TreeQSM .mat file"],
    ),
    "mat_truncated": (
        lambda t: truncated(mat(t, cylinders(50), do_compression=True), 300),
        ["qsm.mat", "cannot read TreeQSM .mat file"],
    ),
    "v73_truncated": (
        lambda t: truncated(v73(t, cylinders()), 3000),
        ["qsm73.mat", "cannot read MATLAB v7.3 (HDF5) file", "truncated"],
    ),
    "v73_start_of_9_rows_for_10_radii": (
        lambda t: v73(t, cylinders(10, start=np.zeros((9, 3)))),
        ["qsm73.mat", "field start has shape (9, 3)"],
    ),
    "txt_ragged_rows": (
        lambda t: text(t, "c.txt", rows(TXT_HEADER, TXT_ROWS, (1, "0.05 1 0 0 1"))),
        ["c.txt", "line 3 has 5 values, the lines above 11"],
    ),
    "txt_parent_nan": (
        lambda t: text(t, "c.txt", rows(TXT_HEADER, TXT_ROWS, (1, "0.05 1 0 0 1 0 0 1 nan 1 0"))),
        ["c.txt", "cylinder 2: its parent is nan"],
    ),
    "txt_header_only": (
        lambda t: text(t, "c.txt", TXT_HEADER),
        ["c.txt", "header row but no cylinders"],
    ),
    "simpleforest_fractional_id": (
        lambda t: text(t, "sf.csv", rows(SF_HEADER, SF_ROWS, (1, "1.5,0,0,0,1,0,0,2,0.05,0,0"))),
        ["sf.csv", "its id is 1.5", "whole number"],
    ),
    "simpleforest_branch_order_of_a_billion": (  # hung in stems_per_order
        lambda t: text(t, "sf.csv", rows(SF_HEADER, SF_ROWS, (2, "2,0,0,0,1,1,0,2,0.02,1e9,1"))),
        ["sf.csv", "segment 2: its branch order is 1000000000"],
    ),
    "skeleton_zero_length_root": (  # divided by zero deriving branch orders
        lambda t: text(t, "s.csv", rows(SK_HEADER, SK_ROWS, (0, "10,-1,0,0,0,0,0,0,0.1"))),
        ["s.csv", "segment 10: its length is zero"],
    ),
    "skeleton_coordinates_overflow": (  # overflow warnings before the error
        lambda t: text(t, "s.csv", rows(SK_HEADER, SK_ROWS, (1, "20,10,0,0,1e308,0,0,-1e308,1"))),
        ["s.csv", "segment 20: its start is more than 1e+07 m from the origin"],
    ),
    "skeleton_row_cut_short": (
        lambda t: text(t, "s.csv", rows(SK_HEADER, SK_ROWS, (1, "20,10,0,0"))),
        ["s.csv", "line 3: z0 is missing, not a number"],
    ),
}


@pytest.mark.parametrize("case", TREE_CASES)
def test_a_bad_tree_file_is_named(tmp_path, case):
    make, fragments = TREE_CASES[case]
    assert_refused(["tree", make(tmp_path)], *fragments)


@pytest.mark.parametrize("case", ["mat_unpacking_past_the_bound", "more_segments_than_allowed"])
def test_a_tree_file_past_its_bound_is_refused_before_it_is_read(tmp_path, monkeypatch, case):
    if case == "mat_unpacking_past_the_bound":
        path, fragments = mat_bomb(tmp_path, monkeypatch), ["qsm.mat", "unpack to more than"]
    else:
        path, fragments = too_many_segments(tmp_path, monkeypatch), ["s.csv", "more than 2"]
    assert_refused(["tree", path], *fragments)


@pytest.mark.parametrize("command", [["simulate", "--dry-run"], ["config", "check"]])
def test_a_bad_qsm_in_a_config_names_the_tree_and_the_file(tmp_path, command):
    """`config check` opens the tree files as --dry-run does (issue 35, item 8: before,
    it called this config valid)."""
    path = mat(tmp_path, cylinders(10, start=np.zeros((9, 3))))
    config = tmp_path / "run.yaml"
    config.write_text(f"trees:\n  - {{source: qsm, file: {path}}}\n")
    assert_refused([*command, config], "trees[0]", "qsm.mat", "field start has shape (9, 3)")


@pytest.mark.parametrize("case", ["skeleton_row_cut_short", "txt_ragged_rows"])
def test_config_check_reads_skeleton_and_text_tree_files(tmp_path, case):
    make, fragments = TREE_CASES[case]
    path = make(tmp_path)
    source = "skeleton" if case.startswith("skeleton") else "qsm"
    config = tmp_path / "run.yaml"
    config.write_text(f"trees:\n  - {{source: {source}, file: {path}}}\n")
    assert_refused(["config", "check", config], "trees[0]", *fragments)


def test_a_good_v73_file_still_reads(tmp_path):
    """The h5py path of MATLAB v7.3 files (scipy refuses them with NotImplementedError)."""
    result, _, _, caught = run_cli(["tree", v73(tmp_path, cylinders(4))])
    assert result.exit_code == 0, result.output
    assert "segments" in result.output and not caught


# --- output paths ----------------------------------------------------------------------


@pytest.mark.parametrize("command", ["noise", "noise_spectrum", "tree"])
def test_writing_below_a_file_names_the_file(tmp_path, command):
    blocker = tmp_path / "blocker"
    blocker.write_text("a file")
    if command == "noise":
        args = ["noise", "--size", "16", "-o", blocker / "sub" / "t.exr"]
    elif command == "noise_spectrum":
        args = ["noise", "--size", "16", "--spectrum-plot", blocker / "s.png"]
    else:
        args = ["tree", text(tmp_path, "s.csv", rows(SK_HEADER, SK_ROWS)), "-o", blocker / "t.glb"]
    # refused before the texture or the tree is built (`io.run.check_output_file`)
    assert_refused(args, f"{blocker} is a file, not a folder", seconds=2)


def test_noise_to_an_unknown_suffix_is_refused(tmp_path):
    assert_refused(["noise", "--size", "16", "-o", tmp_path / "t.tif"], "t.tif", ".exr, .npy")


def test_noise_into_a_folder_that_does_not_exist_makes_it(tmp_path):
    out = tmp_path / "new" / "folder" / "t.npy"
    result, _, _, caught = run_cli(["noise", "--size", "16", "-o", out])
    assert result.exit_code == 0, result.output
    assert np.load(out).shape == (16, 16, 3) and not caught


def test_a_non_finite_texture_is_not_written(tmp_path):
    from treewind.physics.noise import NoiseTexture

    texture = NoiseTexture(np.full((8, 8, 3), np.nan, np.float32), np.ones(3), params=None)
    with pytest.raises(TreewindInputError, match="NaN or infinite"):
        write_texture(tmp_path / "t.png", texture)
    assert not list(tmp_path.iterdir())


def test_forged_window_patches_a_real_header(tmp_path):
    """The forged-header case above tests what it claims: the patched file still parses
    (OpenEXR reads its header) and declares the huge window."""
    path = tmp_path / "s.exr"
    damaged(path, forged_window)
    with OpenEXR.File(str(path), header_only=True) as exr:
        assert [int(v) for v in exr.header()["dataWindow"][1]] == [99_999, 99_999]


@pytest.mark.parametrize(
    "command",
    [
        ["noise", "--size", "16", "-o", "{long}/x.exr"],
        ["simulate", "{demo}", "--dry-run", "-o", "{long}"],
    ],
    ids=["noise-output", "simulate-output"],
)
def test_a_path_too_long_for_the_system_is_quoted_short(command, tmp_path):
    """A 100 kB output path fails in the OS ("File name too long"): the message quotes
    the first characters of the path and its length, not the path."""
    from pathlib import Path

    demo = Path(__file__).resolve().parents[1] / "configs" / "demo.yaml"
    long = str(tmp_path / ("a" * 100_000))
    args = [a.format(long=long, demo=demo) for a in command]
    message = assert_refused(args, "too long", "100,0", max_chars=600)
    assert "a" * 1000 not in message
