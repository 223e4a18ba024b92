"""`treewind tree` and building the trees of a config (scene.build_stand)."""

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from treewind.cli import cli
from treewind.config import parse_config
from treewind.scene import build_stand

ROOT = Path(__file__).resolve().parents[1]
PRESETS = ["quaking_aspen", "black_tupelo", "ca_black_oak", "weeping_willow"]


def test_tree_stats_and_glb_for_the_qsm(shared_ref, tmp_path):
    out = tmp_path / "qsm.glb"
    result = CliRunner().invoke(
        cli,
        ["tree", str(shared_ref / "qsm" / "QSM.csv"), "--stats", "-o", str(out), "--drag-points"],
    )
    assert result.exit_code == 0, result.output
    assert re.search(r"segments +1,149\n", result.output)
    assert re.search(r"height +3\.70 m\n", result.output)
    assert re.search(r"drag points \(0\.5 m cells\) +1,149\n", result.output)  # 1 / segment
    import pygltflib

    names = {node.name for node in pygltflib.GLTF2().load(str(out)).nodes}
    assert "drag_points" in names


@pytest.mark.parametrize("species", PRESETS)
def test_tree_presets_build_and_validate(species, tmp_path):
    """Each bundled preset builds and its glb passes the Khronos validator."""
    out = tmp_path / f"{species}.glb"
    result = CliRunner().invoke(cli, ["tree", species, "--stats", "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "leaves" in result.output
    validator = ROOT / "tools" / "gltf_validate.mjs"
    if (
        shutil.which("node") is None
        or not (ROOT / "tools" / "node_modules" / "gltf-validator").is_dir()
    ):
        pytest.skip("node or tools/node_modules/gltf-validator absent (make install adds it)")
    proc = subprocess.run(
        ["node", str(validator), str(out)], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stdout[-2000:]


@pytest.mark.parametrize(
    "args,fragment",
    [
        (["no_such_species"], "unknown species preset 'no_such_species'"),
        (["missing.csv"], "file not found"),
        (["quaking_aspen", "-o", "x.obj"], "ending in .glb"),
        (["quaking_aspen", "-p", "Levels"], "NAME=VALUE"),
        (["quaking_aspen", "--cell", "0"], "--cell must be a positive"),
    ],
)
def test_tree_bad_input(args, fragment):
    result = CliRunner().invoke(cli, ["tree", *args])
    assert result.exit_code == 2, result.output
    assert fragment in result.output


def test_tree_bad_weberpenn_parameter():
    result = CliRunner().invoke(cli, ["tree", "quaking_aspen", "-p", "Levels=9"])
    assert result.exit_code == 2
    assert "Levels" in result.output


def test_build_stand_is_deterministic_and_places_trees(shared_ref, tmp_path):
    qsm = shared_ref / "qsm" / "QSM.csv"
    text = f"""
seed: 3
trees:
  - source: qsm
    file: {qsm}
    position: [2.0, 1.0, 0.0]
    scale: 2.0
stand:
  layout: jittered
  rows: 2
  cols: 3
  spacing: [6.0, 5.0]
  jitter: 1.0
  tree:
    source: qsm
    file: {qsm}
"""
    config = parse_config(text, base_dir=tmp_path)
    a, b = build_stand(config), build_stand(config)
    assert a.tree_count == 7
    np.testing.assert_array_equal(a.position, b.position)
    for ta, tb in zip(a.trees, b.trees, strict=True):
        np.testing.assert_array_equal(ta.leaf_offset, tb.leaf_offset)
    assert a.position[0].tolist() == [2.0, 1.0, 0.0]
    # different trees of the stand get different seeds: their leaves differ
    assert not np.array_equal(a.trees[1].leaf_offset, a.trees[2].leaf_offset)
    assert a.trees[0].segment_length.sum() == pytest.approx(2 * a.trees[1].segment_length.sum())


@pytest.mark.parametrize(
    "name,content",
    [
        ("bad.mat", b"garbage"),
        ("bad73.mat", b"MATLAB 7.3 MAT-file".ljust(128, b" ")),
        ("bad.csv", b"ID,parentID,startX\n1,2\n"),
        ("bad.txt", b"radius length\n1 2 3\n"),
        ("bad.xml", b"<arbaro><species"),
        ("bad.yaml", b"params: [1, 2"),
        ("empty.csv", b""),
        ("binary.csv", bytes(range(256))),
    ],
)
def test_unreadable_tree_files_fail_cleanly(tmp_path, name, content):
    """Garbage in any tree format: one message naming the file, status 2, no traceback."""
    path = tmp_path / name
    path.write_bytes(content)
    result = CliRunner().invoke(cli, ["tree", str(path)])
    assert result.exit_code == 2, result.output
    assert name in result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)


def test_a_stand_built_in_worker_processes_is_the_serial_one(monkeypatch):
    """From `scene.PARALLEL_TREES` trees the stand is grown in forked worker processes
    (issue 20); each tree depends only on its spec and seed, so every array of every
    tree is the same as when they are grown one after the other."""
    import treewind.scene as scene

    config = parse_config(
        """
stand:
  layout: grid
  rows: 2
  cols: 2
  spacing: [6.0, 6.0]
  origin: [10.0, 0.0]
  tree: {source: weberpenn, species: quaking_aspen, params: {Levels: 2, 1Branches: 12}}
"""
    )
    assert 4 >= scene.PARALLEL_TREES
    parallel = build_stand(config)
    monkeypatch.setattr(scene, "PARALLEL_TREES", 10**9)
    serial = build_stand(config)
    assert len(parallel.trees) == len(serial.trees) == 4
    for a, b in zip(parallel.trees, serial.trees, strict=True):
        for name, value in vars(a).items():
            if isinstance(value, np.ndarray):
                np.testing.assert_array_equal(value, getattr(b, name), err_msg=name)
