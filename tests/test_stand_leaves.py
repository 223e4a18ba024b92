"""The leaf rule for leafless sources, stands, the TreeQSM text reader and tree scaling."""

from dataclasses import replace

import numpy as np
import pytest

from treewind.errors import TreewindInputError
from treewind.scene import default_leaves, default_wood
from treewind.trees.builder import TreeBuilder
from treewind.trees.leaves import add_leaves_by_rule
from treewind.trees.load import TreeSpec, build_tree, scale_tree, spec_from_path
from treewind.trees.measures import height, total_leaf_area
from treewind.trees.qsm import TREEQSM_TXT_COLUMNS, read_qsm
from treewind.trees.stand import grid_positions, jittered_grid_positions, tree_seeds


def leafy_tree(seed=0):
    rng = np.random.default_rng(seed)
    builder = TreeBuilder("leafy")
    base, tip = [np.zeros(3)], [np.array([0.0, 0.0, 3.0])]
    builder.add_segment(-1, base[0], tip[0], 0.08, 0.05)
    for i in range(1, 25):
        p = int(rng.integers(0, i))
        b = base[p] + rng.uniform(0.3, 1.0) * (tip[p] - base[p])
        d = rng.normal(size=3)
        t = b + rng.uniform(0.05, 1.5) * d / np.linalg.norm(d)
        builder.add_segment(p, b, t, 0.009, 0.004, order=1, branch=i)
        base.append(b)
        tip.append(t)
    base, tip = np.array(base), np.array(tip)
    radius = np.r_[0.065, np.full(24, 0.0065)]
    add_leaves_by_rule(builder, base, tip, radius, replace(default_leaves(), per_metre=30), seed)
    return builder.finalize(default_wood())


def test_leaf_rule_density_and_determinism():
    """Twigs carry per_metre leaves per metre on average; thick wood none."""
    a, b = leafy_tree(seed=5), leafy_tree(seed=5)
    np.testing.assert_array_equal(a.leaf_offset, b.leaf_offset)
    twig_length = a.segment_length[1:].sum()
    # Poisson-like count: the rounding is unbiased, so the total is within a few leaves
    assert abs(a.leaf_count - 30 * twig_length) <= 25
    assert a.segment_leaf_count[0] == 0


def test_stand_layouts_and_seeds():
    grid = grid_positions(3, 6, (5.0, 4.0), (10.0, 0.0))
    assert grid.shape == (18, 2)
    assert grid[:, 0].min() == 10.0 and grid[:, 0].max() == 20.0
    assert grid[:, 1].mean() == pytest.approx(0.0)
    jittered = jittered_grid_positions(3, 6, (5.0, 4.0), (10.0, 0.0), 1.0, seed=1)
    assert (np.linalg.norm(jittered - grid, axis=1) <= 1.0).all()
    assert not np.allclose(jittered, grid)
    np.testing.assert_array_equal(
        jittered, jittered_grid_positions(3, 6, (5.0, 4.0), (10.0, 0.0), 1.0, seed=1)
    )
    seeds = tree_seeds(7, 18)
    assert len(set(seeds)) == 18 and seeds == tree_seeds(7, 18)


def test_treeqsm_text_with_and_without_header(shared_ref, tmp_path):
    """A TreeQSM 2.4 text cylinder file written from the .mat reads back as the .mat."""
    from scipy import io as sio

    mat = shared_ref / "qsm" / "QSM.mat"
    cyl = sio.loadmat(mat, squeeze_me=True, struct_as_record=False)["OptQSM"].cylinder
    table = np.column_stack(
        [
            cyl.radius,
            cyl.length,
            cyl.start,
            cyl.axis,
            cyl.parent,
            cyl.extension,
            cyl.branch,
            cyl.BranchOrder,
            cyl.PositionInBranch,
        ]
    )
    body = "\n".join("\t".join(f"{v:.9g}" for v in row) for row in table)
    with_header = tmp_path / "cyl.txt"
    with_header.write_text(
        "radius (m)\tlength (m)\tstart_point\taxis_direction\tparent\t"
        "extension\tbranch\tbranch_order\tposition_in_branch\n" + body
    )
    reference = read_qsm(mat, default_wood())
    from_text = read_qsm(with_header, default_wood())
    np.testing.assert_array_equal(from_text.segment_parent, reference.segment_parent)
    np.testing.assert_allclose(from_text.segment_length, reference.segment_length, rtol=1e-6)
    headerless = tmp_path / "cyl2.txt"
    headerless.write_text(body)
    with pytest.raises(TreewindInputError, match="no header row"):
        read_qsm(headerless, default_wood())
    tree = read_qsm(headerless, default_wood(), columns=list(TREEQSM_TXT_COLUMNS[:13]))
    assert tree.segment_count == reference.segment_count


def test_scale_tree():
    tree = leafy_tree()
    big = scale_tree(tree, 2.0)
    assert height(big) == pytest.approx(2 * height(tree))
    assert total_leaf_area(big) == pytest.approx(4 * total_leaf_area(tree))


def test_qsm_spec_gets_leaves(shared_ref):
    spec = spec_from_path(str(shared_ref / "qsm" / "QSM.csv"), default_leaves(), default_wood())
    assert spec.kind == "qsm"
    tree = build_tree(
        TreeSpec(
            kind="qsm",
            file=spec.file,
            material=default_wood(),
            leaves=replace(default_leaves(), per_metre=50, max_radius=0.02),
        )
    )
    assert tree.leaf_count > 0
    assert (
        build_tree(
            TreeSpec(
                kind="qsm",
                file=spec.file,
                material=default_wood(),
                leaves=replace(default_leaves(), per_metre=0),
            )
        ).leaf_count
        == 0
    )


def test_treeqsm_mat_v73_through_hdf5(shared_ref, tmp_path):
    """A v7.3 .mat (HDF5, the MATLAB header in a 512-byte user block, matrices stored
    column-major) of the same QSM reads back as the v7 file does."""
    h5py = pytest.importorskip("h5py")
    from scipy import io as sio

    mat = shared_ref / "qsm" / "QSM.mat"
    cyl = sio.loadmat(mat, squeeze_me=True, struct_as_record=False)["OptQSM"].cylinder
    path = tmp_path / "qsm73.mat"
    with h5py.File(path, "w", userblock_size=512) as f:
        group = f.create_group("OptQSM").create_group("cylinder")
        for name in ("radius", "length", "start", "axis", "parent", "BranchOrder", "branch"):
            value = np.asarray(getattr(cyl, name), dtype=np.float64)
            group.create_dataset(name, data=np.atleast_2d(value.reshape(len(cyl.radius), -1)).T)
    header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created by: treewind tests".ljust(116)
    with open(path, "r+b") as f:
        f.write(header + b"\0" * 8 + b"\x00\x02" + b"IM")
    v73, v7 = read_qsm(path, default_wood()), read_qsm(mat, default_wood())
    np.testing.assert_array_equal(v73.segment_parent, v7.segment_parent)
    np.testing.assert_allclose(v73.segment_length, v7.segment_length, rtol=1e-12)
    np.testing.assert_array_equal(v73.segment_order, v7.segment_order)
