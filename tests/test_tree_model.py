"""The static tree model: builder validation, parent-relative frames, derived measures,
and the QSM / skeleton readers on real files."""

from dataclasses import replace

import numpy as np
import pytest

from treewind import quaternion as quat
from treewind.scene import default_wood
from treewind.trees.builder import TreeBuilder, TreeError
from treewind.trees.measures import (
    diameter_at_breast_height,
    first_frequency_estimate,
    frontal_area,
    height,
    rest_pose,
    segment_mass,
    subtree_mass,
    total_leaf_area,
)
from treewind.trees.qsm import read_qsm
from treewind.trees.skeleton import read_skeleton_csv


def random_tree(n=60, seed=0):
    """A random branching tree in world coordinates: (builder, base, tip)."""
    rng = np.random.default_rng(seed)
    base, tip, parent = [np.zeros(3)], [np.array([0.0, 0.0, 1.0])], [-1]
    for i in range(1, n):
        p = int(rng.integers(0, i))
        along = rng.uniform(0.2, 1.0)
        b = base[p] + along * (tip[p] - base[p])
        d = rng.normal(size=3)
        d[2] = abs(d[2])
        t = b + rng.uniform(0.1, 0.8) * d / np.linalg.norm(d)
        base.append(b)
        tip.append(t)
        parent.append(p)
    builder = TreeBuilder("random")
    for i in range(n):
        builder.add_segment(parent[i], base[i], tip[i], 0.05, 0.03, order=int(i > 0), branch=i)
    return builder, np.array(base), np.array(tip)


def test_rest_pose_reproduces_the_world_geometry():
    """Parent-relative frames composed root to leaves give back the built geometry."""
    builder, base, tip = random_tree()
    tree = builder.finalize(default_wood())
    pose = rest_pose(tree)
    # 60 compositions of float64 quaternions: error ~ 60 * 1e-16 m per metre of tree.
    np.testing.assert_allclose(pose.base, base, atol=1e-12)
    np.testing.assert_allclose(pose.tip, tip, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(tree.segment_rest_rotation, axis=1), 1.0, atol=1e-14)


def test_leaves_round_trip_through_segment_frames():
    builder, base, tip = random_tree(n=10)
    rng = np.random.default_rng(1)
    seg = rng.integers(0, 10, 20)
    pos = base[seg] + rng.uniform(0, 1, (20, 1)) * (tip[seg] - base[seg]) + 0.05
    axis = rng.normal(size=(20, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    normal = np.cross(axis, rng.normal(size=(20, 3)))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    builder.add_leaves(seg, pos, axis, normal, 0.08, 0.05)
    tree = builder.finalize(default_wood())
    pose = rest_pose(tree)
    world = quat.multiply(pose.rotation[tree.leaf_segment], tree.leaf_rotation)
    np.testing.assert_allclose(
        pose.base[seg] + quat.rotate(pose.rotation[seg], tree.leaf_offset), pos, atol=1e-12
    )
    np.testing.assert_allclose(quat.rotate(world, [0.0, 0.0, 1.0]), axis, atol=1e-12)
    np.testing.assert_allclose(quat.rotate(world, [0.0, 1.0, 0.0]), normal, atol=1e-12)
    assert tree.segment_leaf_count.sum() == 20
    assert total_leaf_area(tree) == pytest.approx(20 * np.pi / 4 * 0.08 * 0.05)


def _set(name, index, value):
    """A mutation of one column of a tree's segments (see the test below)."""

    def mutate(columns):
        columns[name][index] = value(columns) if callable(value) else value

    return mutate


@pytest.mark.parametrize(
    "mutate,fragment",
    [
        (_set("parent", 5, 7), "segment 5: its parent does not come before it"),
        (_set("tip", 3, lambda c: c["base"][3]), "segment 3: length is zero"),
        (_set("radius_tip", 4, -0.01), "segment 4: radius must be positive"),
        (_set("base", 2, [np.nan, 0, 0]), "segment 2: base or tip"),
        (_set("parent", 6, -1), "exactly one root"),
    ],
)
def test_invalid_trees_name_the_segment(mutate, fragment):
    _, base, tip = random_tree(n=10)
    columns = {
        "parent": np.array([-1, 0, 0, 1, 1, 2, 2, 3, 5, 8]),
        "base": base,
        "tip": tip,
        "radius_base": np.full(10, 0.05),
        "radius_tip": np.full(10, 0.03),
    }
    mutate(columns)
    builder = TreeBuilder("random")
    builder.add_segments(**columns, order=np.ones(10), branch=np.arange(10))
    with pytest.raises(TreeError, match=fragment):
        builder.finalize(default_wood())


def test_measures_of_a_uniform_cantilever():
    """A single vertical cylinder: frontal area 2 r H, mass rho pi r^2 H, and the beam
    formula f1 = (1.8751^2/2 pi) sqrt(EI/(rho A H^4)) [VALIDATION.md, Trees]."""
    r, h, e, rho = 0.1, 10.0, 9.5e9, 800.0
    builder = TreeBuilder("pole")
    n = 16
    for i in range(n):
        builder.add_segment(i - 1, [0, 0, h * i / n], [0, 0, h * (i + 1) / n], r, r)
    tree = builder.finalize(replace(default_wood(), youngs_modulus=e, density=rho))
    assert height(tree) == pytest.approx(h)
    assert diameter_at_breast_height(tree) == pytest.approx(2 * r)
    assert frontal_area(tree, (1, 0, 0))["wood"] == pytest.approx(2 * r * h)
    assert frontal_area(tree, (0, 0, 1))["wood"] == pytest.approx(0.0, abs=1e-12)
    assert subtree_mass(tree)[0] == pytest.approx(rho * np.pi * r**2 * h)
    assert subtree_mass(tree)[-1] == pytest.approx(segment_mass(tree)[-1])
    inertia, area = np.pi * r**4 / 4, np.pi * r**2
    f1 = 1.8751**2 / (2 * np.pi) * np.sqrt(e * inertia / (rho * area * h**4))
    assert first_frequency_estimate(tree) == pytest.approx(f1, rel=1e-4)


def test_simpleforest_csv(shared_ref):
    """rTwig's QSM.csv: 1149 cylinders, the file's own parents, height and base radius."""
    path = shared_ref / "qsm" / "QSM.csv"
    tree = read_qsm(path, default_wood())
    table = np.genfromtxt(path, delimiter=",", names=True, autostrip=True)
    assert tree.segment_count == 1149
    np.testing.assert_array_equal(tree.segment_parent, table["parentID"].astype(int))
    z = np.concatenate([table["startZ"], table["endZ"]])
    assert height(tree) == pytest.approx(z.max() - table["startZ"][0], abs=1e-9)
    assert tree.segment_radius_base[0] == pytest.approx(table["radius"][0])
    np.testing.assert_allclose(tree.segment_length, table["length"], rtol=1e-4, atol=1e-6)
    np.testing.assert_array_equal(tree.segment_order, table["branchOrder"].astype(int))


def test_treeqsm_mat_matches_treeqsms_own_tree_data(shared_ref):
    """rTwig's QSM.mat: height and DBH as TreeQSM itself reported them (treedata)."""
    from scipy import io as sio

    path = shared_ref / "qsm" / "QSM.mat"
    data = sio.loadmat(path, squeeze_me=True, struct_as_record=False)["OptQSM"].treedata
    tree = read_qsm(path, default_wood())
    assert tree.segment_count == 1136
    # TreeQSM stores single precision; its TreeHeight is max z minus the base z.
    assert height(tree) == pytest.approx(float(data.TreeHeight), abs=1e-4)
    assert diameter_at_breast_height(tree) == pytest.approx(float(data.DBHqsm), rel=1e-3)


def test_qsm_errors(tmp_path):
    with pytest.raises(TreeError, match="not found"):
        read_qsm(tmp_path / "none.csv", default_wood())
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(TreeError, match="missing column"):
        read_qsm(bad, default_wood())
    with pytest.raises(TreeError, match="extension"):
        read_qsm(bad.rename(tmp_path / "bad.xyz"), default_wood())


SKELETON = """id,parent,x0,y0,z0,x1,y1,z1,radius
30,10,0,0,2,1,0,3,0.02
10,-1,5,5,1,5,5,2,0.1
20,10,5,5,2,5,5,3,0.05
"""


def test_skeleton_csv_sorts_and_recentres(tmp_path):
    path = tmp_path / "s.csv"
    path.write_text(SKELETON.replace("0,0,2,1,0,3", "5,5,2,6,5,3"))
    tree = read_skeleton_csv(path, default_wood())
    assert tree.segment_parent.tolist() == [-1, 0, 0]
    pose = rest_pose(tree)
    np.testing.assert_allclose(pose.base[0], 0.0)
    assert height(tree) == pytest.approx(2.0)
    # breadth-first from the root, children in file order: 10, then 30, then 20; the
    # straight child (20, vertical) continues the stem, the slanted one (30) branches
    assert tree.segment_order.tolist() == [0, 1, 0]
    np.testing.assert_allclose(pose.axis[2], [0.0, 0.0, 1.0], atol=1e-12)


def test_skeleton_errors(tmp_path):
    path = tmp_path / "s.csv"
    path.write_text("id,parent,x0\n1,-1,0\n")
    with pytest.raises(TreeError, match="lacks column"):
        read_skeleton_csv(path, default_wood())
    path.write_text(SKELETON.replace("30,10", "30,99"))
    with pytest.raises(TreeError, match="parent 99, which is not in the file"):
        read_skeleton_csv(path, default_wood())
    path.write_text(SKELETON.replace("10,-1", "10,30"))
    with pytest.raises(TreeError, match="exactly one root"):
        read_skeleton_csv(path, default_wood())


def test_wood_stiffens_and_densifies_with_age():
    """Thin (young) segments get juvenile wood, thick ones mature wood [Selino 2011, §3.4
    after Akagi & Kitajima 2006; rule in treewind.trees.wood]."""
    builder = TreeBuilder("two")
    builder.add_segment(-1, [0, 0, 0], [0, 0, 1], 0.2, 0.1)
    builder.add_segment(0, [0, 0, 1], [0, 0, 1.5], 0.004, 0.002)
    material = replace(default_wood(), youngs_modulus=1e10, density=700.0)
    tree = builder.finalize(material)
    assert tree.segment_youngs_modulus[0] == pytest.approx(1e10)
    assert tree.segment_density[0] == pytest.approx(700.0)
    s = 0.003 / material.mature_radius
    assert tree.segment_youngs_modulus[1] == pytest.approx(1e10 * (0.6 + 0.4 * s))
    assert tree.segment_density[1] == pytest.approx(700.0 * (0.85 + 0.15 * s))
