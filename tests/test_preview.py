"""`treewind preview`: the MP4 and GIF read back with every frame at the stated size and
rate, the tree moving in them, the wind slices behind it (the nearest planes, placed
where `slice_points` puts their pixels), the poster, and bad input refused with a
one-line message and exit status 2 before anything is drawn."""

import shutil

import imageio.v2 as imageio
import imageio.v3 as iio
import numpy as np
import pytest
from click.testing import CliRunner
from test_slices import CONFIG as SLICES_CONFIG

from treewind.cli import cli
from treewind.config import parse_config
from treewind.io.cache import open_run
from treewind.io.preview import (
    Backdrop,
    pick_slice,
    select_drawn,
    slice_extent,
    slice_files,
    write_preview,
)
from treewind.io.slices import read_slice, slice_points, write_slice
from treewind.simulation import Simulation

FRAMES = 8
# test_slices's run (a small aspen in the FLIP wind, slices every 2nd frame on a y and
# a z plane), without the glTF and USD this file does not look at
CONFIG = SLICES_CONFIG.replace(
    "  dir: {out}\n", "  dir: {out}\n  gltf: {{enabled: false}}\n  usd: {{enabled: false}}\n"
).replace("{half}", "false")
assert CONFIG.count("enabled: false") == 2


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A tiny run with EXR slices every 2nd frame, and a copy of it without them."""
    root = tmp_path_factory.mktemp("preview")
    with_slices = root / "run"
    Simulation(parse_config(CONFIG.format(frames=FRAMES, out=with_slices)), with_slices).run()
    without = root / "bare"
    shutil.copytree(with_slices, without, ignore=shutil.ignore_patterns("exr"))
    return with_slices, without


@pytest.fixture
def runner():
    return CliRunner()


def preview(runner, *args):
    return runner.invoke(cli, ["preview", *map(str, args)])


def panels(frame: np.ndarray) -> np.ndarray:
    """The frame below its title line (which names the frame and time)."""
    return frame[frame.shape[0] // 10 :].astype(np.int64)


def test_the_mp4_has_every_frame_at_its_size_and_the_tree_moves(runner, runs, tmp_path):
    _, bare = runs
    out = tmp_path / "bare.mp4"
    result = preview(runner, bare, "-o", out, "--width", 650, "--fps", 12)
    assert result.exit_code == 0, result.output
    assert f"wrote {out} ({FRAMES} frames, 656x" in result.output
    reader = imageio.get_reader(out, format="FFMPEG")
    meta = reader.get_meta_data()
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert meta["fps"] == 12
    frames = [reader.get_data(k) for k in range(reader.count_frames())]
    reader.close()
    assert len(frames) == FRAMES
    height, width, _ = frames[0].shape
    assert width == 656 and height % 16 == 0  # --width 650 rounded to H.264's blocks
    # the tree moves: later frames differ from the first beyond the codec's noise
    first, last = panels(frames[0]), panels(frames[-1])
    assert np.count_nonzero(np.abs(last - first).max(axis=-1) > 60) > 50
    # the poster is the middle frame, beside the video by default
    poster = iio.imread(out.with_suffix(".png"))
    assert poster.shape == frames[0].shape
    assert np.abs(poster.astype(int) - frames[FRAMES // 2]).mean() < 3.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bare.mp4", "bare.png"]


def test_the_gif_has_every_nth_frame_at_the_asked_rate(runner, runs, tmp_path):
    run, _ = runs
    out = tmp_path / "v.gif"
    poster = tmp_path / "docs" / "poster.png"
    result = preview(runner, run, "-o", out, "--every", 3, "--fps", 10, "--poster", poster,
                     "--width", 480, "--tree", 0)  # fmt: skip
    assert result.exit_code == 0, result.output
    frames = iio.imread(out, index=None)
    assert frames.shape[0] == len(range(1, FRAMES + 1, 3))
    assert frames.shape[2] == 480
    assert iio.immeta(out)["duration"] == 100  # ms, 1 / (10 fps)
    assert iio.imread(poster).shape == frames.shape[1:]
    assert not out.with_suffix(".png").exists()


def test_no_poster(runner, runs, tmp_path):
    _, bare = runs
    result = preview(runner, bare, "-o", tmp_path / "v.mp4", "--no-poster", "--width", 320)
    assert result.exit_code == 0, result.output
    assert [p.name for p in tmp_path.iterdir()] == ["v.mp4"]


def test_a_stand_of_many_leaves_draws_every_kth(runs, monkeypatch):
    run, _ = runs
    r = open_run(run)
    leaves = len(r.topology["leaf_segment"])
    assert select_drawn(r).leaf_stride == 1 and len(select_drawn(r).leaves) == leaves
    monkeypatch.setattr("treewind.io.preview.MAX_DRAWN_LEAVES", leaves // 4)
    drawn = select_drawn(r)
    assert drawn.leaf_stride >= 4 and len(drawn.leaves) <= leaves // 4
    np.testing.assert_array_equal(drawn.leaves, np.arange(leaves)[:: drawn.leaf_stride])


def test_the_wind_is_drawn_behind_the_tree(runs, tmp_path):
    run, bare = runs
    for source in (run, bare):
        write_preview(open_run(source), tmp_path / f"{source.name}.gif", width=480,
                      poster=tmp_path / f"{source.name}.png")  # fmt: skip
    # the middle frame (5) shows the slices of frame 4: grey behind the panels
    white = {name: np.mean(np.all(iio.imread(tmp_path / f"{name}.png") >= 250, axis=-1))
             for name in ("run", "bare")}  # fmt: skip
    assert white["bare"] > 0.85
    assert white["run"] < white["bare"] - 0.3
    # the first frame, before the run's first slice, shows it too (issue 35, item 7)
    first = {name: np.mean(np.all(iio.imread(tmp_path / f"{name}.gif", index=0)[..., :3] >= 250,
                                  axis=-1)) for name in ("run", "bare")}  # fmt: skip
    assert first["run"] < first["bare"] - 0.3


def test_the_backdrop_shows_the_latest_slice_of_the_nearest_planes(runs, tmp_path):
    run, _ = runs
    source = tmp_path / "run"
    shutil.copytree(run, source)
    # a second y plane, at y = 2.5 m: the tree (at y = 0) is nearer xz_center
    channels, attributes = read_slice(source / "exr" / "xz_center.0004.exr")
    velocity = np.stack([channels[f"u.{c}"] for c in "xyz"], axis=-1)
    tke = np.stack([channels["k"], channels["eps"]], axis=-1)
    corner = np.array(attributes["treewind:origin"]) + [0.0, 2.5, 0.0]
    write_slice(source / "exr" / "aside.0004.exr", velocity, tke, corner, "y", 2.5, 0.5,
                4 / 24, 4, "budget")  # fmt: skip
    slices = slice_files(source)
    assert sorted(slices) == ["aside", "canopy", "xz_center"]
    assert sorted(slices["canopy"]) == [2, 4, 6, 8]
    assert pick_slice(slices, "y", 0.3)[0] == "xz_center"
    assert pick_slice(slices, "y", 2.0)[0] == "aside"
    assert pick_slice(slices, "z", 10.0)[0] == "canopy"
    assert pick_slice(slices, "x", 0.0) is None
    r = open_run(source)
    backdrop = Backdrop(r, select_drawn(r), r.frame_numbers)
    assert [v[0] for v in backdrop.views] == ["xz_center", "canopy"]
    # before the first slices (frame 2): those, not a white background (issue 35, item 7)
    assert [p.name for p in backdrop.paths_at(1)] == ["xz_center.0002.exr", "canopy.0002.exr"]
    assert [p.name for p in backdrop.paths_at(5)] == ["xz_center.0004.exr", "canopy.0004.exr"]
    assert [p.name for p in backdrop.paths_at(8)] == ["xz_center.0008.exr", "canopy.0008.exr"]
    assert len(backdrop.files) == 8


def test_the_slice_extent_puts_each_pixel_on_its_sample_point():
    origin, size, cell = np.array([0.0, -3.0, 0.0]), np.array([12.0, 6.0, 8.0]), 0.5
    for axis, at in (("y", 0.0), ("z", 3.0), ("x", 4.0)):
        points, corner = slice_points(origin, size, cell, axis, at)
        rows, cols = points.shape[:2]
        columns, row_axis = {"x": "yz", "y": "xz", "z": "xy"}[axis]
        attributes = {"treewind:cell": cell, "treewind:origin": corner,
                      "treewind:columns": columns, "treewind:rows": row_axis}  # fmt: skip
        left, right, bottom, top = slice_extent(attributes, (rows, cols))
        c, r = "xyz".index(columns), "xyz".index(row_axis)
        # imshow(origin="upper"): pixel (i, j) at (left + (j + .5) cell, top - (i + .5) cell)
        np.testing.assert_allclose(points[0, 0, [c, r]], [left + cell / 2, top - cell / 2])
        np.testing.assert_allclose(points[-1, -1, [c, r]], [right - cell / 2, bottom + cell / 2])


def assert_refused(result, *fragments):
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error:"), result.output
    assert "Traceback" not in result.output
    for fragment in fragments:
        assert fragment in result.output


def test_bad_input_is_refused_with_one_line(runner, runs, tmp_path):
    run, _ = runs
    assert_refused(preview(runner, tmp_path), "not a treewind run")
    assert_refused(preview(runner, run, "-o", tmp_path / "v.avi"), "'.avi'", ".mp4 or .gif")
    assert_refused(preview(runner, run, "-o", "/proc/preview.mp4"), "/proc/preview.mp4")
    a_file = tmp_path / "file"
    a_file.write_text("")
    assert_refused(preview(runner, run, "-o", a_file / "v.mp4"), f"{a_file} is a file")
    assert_refused(preview(runner, run, "-o", tmp_path / "v.mp4", "--poster", a_file / "p.png"),
                   "poster")  # fmt: skip
    (tmp_path / "folder.mp4").mkdir()
    assert_refused(preview(runner, run, "-o", tmp_path / "folder.mp4"), "is a folder")
    assert_refused(preview(runner, run, "--tree", 3, "-o", tmp_path / "v.mp4"), "no tree 3")
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["file", "folder.mp4"]  # no leftovers


def test_an_empty_cache_is_refused_before_drawing(runner, runs, tmp_path, monkeypatch):
    run, _ = runs
    empty = tmp_path / "empty"
    (empty / "cache").mkdir(parents=True)
    shutil.copy(run / "cache" / "topology.npz", empty / "cache")

    def no_drawing(*args, **kwargs):
        raise AssertionError("drew a frame of an empty cache")

    monkeypatch.setattr("treewind.io.preview.PreviewFigure", no_drawing)
    monkeypatch.setattr("treewind.io.preview.scan", no_drawing)
    assert_refused(preview(runner, empty), str(empty), "no frames")
    assert sorted(p.name for p in empty.iterdir()) == ["cache"]


def test_an_encoder_failure_is_one_line_and_leaves_no_file(runner, runs, tmp_path, monkeypatch):
    _, bare = runs
    monkeypatch.setenv("IMAGEIO_FFMPEG_EXE", "/bin/false")  # exits at once: a broken pipe
    out = tmp_path / "v.mp4"
    assert_refused(preview(runner, bare, "-o", out, "--width", 320), f"{out}: cannot write the mp4")
    assert list(tmp_path.iterdir()) == []


def test_each_view_fills_its_panel_on_its_own_scale():
    """A stand wider (y) than tall (z): the side view gets a larger scale than the top
    view instead of the top view's; both panels are one size, each view's ranges hold
    the box, and the side view keeps the ground (its lowest z) at the bottom."""
    from treewind.io.preview import fit_layout

    low, high = np.array([20.0, -25.0, 0.0]), np.array([45.0, 25.0, 17.0])
    layout = fit_layout(low, high, 1280, 1, 16)
    side, top = layout.scales
    assert side > 1.2 * top
    assert layout.scale == top
    assert layout.width == 1280 and layout.height % 16 == 0
    sizes = []
    for (x, vertical), scale, v in zip(layout.limits, layout.scales, (2, 1), strict=True):
        assert x[0] <= low[0] and x[1] >= high[0]
        assert vertical[0] <= low[v] and vertical[1] >= high[v]
        sizes.append(((x[1] - x[0]) * scale, (vertical[1] - vertical[0]) * scale))
    np.testing.assert_allclose(sizes[0], sizes[1], rtol=1e-12)  # inches: one panel size
    assert layout.limits[0][1][0] == low[2]


def test_frames_missing_from_the_middle_are_named_and_skipped(runs, tmp_path):
    _, bare = runs
    source = tmp_path / "gappy"
    shutil.copytree(bare, source)
    for n in (3, 4, 6):
        (source / "cache" / f"frame.{n:04d}.npz").unlink()
    result = CliRunner().invoke(cli, ["preview", str(source), "--width", 320, "--no-poster"])
    assert result.exit_code == 0, result.output
    assert f"warning: {source}: frames 3-4, 6 missing from cache/" in result.output
    assert f"({FRAMES - 3} frames," in result.output


def test_two_processes_draw_the_same_frames_as_one(runs, tmp_path, monkeypatch):
    """The frames drawn by two worker processes, in tasks of 2 frames, are the images
    one process draws, in order (issue 35, item 7: the preview's speed)."""
    import treewind.io.preview as preview_module

    run, _ = runs
    monkeypatch.setattr(preview_module, "FRAMES_PER_TASK", 2)
    one, two = tmp_path / "one.gif", tmp_path / "two.gif"
    write_preview(open_run(run), one, width=480, workers=1)
    write_preview(open_run(run), two, width=480, workers=2)
    a, b = iio.imread(one, index=None), iio.imread(two, index=None)
    assert a.shape == b.shape and a.shape[0] == len(open_run(run).frame_numbers)
    np.testing.assert_array_equal(a, b)
