"""Quantities derived from a TreeModel, computed when asked, never stored [issue 3 §1].

All lengths in m, masses in kg, areas in m^2, frequencies in Hz.
"""

from dataclasses import dataclass

import numpy as np

from treewind import quaternion as quat
from treewind.kernels.kinematics import accumulate_subtree, forward_kinematics
from treewind.state import TreeModel

#: Height of the diameter at breast height above the base of the trunk, m.
BREAST_HEIGHT = 1.3


@dataclass(frozen=True)
class RestPose:
    """World pose of every segment at rest.

    base:     (m, 3) float64, m
    tip:      (m, 3) float64, m
    rotation: (m, 4) float64, unit quaternion, segment frame to world
    """

    base: np.ndarray
    tip: np.ndarray
    rotation: np.ndarray

    @property
    def axis(self) -> np.ndarray:
        """(m, 3) float64, unit direction base -> tip."""
        return quat.rotate(self.rotation, np.broadcast_to([0.0, 0.0, 1.0], self.base.shape))


def rest_pose(tree: TreeModel) -> RestPose:
    """Forward kinematics of the rest frames, root to leaves."""
    m = tree.segment_count
    base = np.empty((m, 3))
    rotation = np.empty((m, 4))
    forward_kinematics(
        tree.segment_parent, tree.segment_rest_offset, tree.segment_rest_rotation, base, rotation
    )
    axis = quat.rotate(rotation, np.broadcast_to([0.0, 0.0, 1.0], (m, 3)))
    return RestPose(base=base, tip=base + axis * tree.segment_length[:, None], rotation=rotation)


def segment_volume(tree: TreeModel) -> np.ndarray:
    """Wood volume of each segment as a frustum: pi L (r0^2 + r0 r1 + r1^2) / 3, (m,) m^3."""
    r0, r1 = tree.segment_radius_base, tree.segment_radius_tip
    return np.pi * tree.segment_length * (r0 * r0 + r0 * r1 + r1 * r1) / 3.0


def segment_mass(tree: TreeModel) -> np.ndarray:
    """Wood mass of each segment, (m,) kg (leaves not included)."""
    return segment_volume(tree) * tree.segment_density


def subtree_mass(tree: TreeModel) -> np.ndarray:
    """Wood mass of each segment and everything it carries, (m,) kg."""
    out = np.empty(tree.segment_count)
    accumulate_subtree(tree.segment_parent, segment_mass(tree), out)
    return out


def height(tree: TreeModel, pose: RestPose | None = None) -> float:
    """Top of the tree above the base of its trunk, m."""
    pose = pose or rest_pose(tree)
    top = max(pose.base[:, 2].max(), pose.tip[:, 2].max())
    return float(top - pose.base[0, 2])


def diameter_at_breast_height(tree: TreeModel, pose: RestPose | None = None) -> float:
    """Trunk diameter 1.3 m above the base, m; NaN for a tree shorter than that.

    Where the trunk has split, the thickest order-0 segment spanning 1.3 m counts.
    """
    pose = pose or rest_pose(tree)
    z = BREAST_HEIGHT + pose.base[0, 2]
    z0, z1 = pose.base[:, 2], pose.tip[:, 2]
    spans = (tree.segment_order == 0) & (np.minimum(z0, z1) <= z) & (np.maximum(z0, z1) >= z)
    if not spans.any():
        return float("nan")
    s = np.flatnonzero(spans)
    frac = np.where(z1[s] != z0[s], (z - z0[s]) / np.where(z1[s] != z0[s], z1[s] - z0[s], 1.0), 0.0)
    radius = tree.segment_radius_base[s] + frac * (
        tree.segment_radius_tip[s] - tree.segment_radius_base[s]
    )
    return float(2.0 * radius.max())


def total_leaf_area(tree: TreeModel) -> float:
    """One-sided leaf area of the whole tree, m^2."""
    return float(tree.segment_leaf_area.sum())


def _along(vectors: np.ndarray, d: np.ndarray) -> np.ndarray:
    """vectors . d for (n, 3) vectors and a (3,) direction, summed in one fixed order
    (a matrix product would go through the host's BLAS kernel)."""
    return vectors[:, 0] * d[0] + vectors[:, 1] * d[1] + vectors[:, 2] * d[2]


def frontal_area(
    tree: TreeModel, direction=(1.0, 0.0, 0.0), pose: RestPose | None = None
) -> dict[str, float]:
    """Area the tree shows to a flow along `direction`, m^2, as {'wood', 'leaves', 'total'}.

    Wood: each segment's silhouette 2 r_mean L |sin(theta)|, theta the angle between its
    axis and the flow. Leaves: each card's area times |n . d|. Overlaps are not removed,
    so this is the drag area of the parts, an upper bound on the silhouette.
    """
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    pose = pose or rest_pose(tree)
    cos = _along(pose.axis, d)
    sin = np.sqrt(np.clip(1.0 - cos * cos, 0.0, 1.0))
    r_mean = 0.5 * (tree.segment_radius_base + tree.segment_radius_tip)
    wood = float(np.sum(2.0 * r_mean * tree.segment_length * sin))
    leaves = 0.0
    if tree.leaf_count:
        leaf_world = quat.multiply(pose.rotation[tree.leaf_segment], tree.leaf_rotation)
        normal = quat.rotate(leaf_world, np.broadcast_to([0.0, 1.0, 0.0], (tree.leaf_count, 3)))
        area = np.pi / 4.0 * tree.leaf_size[:, 0] * tree.leaf_size[:, 1]
        leaves = float(np.sum(area * np.abs(_along(normal, d))))
    return {"wood": wood, "leaves": leaves, "total": wood + leaves}


def first_frequency_estimate(tree: TreeModel, pose: RestPose | None = None) -> float:
    """First sway frequency of the trunk as a uniform cantilever, Hz.

    f1 = (1.8751^2 / 2 pi) sqrt(E I / (rho A H^4)) = 0.1399 (D / H^2) sqrt(E / rho), with
    D the diameter at breast height (the trunk's base diameter for a short tree), H the
    height, E and rho of the trunk's first segment [VALIDATION.md, Trees]. An estimate:
    real trees taper and carry crowns, which lower it.
    """
    pose = pose or rest_pose(tree)
    h = height(tree, pose)
    d = diameter_at_breast_height(tree, pose)
    if not np.isfinite(d):
        d = 2.0 * tree.segment_radius_base[0]
    coefficient = 1.8751**2 / (2.0 * np.pi) / 4.0
    return float(
        coefficient * d / h**2 * np.sqrt(tree.segment_youngs_modulus[0] / tree.segment_density[0])
    )


def stems_per_order(tree: TreeModel) -> np.ndarray:
    """Number of distinct stems (branch ids) at each branch order, (max order + 1,) int."""
    orders = tree.segment_order
    counts = np.zeros(int(orders.max()) + 1, dtype=np.int64)
    for order in range(len(counts)):
        counts[order] = len(np.unique(tree.segment_branch[orders == order]))
    return counts


def trunk_segments(tree: TreeModel) -> np.ndarray:
    """The trunk from the root up, (k,) int: each step the thickest child of the trunk's
    order (0), while there is one."""
    root = int(np.flatnonzero(tree.segment_parent < 0)[0])
    return trunk_path(tree.segment_parent, tree.segment_order, tree.segment_radius_base, root)


def trunk_path(parent: np.ndarray, order: np.ndarray, radius: np.ndarray, root: int):
    """`trunk_segments` from the arrays of a tree or a stand (parent, order, base radius
    (m,), indices into them) starting at `root`: (k,) int."""
    children: dict[int, list[int]] = {}
    for i, p in enumerate(parent.tolist()):
        children.setdefault(p, []).append(i)
    path = [int(root)]
    while True:
        kids = [c for c in children.get(path[-1], []) if order[c] == 0]
        if not kids:
            return np.array(path)
        path.append(max(kids, key=lambda c: radius[c]))
