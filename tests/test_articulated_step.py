"""The articulated step's numerics: the exact joint-space solve on a light chain, the
weight's stiffness and the buckling guard, a weeping willow under its weight and in a
gale (issue 32's runaways).

The reference of the first test is the textbook one: the joint-space mass matrix
M = sum_b (m_b J_v^T J_v + J_w^T I_b J_w) of the bodies' Jacobians, and Newmark's average
acceleration rule, (M + h^2/4 K) a = -K h v from rest with joint rates v [Newmark 1959;
Featherstone 2008, ch. 6-7 for the articulated-body algorithm that solves the same
system in O(n)].
"""

import numpy as np
import pytest
from joint_space import joint_space_mass

from treewind import quaternion as quat
from treewind.kernels.buckling import guard_buckling
from treewind.parameters import default_branch_parameters, default_drag_parameters
from treewind.physics.branches import BranchDynamics, build_forest, tree_mechanics
from treewind.physics.drag import SegmentDrag
from treewind.scene import default_leaves, default_wood
from treewind.state import Stand
from treewind.trees.builder import TreeBuilder
from treewind.trees.load import TreeSpec, build_tree
from treewind.trees.reference import MATERIAL
from treewind.units import GRAVITY


def stand_of(tree):
    return Stand(trees=[tree], position=np.zeros((1, 3)), rotation=np.zeros(1))


def whip(links: int = 27, length: float = 0.27):
    """A willow's whip: links of `length` m rising at 45 degrees and curving over to hang
    straight down, radius tapering from 18 to 0.6 mm (the Weber-Penn willow's level-1
    branches, whose first link is ~100x the last one's mass)."""
    builder = TreeBuilder("whip")
    angle = np.radians(45.0 - 135.0 * np.arange(links) / (links - 1))
    radius = 0.018 * (0.6 / 18.0) ** (np.arange(links + 1) / links)
    base = np.zeros(3)
    for k in range(links):
        d = np.array([np.cos(angle[k]), 0.15 * np.sin(3.0 * k / links), np.sin(angle[k])])
        tip = base + length * d / np.linalg.norm(d)
        builder.add_segment(k - 1, base, tip, radius[k], radius[k + 1])
        base = tip
    return builder.finalize(MATERIAL)


@pytest.mark.parametrize("h", [1 / 384, 1 / 96])
def test_the_step_solves_the_exact_joint_space_system_on_a_whip(h):
    """One step from rest with small random joint rates (so the velocity products are
    ~1e-12 of the springs') against the dense solve: within 1e-7 of the largest
    acceleration (measured 1e-8; the dense solve itself is good to ~1e-9, cond(M) ~ 1e7).
    About the world origin and without keeping the articulated inertias symmetric the
    same step was 30-100% wrong at 2.6 ms: the elimination multiplied the skew part of
    their rounding by ~4 a joint."""
    params = default_branch_parameters(damping="first_mode", damping_ratio=0.0, gravity=0.0,
                                       anchorage="clamped", stiffness="drawn")  # fmt: skip
    dyn = BranchDynamics(build_forest(stand_of(whip()), params), "articulated")
    m = dyn.forest.segment_count
    rates = 1e-6 * np.random.default_rng(0).normal(size=3 * m)
    mass = joint_space_mass(dyn)
    stiffness = np.diag(dyn.forest.stiffness.ravel())
    expected = np.linalg.solve(mass + h * h / 4 * stiffness, -stiffness @ (h * rates))
    dyn.joint_velocity[:] = rates.reshape(m, 3)
    dyn.step(np.zeros((m, 3)), dyn.base.copy(), h)
    error = np.abs(dyn.joint_accel.ravel() - expected).max()
    assert error <= 1e-7 * np.abs(expected).max()


def small_tree():
    """Seven links of a branched tree at random angles, heavy for their springs."""
    rng = np.random.default_rng(3)
    parent = [-1, 0, 1, 1, 2, 4, 3]
    builder = TreeBuilder("bush")
    tips = []
    for p in parent:
        base = np.zeros(3) if p < 0 else tips[p]
        d = rng.normal(size=3)
        d[2] = abs(d[2]) + 0.5
        tip = base + rng.uniform(0.4, 1.0) * d / np.linalg.norm(d)
        builder.add_segment(p, base, tip, 0.02, 0.018)
        tips.append(tip)
    return builder.finalize(MATERIAL)


def weight_potential_hessian(tree, mass, com, stiffness, step=1e-4):
    """The Hessian of sum theta.K theta/2 + sum m g z over the joints' rotation vectors
    (each joint R = R_parent E exp(theta)), by central differences."""
    from treewind.kernels.quaternion import exp_parts

    m = tree.segment_count
    offset, rest = tree.segment_rest_offset, tree.segment_rest_rotation

    def potential(flat):
        theta = flat.reshape(m, 3)
        rotation, base = np.empty((m, 4)), np.empty((m, 3))
        for i in range(m):
            local = quat.multiply(rest[i], np.array(exp_parts(*theta[i])))
            p = tree.segment_parent[i]
            rotation[i] = local if p < 0 else quat.multiply(rotation[p], local)
            base[i] = offset[i] if p < 0 else base[p] + quat.rotate(rotation[p], offset[i])
        x = base + quat.rotate(rotation, com)
        return 0.5 * np.sum(stiffness * theta**2) + GRAVITY * np.sum(mass * x[:, 2])

    n = 3 * m
    hessian = np.empty((n, n))
    for a in range(n):
        for c in range(n):
            ea, ec = np.zeros(n), np.zeros(n)
            ea[a], ec[c] = step, step
            hessian[a, c] = (
                potential(ea + ec) - potential(ea - ec) - potential(ec - ea) + potential(-ea - ec)
            ) / (4 * step * step)
    return hessian


def test_the_buckling_guard_factors_the_weights_stiffness_exactly():
    """`guard_buckling`'s condensed joint stiffnesses D_k are the pivots of the potential's
    Hessian: sum log|det D_k| = log|det H| and the signs agree, on a bush whose weight
    buckles it (H has negative eigenvalues); guarded at a margin of 2, its Hessian is
    positive definite."""
    from treewind.physics.branches import _segment_dynamics
    from treewind.trees.measures import rest_pose

    tree = small_tree()
    mass, com, _ = _segment_dynamics(tree, 0.0)
    mass = mass * 40.0  # heavy enough to buckle on its own springs
    stiffness = np.column_stack([np.full(7, 40.0), np.full(7, 40.0), np.full(7, 15.0)])
    pose = rest_pose(tree)
    axes = np.stack([quat.rotate(pose.rotation, np.broadcast_to(e, (7, 3))) for e in np.eye(3)], 2)
    x = pose.base + quat.rotate(pose.rotation, com)
    g = np.array([0.0, 0.0, -GRAVITY])
    parent = tree.segment_parent.astype(np.int64)
    hessian = weight_potential_hessian(tree, mass, com, stiffness)
    assert np.linalg.eigvalsh(hessian).min() < 0.0  # the bush buckles unguarded
    k = stiffness.copy()
    stiffened, condensed = guard_buckling(parent, np.ascontiguousarray(axes), pose.base, mass, x, g,
                                          k, 0.0)  # fmt: skip
    assert not stiffened.any()
    sign, logdet = np.linalg.slogdet(hessian)
    pivots = [np.linalg.slogdet(d) for d in condensed]
    assert np.prod([p[0] for p in pivots]) == sign
    # 5e-5: the differences' own spread (log|det H| moves by 1.2e-5 between steps of
    # 5e-5 and 2e-4 rad: the round-off of V ~ 1e3 J over step^2)
    assert sum(p[1] for p in pivots) == pytest.approx(logdet, abs=5e-5)
    stiffened, _ = guard_buckling(parent, np.ascontiguousarray(axes), pose.base, mass, x, g, k, 2.0)
    assert stiffened.any()
    assert np.linalg.eigvalsh(weight_potential_hessian(tree, mass, com, k)).min() > 0.0


def test_the_weights_hessian_as_a_bilinear_form():
    """`_WeightForm` (the trunk mode's Ritz stiffness) against the finite-difference
    Hessian of the potential on the heavy bush: every entry, from pairs of unit joint
    rotations (1e-6 of the largest: the differences' round-off, as above)."""
    from treewind.physics.branches import _segment_dynamics, _WeightForm
    from treewind.trees.measures import rest_pose

    tree = small_tree()
    mass, com, _ = _segment_dynamics(tree, 0.0)
    mass = mass * 40.0
    stiffness = np.column_stack([np.full(7, 40.0), np.full(7, 40.0), np.full(7, 15.0)])
    weight = weight_potential_hessian(tree, mass, com, stiffness) - np.diag(stiffness.ravel())
    pose = rest_pose(tree)
    form = _WeightForm(tree, pose.base + quat.rotate(pose.rotation, com), mass, GRAVITY)
    units = [form.prepare(e.reshape(7, 3)) for e in np.eye(21)]
    dense = np.array([[form.pair(a, b) for b in units] for a in units])
    np.testing.assert_allclose(dense, weight, atol=1e-6 * np.abs(weight).max())


def column(links: int):
    """A vertical chain of `links` links 1 m long with 1 kg at its top, joints of 1e-3
    N m/rad: a column far too weak for its load (g = 1 m/s^2)."""
    parent = np.arange(-1, links - 1).astype(np.int64)
    axes = np.ascontiguousarray(np.broadcast_to(np.eye(3), (links, 3, 3)))
    base = np.column_stack([np.zeros(links), np.zeros(links), np.arange(links, dtype=float)])
    mass = np.zeros(links)
    mass[-1] = 1.0
    com = base + np.array([0.0, 0.0, 1.0])
    return parent, axes, base, mass, com, np.full((links, 3), 1e-3)


def column_hessian(links, stiffness, weight=1.0):
    """H of the column about one bending axis: the springs, minus the top load's
    geometric stiffness weight x (links - max(i, j)) (turning joints i and j by a and b
    lowers the top by (links - i) a^2/2 + ... [the discrete Euler column])."""
    i = np.arange(links)
    return np.diag(stiffness) - weight * (links - np.maximum.outer(i, i))


@pytest.mark.parametrize("links", [12, 30])
def test_the_buckling_guard_stiffens_a_column_as_a_column(links):
    """A weak column under a top load: the guarded column stands under twice its load
    and no less (its springs 1% lower buckle under it: the least stiffening of its
    shape), the springs follow the moment they carry (the same factor of the rigid pull
    P (N - j) l at every joint, so nothing runs away at the base), and that factor is the
    discrete Euler column's: 2 lambda_max of (N - max(i, j)) / sqrt((N - i)(N - j))
    [Timoshenko & Gere 1961, ch. 2 for the continuous P_cr = pi^2 EI / 4 L^2]. The
    greedy rule before (each failing joint alone) stiffened the base of the 30-link
    column 7e7x its rigid pull."""
    parent, axes, base, mass, com, k = column(links)
    guard_buckling(parent, axes, base, mass, com, np.array([0.0, 0.0, -1.0]), k, 2.0)
    rigid = links - np.arange(links)  # N m/rad: the top load's moment about each joint
    factor = k[:, 0] / rigid
    s = 1.0 / np.sqrt(rigid)
    euler = 2.0 * np.linalg.eigvalsh(-column_hessian(links, 0 * rigid) * np.outer(s, s)).max()
    # 1%: the bisection's FACTOR_TOLERANCE
    assert factor == pytest.approx(np.full(links, euler), rel=0.011)
    assert np.linalg.eigvalsh(column_hessian(links, k[:, 0], weight=2.0)).min() > 0.0
    assert np.linalg.eigvalsh(column_hessian(links, 0.99 * k[:, 0], weight=2.0)).min() < 0.0


DRAWN = dict(stiffness="drawn", damping="structural", damping_ratio=0.03, gravity=GRAVITY,
             anchorage="spring")  # fmt: skip


def largest_angle_at_rest(forest, steps: int) -> float:
    """rad: the largest joint angle from the drawn pose after `steps` articulated steps
    of 1/96 s with the weight and no other load."""
    dyn = BranchDynamics(forest, "articulated")
    m = forest.segment_count
    for _ in range(steps):
        dyn.step(np.zeros((m, 3)), dyn.base.copy(), 1 / 96)
    return float((2 * np.arccos(np.clip(np.abs(dyn.joint_rotation[:, 0]), 0, 1))).max())


@pytest.fixture(scope="module")
def willow():
    spec = TreeSpec(kind="weberpenn", species="weeping_willow", leaves=default_leaves(),
                    material=default_wood(), species_wood=True, refine_trunk=True)  # fmt: skip
    tree = build_tree(spec, 0)
    forest = build_forest(stand_of(tree), default_branch_parameters(**DRAWN))
    return tree, forest


def test_a_willow_of_eight_limbs_stands_still_under_its_weight():
    """The weeping willow with 8 of its 25 limbs (20,481 segments; the whole tree's test
    below is `make validate`'s), 3 s at rest with its weight at 1/96 s steps: every
    joint within 1e-6 rad of the drawn pose. The guard stiffens some of its joints;
    with a guard that stiffens none, its upright shoots buckle from round-off: 5e-6 rad
    at 2.5 s, 5e-4 rad at 3 s, 1.5 rad at 4 s (measured; with 4 limbs nothing buckles
    either way, so 8)."""
    spec = TreeSpec(kind="weberpenn", species="weeping_willow", leaves=default_leaves(),
                    material=default_wood(), species_wood=True, refine_trunk=True,
                    params={"1Branches": 8})  # fmt: skip
    params = default_branch_parameters(**DRAWN)
    tree = build_tree(spec, 0)
    assert tree_mechanics(tree, params).stiffened > 0
    assert largest_angle_at_rest(build_forest(stand_of(tree), params), 288) < 1e-6


@pytest.mark.reference  # 64,776 segments: 36-44 s each (make validate)
def test_the_weeping_willow_stands_still_under_its_weight(willow):
    """4 s at rest with its weight at 1/96 s steps: every joint within 1e-6 rad of the
    drawn pose. Before the guard factored the weight's stiffness with the subtrees free
    (issue 32), a chain of its upright shoots passed the per-joint test and buckled
    from round-off after 3 s (3.5 m at a twig's tip)."""
    _, forest = willow
    assert largest_angle_at_rest(forest, 384) < 1e-6


@pytest.mark.reference  # 64,776 segments: 36-44 s each (make validate)
def test_the_weeping_willow_in_a_gale_at_one_step_a_frame(willow):
    """9 m/s (ramped over 0.5 s) with its weight, 24 steps/s, 4 s: its whips flail but
    stay bounded (joint rates measured up to 32 rad/s; the steps split 7x on average,
    16 at most). Before the joints were integrated in
    their rotation vectors, the steps split by the segments' spin and the articulated
    inertias kept symmetric, this ran away within 2 s (thousands of rad/s)."""
    _, forest = willow
    dyn = BranchDynamics(forest, "articulated")
    drag = SegmentDrag(forest, default_drag_parameters())
    wind = np.zeros((forest.segment_count, 3))
    h, largest = 1 / 24, 0.0
    for s in range(96):
        wind[:, 0] = 9.0 * min(1.0, (s + 1) * h / 0.5)
        segments = dyn.segments()
        force, jacobian = drag.linearised(wind, segments)
        dyn.step(force, segments.mid, h, jacobian)
        largest = max(largest, float(np.abs(dyn.joint_velocity).max()))
    assert np.isfinite(dyn.joint_rotation).all()
    assert largest < 100.0


def test_each_tree_of_a_stand_is_split_by_its_own_spin_and_steps_as_it_would_alone():
    """The branch step splits each tree's step by the tree's own fastest spin (issue
    34: the 18-tree stand split every tree as finely as its fastest one): a whip
    spinning at 20 rad/s and one at rest take different splits in one stand, and each
    comes out bit for bit as it does stepped alone."""
    params = default_branch_parameters(**DRAWN)
    trees, positions = [whip(12), whip(12)], np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    stand = Stand(trees=trees, position=positions, rotation=np.zeros(2))
    both = BranchDynamics(build_forest(stand, params), "articulated")
    alone = [
        BranchDynamics(build_forest(Stand([t], p[None], np.zeros(1)), params), "articulated")
        for t, p in zip(trees, positions, strict=True)
    ]
    both.joint_velocity[:12] = 20.0 / 12  # the first whip's tip spins at ~20 rad/s
    alone[0].joint_velocity[:] = 20.0 / 12
    h = 1 / 24
    cycles = both.tree_subcycles(h)
    assert cycles[0] > 1 and cycles[1] == 1, cycles
    rng = np.random.default_rng(1)
    for _ in range(3):
        force = rng.normal(scale=0.05, size=(24, 3))
        applied = both.step(force, both.base.copy(), h)
        parts = [
            a.step(force[12 * i : 12 * (i + 1)], a.base.copy(), h) for i, a in enumerate(alone)
        ]
        for i, a in enumerate(alone):
            rows = slice(12 * i, 12 * (i + 1))
            assert np.array_equal(applied[rows], parts[i])
            for name in ("joint_rotation", "joint_velocity", "joint_accel", "base", "rotation"):
                assert np.array_equal(getattr(both, name)[rows], getattr(a, name)), name
            assert np.array_equal(both.base_load[i], a.base_load[0])
