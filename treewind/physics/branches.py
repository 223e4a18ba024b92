"""Branch dynamics launcher [DESIGN §4, stage 8 of §1]: from trees to the plain arrays
the kernels of `treewind.kernels.branches` advance.

`build_forest(stand, params)` joins every tree of a stand into one set of segment arrays
(roots joined to the ground at the trees' positions) with each segment's mass, centre
of mass, inertia, joint stiffness and damping; `BranchDynamics` holds them with the
time-varying joint state and advances it by `step(force, force_point, dt)`.

Joint stiffness (`branches.stiffness`):
- `leonardo` (the default until issue 32 is done): k_bend = E (pi r^4 / 4) / l_joint,
  r the joint radius of `structural_radius` (Leonardo's rule from the leaves down) and
  l_joint the mean of the two adjacent segment lengths (2 E I / l at the root)
  [VALIDATION.md, Trees];
- `drawn` (`joint_stiffness`): the drawn wood's compliance, int dz / (E I) from the
  middle of the parent segment to the joint's own middle, lateral branches clamped at
  their bases; the root plate's spring k_r in series at the root (`root_spring`).
k_twist = k_bend / 8 (G = E / 16, a typical ratio of wood's longitudinal shear modulus
to its Young's modulus), or `twist_stiffness_ratio` k_bend.
Damping (`branches.damping`): `first_mode`, stiffness-proportional, c = beta k with
beta = 2 zeta / omega_1 so that each tree's lowest mode (inverse iteration,
`first_mode_frequency`) has the ratio zeta and stiffer modes (twigs) more; or
`structural`, c_j = 2 zeta sqrt(k_j J_j) at every joint with J_j the inertia it carries
at its subtree's own fundamental (`carried_inertia`), the drag adding the aerodynamic
part.
Gravity (`branches.gravity`): each segment's weight at its centre of mass, and each
spring preloaded by its subtree's weight moment at rest, so the drawn shape is the
equilibrium; a subtree that would not stand under BUCKLING_MARGIN times its weight is
stiffened as a column until it does (`kernels.buckling`).
"""

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from treewind import quaternion as quat
from treewind.kernels import libm
from treewind.kernels.branches import (
    articulated_step,
    independent_step,
    point_velocities,
    posed_frames,
    scratch_arrays,
    segment_axes,
    tree_spin,
)
from treewind.kernels.buckling import guard_buckling
from treewind.kernels.kinematics import accumulate_from_root, accumulate_subtree
from treewind.kernels.subtree_modes import subtree_frequencies
from treewind.kernels.threads import threads_for
from treewind.state import BranchState, Stand, TreeModel
from treewind.trees.anchorage import DEFAULT_CLASS, REFERENCE_ANGLE, root_stiffness
from treewind.trees.measures import rest_pose, segment_mass, trunk_segments

#: Ratio of wood's longitudinal shear modulus to its Young's modulus (typical, ~1/16).
WOOD_SHEAR_RATIO = 1.0 / 16.0

BRANCH_MODELS = ("articulated", "independent")


@dataclass(frozen=True)
class BranchParameters:
    """Plain values of the branch model (from the config's `branches` section)."""

    model: str  #: 'articulated' | 'independent'
    damping_ratio: float  #: zeta: per joint (structural) or of each tree's first mode
    leaf_mass_per_area: float  #: kg/m^2 of one-sided leaf area
    independent_frequency: float  #: Hz, natural frequency of every joint (independent)
    min_joint_radius: float  #: m, joints are never thinner than this (stiffness)
    twist_stiffness_ratio: float | None  #: k_twist / k_bend; None: G = E/16 (1/8)
    #: 'structural': c_j = 2 zeta sqrt(k_j J_j) at every joint; 'first_mode': c = beta k
    #: with beta for zeta in each tree's first mode (the earlier rule)
    damping: str = "first_mode"
    #: 'drawn': the drawn wood's compliance lumped at the joints, branch bases clamped;
    #: 'leonardo': the earlier rule (Leonardo's radii, mean lengths)
    stiffness: str = "leonardo"
    gravity: float = 0.0  #: m/s^2 along -z; 0: weightless
    anchorage: str = "clamped"  #: 'spring' (the root plate) | 'clamped'
    anchorage_class: str = ""  #: ForestGALES class; '': each tree's own (else birch)
    rooting: str = "medium"  #: 'shallow' | 'medium' | 'deep'
    anchorage_angle: float = REFERENCE_ANGLE  #: degrees, theta_ref of k_r


class Segments(NamedTuple):
    """The segments as the wind and the drag see them at one instant, m of them."""

    mid: np.ndarray  #: (m, 3) m, mid-points (where drag acts and the wind is sampled)
    velocity: np.ndarray  #: (m, 3) m/s, of the mid-points
    axis: np.ndarray  #: (m, 3), unit directions base to tip
    base: np.ndarray  #: (m, 3) m, world bases
    rotation: np.ndarray  #: (m, 4), world orientations


@dataclass
class Forest:
    """All segments of a stand as one structure of arrays (parent-before-child).

    tree_first: (t + 1,) int64; segment range of tree j
    parent: (m,) int64, -1 at roots; rest_offset (m, 3) m; rest_rotation (m, 4)
    length, radius_base, radius_tip: (m,) m; leaf_area: (m,) m^2
    mass: (m,) kg (wood + leaves); com_local: (m, 3) m; inertia_local: (m, 3) kg m^2
    stiffness, damping: (m, 3) N m/rad, N m s/rad (axes x, y bending; z twist)
    base_inertia: (m, 3) kg m^2, each segment's own inertia about its base (independent)
    first_frequency: (t,) Hz, each tree's lowest natural frequency (inverse iteration)
    preload: (m, 3) N m, each spring's torque at rest (holds the rest pose's weight)
    gravity: (3,) m/s^2, the acceleration of gravity the articulated step applies
    rotational_arm2: (m,) m^2, the drag's spread about each force point (its turning
        is damped by the drag's damping times it; zeros: not)
    structural_damping: whether the joints are damped each by its own ratio
    """

    tree_first: np.ndarray
    parent: np.ndarray
    rest_offset: np.ndarray
    rest_rotation: np.ndarray
    length: np.ndarray
    radius_base: np.ndarray
    radius_tip: np.ndarray
    leaf_area: np.ndarray
    mass: np.ndarray
    com_local: np.ndarray
    inertia_local: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    base_inertia: np.ndarray
    first_frequency: np.ndarray
    preload: np.ndarray
    gravity: np.ndarray
    rotational_arm2: np.ndarray
    structural_damping: bool

    @property
    def segment_count(self) -> int:
        return int(self.parent.shape[0])

    @property
    def tree_count(self) -> int:
        return int(self.tree_first.shape[0] - 1)

    def tree_of_segment(self) -> np.ndarray:
        """(m,) int64, the tree each segment belongs to."""
        return np.repeat(np.arange(self.tree_count), np.diff(self.tree_first))


def _leaf_radius2(tree: TreeModel) -> np.ndarray:
    """(m,) m^2: the mean squared distance of each segment's leaves from its axis."""
    if not tree.leaf_count:
        return np.zeros(tree.segment_count)
    radial = tree.leaf_offset[:, 0] ** 2 + tree.leaf_offset[:, 1] ** 2
    total = np.bincount(tree.leaf_segment, radial, minlength=tree.segment_count)
    count = np.bincount(tree.leaf_segment, minlength=tree.segment_count)
    return np.where(count > 0, total / np.maximum(count, 1), 0.0)


def _segment_dynamics(tree: TreeModel, leaf_mass_per_area: float):
    """Mass (m,), COM (m, 3) and principal inertia about the COM (m, 3) of each segment.

    Wood: a frustum, its centroid at z = L (r0^2 + 2 r0 r1 + 3 r1^2) / (4 (r0^2 + r0 r1
    + r1^2)); its inertia that of a cylinder of the mean radius. Leaves: their mass spread
    evenly along the segment (COM at L/2, a thin rod's inertia) and around it at the
    leaves' mean squared distance from the axis rho^2 (from their centres), which adds
    m rho^2 about the axis and m rho^2 / 2 across it: without it a thin twig's twist
    would have almost no inertia.
    """
    L = tree.segment_length
    r0, r1 = tree.segment_radius_base, tree.segment_radius_tip
    wood = segment_mass(tree)
    leaves = tree.segment_leaf_area * leaf_mass_per_area
    mass = wood + leaves
    z_wood = L * (r0**2 + 2 * r0 * r1 + 3 * r1**2) / (4 * (r0**2 + r0 * r1 + r1**2))
    z = (wood * z_wood + leaves * 0.5 * L) / mass
    r = 0.5 * (r0 + r1)
    # parallel-axis shifts of the two parts to the common COM
    i_perp = (
        wood * (3 * r**2 + L**2) / 12
        + wood * (z_wood - z) ** 2
        + leaves * L**2 / 12
        + leaves * (0.5 * L - z) ** 2
    )
    rho2 = _leaf_radius2(tree)
    i_perp = i_perp + leaves * rho2 / 2
    i_axial = wood * r**2 / 2 + leaves * rho2
    com = np.zeros((tree.segment_count, 3))
    com[:, 2] = z
    inertia = np.column_stack([i_perp, i_perp, np.maximum(i_axial, 1e-12 * i_perp)])
    return mass, com, inertia


#: Gauss-Legendre nodes (on 0..1) and weights of the compliance integrals.
_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(4)
_GAUSS_X, _GAUSS_W = 0.5 * (_GAUSS_X + 1.0), 0.5 * _GAUSS_W


def _half_compliance(r_from, r_to, half_length, youngs, min_radius) -> np.ndarray:
    """int dz / (E pi r(z)^4 / 4) over half a segment, r linear from r_from to r_to,
    (m,) rad/(N m)."""
    total = np.zeros_like(r_from)
    for x, w in zip(_GAUSS_X, _GAUSS_W, strict=True):
        r = np.maximum(r_from + x * (r_to - r_from), min_radius)
        total += w / (youngs * np.pi * libm.power(r, 4.0) / 4.0)
    return total * half_length


def joint_stiffness(
    tree: TreeModel, min_radius: float = 0.0, twist_ratio: float | None = None
) -> np.ndarray:
    """(m, 3) N m/rad: bending about x, y and twist about z of each joint, from the drawn
    wood (`branches.stiffness: drawn`) [Euler-Bernoulli, lumped at the joints].

    Joint i stands for the wood from the middle of its parent segment to its own
    middle: 1/k_bend = int dz / (E I(z)) over that span, I = pi r^4 / 4 with the
    segments' linear taper (the drawn radii, twigs thickened to the pipe model's Huber
    value at build, `treewind.trees.pipe_model`; never below `min_radius`). For a
    uniform chain that is E I / l_joint with l_joint the mean of the adjacent lengths
    (VALIDATION.md, Trees). A clamped joint, at a root and at the first segment of a
    lateral branch (its base held in its parent's wood), has only its own lower half:
    2 E I / L for a uniform segment. Twist: G J = (E / 16)(pi r^4 / 2), i.e. k_bend / 8,
    or `twist_ratio` k_bend. The lumping converges with the segments' length (a
    tapered 8-link chain is within 8% of the beam, 16 links within 2%): Weber-Penn
    trunks are cut into 16 pieces for it (`weberpenn.generate(refine_trunk=True)`).
    """
    L = tree.segment_length
    parent = tree.segment_parent
    up = np.maximum(parent, 0)
    clamped = (parent < 0) | (tree.segment_branch != tree.segment_branch[up])
    r0, r1 = tree.segment_radius_base, tree.segment_radius_tip
    mid = 0.5 * (r0 + r1)
    e = tree.segment_youngs_modulus
    own = _half_compliance(r0, mid, 0.5 * L, e, min_radius)
    parents_half = _half_compliance(mid[up], r1[up], 0.5 * L[up], e[up], min_radius)
    k_bend = 1.0 / (own + np.where(clamped, 0.0, parents_half))
    ratio = 2.0 * WOOD_SHEAR_RATIO if twist_ratio is None else twist_ratio
    return np.column_stack([k_bend, k_bend, ratio * k_bend])


def structural_radius(tree: TreeModel, min_radius: float = 0.0) -> np.ndarray:
    """(m,) m: the radius a joint's wood carries its load with.

    The segment's base radius, but never below
    - Leonardo's rule, r^2 >= sum of the children's r^2 (the area of a branch is at least
      that of the branches it feeds; consistent with wind-induced stresses, Eloy 2011,
      Phys. Rev. Lett. 107:258101), applied leaves to root: parametric trees draw some
      branches thinner than the crown they carry;
    - `min_radius`: generated twigs taper to nothing, while a real twig's tip keeps a
      millimetre or two of wood that holds its leaves.
    """
    radius = np.maximum(tree.segment_radius_base, min_radius)
    children_area = np.zeros(tree.segment_count)
    parent = tree.segment_parent
    for i in range(tree.segment_count - 1, -1, -1):
        radius[i] = max(radius[i], np.sqrt(children_area[i]))
        if parent[i] >= 0:
            children_area[parent[i]] += radius[i] * radius[i]
    return radius


def leonardo_joint_stiffness(
    tree: TreeModel, min_radius: float = 0.0, twist_ratio: float | None = None
) -> np.ndarray:
    """(m, 3) N m/rad, the earlier rule (`branches.stiffness: leonardo`): k_bend =
    E (pi r^4 / 4) / l_joint with r of `structural_radius` and l_joint the mean of the two
    adjacent lengths everywhere (half the root's); k_twist = k_bend / 8 or the ratio."""
    L = tree.segment_length
    parent = tree.segment_parent
    parent_length = np.where(parent >= 0, L[np.maximum(parent, 0)], 0.0)
    l_joint = 0.5 * (L + parent_length)
    r = structural_radius(tree, min_radius)
    e = tree.segment_youngs_modulus
    k_bend = e * (np.pi * libm.power(r, 4.0) / 4) / l_joint
    if twist_ratio is None:
        k_twist = WOOD_SHEAR_RATIO * e * (np.pi * libm.power(r, 4.0) / 2) / l_joint
    else:
        k_twist = twist_ratio * k_bend
    return np.column_stack([k_bend, k_bend, k_twist])


def stem_mass(tree: TreeModel) -> float:
    """kg: the wood of the trunk (branch order 0), ForestGALES' stem weight."""
    return float(np.sum(segment_mass(tree)[tree.segment_order == 0]))


def with_root_spring(stiffness: np.ndarray, tree: TreeModel, root: float) -> np.ndarray:
    """The joints' stiffness (m, 3) with the root plate's spring `root` (N m/rad) in
    series with the root segment's clamp, about both bending axes; inf: clamped."""
    out = stiffness.copy()
    if np.isfinite(root):
        roots = tree.segment_parent < 0
        out[roots, :2] = 1.0 / (1.0 / stiffness[roots, :2] + 1.0 / root)
    return out


def rest_bodies(tree: TreeModel, com: np.ndarray, inertia: np.ndarray):
    """The segments as rigid bodies at rest, in the world: (pose, axes: list of three
    (m, 3) arrays, each segment's x, y, z axes; x: (m, 3) m, the centres of mass; own:
    (m, 3, 3) kg m^2, each segment's inertia tensor about its centre of mass) from com
    (m, 3) m and the principal inertia (m, 3) kg m^2 in the segment's frame."""
    pose = rest_pose(tree)
    m = tree.segment_count
    axes = [quat.rotate(pose.rotation, np.broadcast_to(e, (m, 3))) for e in np.eye(3)]
    x = pose.base + axes[0] * com[:, 0:1] + axes[1] * com[:, 1:2] + axes[2] * com[:, 2:3]
    own = np.zeros((m, 3, 3))
    for k in range(3):
        own += inertia[:, k, None, None] * axes[k][:, :, None] * axes[k][:, None, :]
    return pose, axes, x, own


class JointLoads(NamedTuple):
    """What each joint carries at rest, from its subtree (m joints; segment frames)."""

    weight_moment: np.ndarray  #: (m, 3) N m, the subtree's self-weight about the joint
    inertia: np.ndarray  #: (m, 3) kg m^2, the subtree's inertia about the joint's axes
    gravity_stiffness: np.ndarray  #: (m, 3) N m/rad, d^2 V/d theta^2 of its weight


def joint_loads(
    tree: TreeModel, mass: np.ndarray, com: np.ndarray, inertia: np.ndarray, gravity: float
) -> JointLoads:
    """The subtree of each joint at rest, about the joint's base, in the segment's axes
    (x, y bending, z along the segment).

    mass (m,) kg, com (m, 3) m (segment frame), inertia (m, 3) kg m^2 (principal, about
    the COM) of each segment; gravity: m/s^2 (its magnitude, acting along -z).
    With r_j = x_j - b_i the COMs of the subtree of joint i from its base:
    - weight moment M_i = sum_j r_j x (-m_j g z): what its spring must hold at rest;
    - inertia about each axis e: e.(sum_j I_j + tr(S) 1 - S).e, S = sum_j m_j r_j r_j^T;
    - the weight's stiffness about e, d^2 V/d theta^2 of V = g sum_j m_j z_j for a turn
      about e: g ((z.e)(R.e) - R_z) with R = sum_j m_j r_j (about a horizontal axis
      -g R_z: a crown above its joint pulls it over, a branch hanging below holds).
    """
    pose, axes, x, own = rest_bodies(tree, com, inertia)
    m = tree.segment_count
    parent = tree.segment_parent
    values = [mass] + [mass * x[:, c] for c in range(3)]
    values += [mass * x[:, c] * x[:, d] for c in range(3) for d in range(3)]
    values += [own[:, c, d] for c in range(3) for d in range(3)]
    sums = np.empty((len(values), m))
    for row, value in zip(sums, values, strict=True):
        accumulate_subtree(parent, np.ascontiguousarray(value), row)
    b = pose.base
    total, first = sums[0], sums[1:4].T  # sum m, sum m x
    second = sums[4:13].T.reshape(m, 3, 3)  # sum m x x^T
    own_sum = sums[13:22].T.reshape(m, 3, 3)  # sum of the segments' own tensors
    lever = first - total[:, None] * b  # R = sum m r
    spread = (
        second
        - b[:, :, None] * first[:, None, :]
        - first[:, :, None] * b[:, None, :]
        + total[:, None, None] * b[:, :, None] * b[:, None, :]
    )  # S = sum m r r^T
    about = np.trace(spread, axis1=1, axis2=2)[:, None, None] * np.eye(3) - spread + own_sum
    weight = np.zeros((m, 3))
    weight[:, 0], weight[:, 1] = -gravity * lever[:, 1], gravity * lever[:, 0]  # R x (-g z)
    inertia_axes = np.empty((m, 3))
    stiffness_axes = np.empty((m, 3))
    for k, e in enumerate(axes):
        inertia_axes[:, k] = np.sum(e * np.sum(about * e[:, None, :], axis=2), axis=1)
        along = np.sum(lever * e, axis=1)
        stiffness_axes[:, k] = gravity * (e[:, 2] * along - lever[:, 2])
    moment = quat.rotate(quat.conjugate(pose.rotation), weight)
    return JointLoads(moment, inertia_axes, stiffness_axes)


class _Deflection:
    """Static deflections of one tree's joints at rest (small angles, joint space): the
    shared pass of `first_mode_frequency` and `trunk_mode`."""

    def __init__(self, tree: TreeModel, com_z: np.ndarray, stiffness: np.ndarray):
        self.pose = pose = rest_pose(tree)
        m = tree.segment_count
        self.parent = tree.segment_parent
        axis = quat.rotate(pose.rotation, np.broadcast_to([0.0, 0.0, 1.0], (m, 3)))
        self.x = pose.base + axis * com_z[:, None]  # (m, 3) centres of mass
        self.to_local = pose.rotation * np.array([1.0, -1.0, -1.0, -1.0])
        self.stiffness = stiffness
        self._sum_moment = np.empty((m, 3))
        self._sum_force = np.empty((m, 3))
        self._absolute = np.empty((m, 3))
        self._absolute_cross_base = np.empty((m, 3))

    def __call__(self, load: np.ndarray):
        """Forces `load` (m, 3) N at the centres of mass: each joint turns by its
        subtree's moment over its own stiffness per axis, theta = R K^-1 R^T M_j, and
        each centre moves by the sum over its ancestors of theta_j x (x - b_j).
        Returns (theta (m, 3) rad, joint axes; deflection (m, 3) m; spin (m, 3) rad,
        each segment's absolute rotation in its own frame; moment (m, 3) N m, the load's
        moment about each joint in its axes, K theta)."""
        pose, parent = self.pose, self.parent
        moment_origin = np.cross(self.x, load)
        for c in range(3):
            accumulate_subtree(parent, np.ascontiguousarray(moment_origin[:, c]),
                               self._sum_moment[:, c])  # fmt: skip
            accumulate_subtree(parent, np.ascontiguousarray(load[:, c]), self._sum_force[:, c])
        moment = self._sum_moment - np.cross(pose.base, self._sum_force)  # about each joint
        moment = quat.rotate(self.to_local, moment)  # (m, 3) N m, joint axes
        local = moment / self.stiffness
        theta = quat.rotate(pose.rotation, local)
        accumulate_from_root(parent, theta, self._absolute)
        accumulate_from_root(parent, np.cross(theta, pose.base), self._absolute_cross_base)
        deflection = np.cross(self._absolute, self.x) - self._absolute_cross_base
        spin = quat.rotate(self.to_local, self._absolute)
        return local, deflection, spin, moment


def first_mode_frequency(
    tree: TreeModel,
    mass: np.ndarray,
    com_z: np.ndarray,
    inertia: np.ndarray,
    stiffness: np.ndarray,
    tolerance: float = 1e-3,
    max_iterations: int = 60,
) -> float:
    """Lowest natural frequency (Hz) of a tree's joint springs and segment masses, by
    inverse (Stodola) iteration with Rayleigh's quotient [Rayleigh 1877; Bathe 1996,
    "Finite Element Procedures", §11.2.1].

    mass, com_z: (m,) kg and m (COM along the segment axis); inertia: (m, 3) kg m^2
    principal, about the COM, segment frame; stiffness: (m, 3) N m/rad (bend x, bend y,
    twist z, segment frame).

    One iteration puts the inertial load of the last shape u on every COM, F_i = m_i u_i
    (`_Deflection`). Rayleigh's quotient omega^2 = sum F . u' / (sum m |u'|^2 + sum w' .
    I w') (w' the segments' absolute rotations) bounds omega_1^2 from above and falls
    towards it. The first pass (a uniform sideways load) is the classic
    static-deflection estimate; for a branched crown it can be 3x too high, because the
    lowest modes are single branches swaying, not the whole tree: the iteration is run
    until the quotient moves by less than `tolerance` (relative) between passes.
    """
    deflect = _Deflection(tree, com_z, stiffness)
    shape = np.zeros((tree.segment_count, 3))
    shape[:, 0] = 1.0  # first load: uniform sideways acceleration
    previous = np.inf
    for _ in range(max_iterations):
        load = mass[:, None] * shape
        _, deflection, spin, _ = deflect(load)
        kinetic = np.sum(mass * np.sum(deflection**2, axis=1)) + np.sum(inertia * spin**2)
        omega = np.sqrt(np.sum(load * deflection) / kinetic)
        shape = deflection / np.abs(deflection).max()
        if abs(previous - omega) <= tolerance * omega:
            break
        previous = omega
    return float(omega / (2 * np.pi))


#: load-dependent Ritz vectors of `trunk_mode`
TRUNK_RITZ_VECTORS = 10


class _WeightForm:
    """theta_a . K_g theta_b: the weight's Hessian at rest as a bilinear form on joint
    rotations (local axes, (m, 3)), in O(m) per pair.

    K_g[j, k] = Xi_j^T G_k Xi_k for j an ancestor of k, its transpose below the diagonal
    and sym(Xi_k^T G_k Xi_k) on it (`kernels.buckling`: Xi_k = [E_k; p_k x E_k] the
    joint's twists, G_k = [[-[g]x [X_k]x, M_k [g]x], [0, 0]] its subtree's weight). With
    w_k = Xi_k theta_k and V_k the sum of w over the path from the root to k,

        theta_a . K_g theta_b = sum_k (V_a - w_a)_k . G_k w_b,k + (V_b - w_b)_k . G_k w_a,k
                                + (w_a,k . G_k w_b,k + w_b,k . G_k w_a,k) / 2.
    """

    def __init__(self, tree: TreeModel, x: np.ndarray, mass: np.ndarray, gravity: float):
        pose = rest_pose(tree)
        m = tree.segment_count
        self.parent = tree.segment_parent
        self.axes = np.stack(
            [quat.rotate(pose.rotation, np.broadcast_to(e, (m, 3))) for e in np.eye(3)], axis=2
        )  # (m, 3, 3): columns the joint's axes
        self.base = pose.base
        total, first = np.empty(m), np.empty((m, 3))
        accumulate_subtree(self.parent, np.ascontiguousarray(mass), total)
        for c in range(3):
            accumulate_subtree(self.parent, np.ascontiguousarray(mass * x[:, c]), first[:, c])
        g = np.array([0.0, 0.0, -gravity])
        # A = -[g]x [X]x, B = M [g]x: y = A w_top + B w_bottom
        self.first, self.total, self.g = first, total, g
        self._path = np.empty((m, 3))

    def _twists(self, theta):
        top = np.einsum("mij,mj->mi", self.axes, theta)  # e = E theta
        bottom = np.cross(self.base, top)
        return top, bottom

    def _weight(self, top, bottom):
        """G_k w_k's top part (m, 3): -g x (X x e) + M g x bottom."""
        return -np.cross(self.g, np.cross(self.first, top)) + self.total[:, None] * np.cross(
            self.g, bottom
        )

    def prepare(self, theta):
        """(w_top, V_top - w_top, G w) of one joint-rotation vector."""
        top, bottom = self._twists(theta)
        accumulate_from_root(self.parent, np.ascontiguousarray(top), self._path)
        return top, self._path - top, self._weight(top, bottom)

    @staticmethod
    def pair(a, b) -> float:
        (wa, va, ya), (wb, vb, yb) = a, b
        return float(np.sum(va * yb) + np.sum(vb * ya) + 0.5 * (np.sum(wa * yb) + np.sum(wb * ya)))


def trunk_mode(
    tree: TreeModel,
    mass: np.ndarray,
    com_z: np.ndarray,
    inertia: np.ndarray,
    stiffness: np.ndarray,
    gravity: float = 0.0,
    diagonal_weight: np.ndarray | None = None,
    vectors: int = TRUNK_RITZ_VECTORS,
) -> tuple[float, float]:
    """(Hz, effective mass fraction) of the tree's trunk mode: of the Rayleigh-Ritz
    modes in the space of load-dependent Ritz vectors [Wilson, Yuan & Dickens 1982,
    Earthq. Eng. Struct. Dyn. 10:813] for a uniform sideways load, the one that carries
    the largest part of the trunk top's static deflection under that load: the mode a
    free release from a push rings in. Its effective mass along the load is (sum m
    u_x)^2 / (u.M u), over the tree's mass.

    The vectors are the static deflection under the uniform load and its Krylov
    sequence (each the deflection under the inertial load of the last), orthogonalised
    in the kinetic inner product (arguments as `first_mode_frequency`; stiffness: the
    springs, (m, 3) N m/rad). They are made with the springs plus `diagonal_weight`
    (m, 3), the weight's stiffness of each joint alone; the stiffness projected on them
    is the springs' and the weight's whole Hessian at `gravity` m/s^2 (`_WeightForm`: a
    weeping willow's hanging crown couples its joints). Each Ritz frequency bounds a
    true one from above. A crown's sway is spread over several modes near each other;
    the largest effective mass is no guide to it, because the last Ritz vector gathers
    the mass the subspace leaves out, at a high frequency.
    """
    diagonal = np.zeros_like(stiffness) if diagonal_weight is None else diagonal_weight
    deflect = _Deflection(tree, com_z, stiffness + diagonal)
    weight = _WeightForm(tree, deflect.x, mass, gravity) if gravity > 0.0 else None
    load = np.zeros((tree.segment_count, 3))
    load[:, 0] = mass
    basis = []  # (theta local, deflection, spin, the springs' moment) of each vector

    def kinetic(a, b):
        return np.sum(mass * np.sum(a[1] * b[1], axis=1)) + np.sum(inertia * a[2] * b[2])

    for _ in range(vectors):
        theta, deflection, spin, moment = deflect(load)
        # the springs' moment K theta as the load's less the weight's diagonal part:
        # finite where a joint is clamped (K inf, theta 0)
        v = [theta, deflection, spin, moment - diagonal * theta]
        before = np.sqrt(kinetic(v, v))
        for w in basis:  # Gram-Schmidt, twice for round-off
            for _ in range(2):
                c = kinetic(v, w)
                v = [vi - c * wi for vi, wi in zip(v, w, strict=True)]
        norm = np.sqrt(kinetic(v, v))
        if not norm > 1e-8 * before:  # the space is exhausted (a tree of a few joints)
            break
        v = [vi / norm for vi in v]
        basis.append(v)
        load = mass[:, None] * v[1]
    K = np.array([[np.sum(a[0] * b[3]) for b in basis] for a in basis])
    if weight is not None:
        prepared = [weight.prepare(b[0]) for b in basis]
        K += np.array([[weight.pair(a, b) for b in prepared] for a in prepared])
    M = np.array([[kinetic(a, b) for b in basis] for a in basis])  # ~1: orthonormal
    lower = np.linalg.cholesky(0.5 * (M + M.T))
    reduced = np.linalg.solve(lower, np.linalg.solve(lower, K).T)  # L^-1 K L^-T
    omega2, y = np.linalg.eigh(0.5 * (reduced + reduced.T))
    ritz = np.linalg.solve(lower.T, y)
    along = np.array([np.sum(mass * b[1][:, 0]) for b in basis])  # sum m u_x per vector
    effective = (ritz.T @ along) ** 2 / np.einsum("ak,ab,bk->k", ritz, M, ritz)
    # the static deflection (the first vector) in the Ritz modes, and each one's share
    # of the trunk top's part of it
    top = trunk_segments(tree)[-1]
    share = (ritz.T @ M[:, 0]) * (ritz.T @ np.array([b[1][top, 0] for b in basis]))
    k = int(np.argmax(np.abs(share)))
    return float(np.sqrt(max(omega2[k], 0.0)) / (2 * np.pi)), float(effective[k] / mass.sum())


def carried_inertia(
    tree: TreeModel,
    mass: np.ndarray,
    com: np.ndarray,
    inertia: np.ndarray,
    stiffness: np.ndarray,
    loads: JointLoads,
) -> np.ndarray:
    """(m, 3) kg m^2: the inertia each joint carries, for its structural damping.

    A joint works in the sway of its stem (the trunk, a branch from its base up): the
    stem's base carries a subtree that sways at its own fundamental omega_s, its joints
    free (`kernels.subtree_modes`: the whole tree's sway for the trunk, a twig's own for
    a twig), and every joint of the stem moves in that sway. Bending carries J =
    max(J_rigid, k_j / omega_s^2), so that c_j = 2 zeta sqrt(k_j J) = 2 zeta k_j /
    omega_s along the stem and its fundamental has the ratio zeta from its springs (its
    higher modes more, in proportion to their frequency). With each joint's rigid
    subtree J alone, the first mode of a uniform rod of 40 links got 0.23 zeta, the
    black tupelo's trunk mode 0.3 zeta: the trunk joints' rigid frequencies are 3-4x the
    sway's. Twist keeps its rigid J (its modes are its own).
    """
    pose, axes, x, own = rest_bodies(tree, com, inertia)
    omega = subtree_frequencies(
        tree.segment_parent.astype(np.int64), np.ascontiguousarray(np.stack(axes, axis=2)),
        pose.base, x, mass, own, np.ascontiguousarray(stiffness),
    )  # fmt: skip
    parent, stem = tree.segment_parent, tree.segment_branch
    stem_base = np.arange(tree.segment_count)
    for j in range(tree.segment_count):  # parents before children
        q = parent[j]
        if q >= 0 and stem[q] == stem[j]:
            stem_base[j] = stem_base[q]
    carried = loads.inertia.copy()
    sway = omega[stem_base]
    carried[:, :2] = np.maximum(carried[:, :2], stiffness[:, :2] / sway[:, None] ** 2)
    return carried


def root_spring(tree: TreeModel, params: BranchParameters) -> float:
    """N m/rad: the root plate's rotational stiffness k_r of `tree` (inf: clamped)."""
    if params.anchorage == "clamped":
        return np.inf
    species = params.anchorage_class or tree.anchorage_class or DEFAULT_CLASS
    return root_stiffness(stem_mass(tree), species, params.rooting, params.anchorage_angle)


#: omega h above which the articulated step damps a joint critically (structural
#: damping): a period of 2 pi steps
RESOLVED_STEP = 1.0

#: rad a segment may turn in one articulated step (its absolute angular speed times the
#: step), above which the step is split (`BranchDynamics.subcycles`)
SPIN_PER_STEP = 0.1
#: the most articulated steps one branch step is split into
MAX_SUBCYCLES = 16

#: The guarded tree stands under this many times its weight (`kernels.buckling`): its
#: rest pose's stiffness H >= (1 - 1/BUCKLING_MARGIN) K, it cannot buckle.
BUCKLING_MARGIN = 2.0


@dataclass(frozen=True)
class TreeMechanics:
    """One tree's joints as the dynamics use them (m joints, segment axes)."""

    mass: np.ndarray  #: (m,) kg
    com: np.ndarray  #: (m, 3) m
    inertia: np.ndarray  #: (m, 3) kg m^2
    stiffness: np.ndarray  #: (m, 3) N m/rad, the root plate's spring included
    damping: np.ndarray  #: (m, 3) N m s/rad
    preload: np.ndarray  #: (m, 3) N m, the springs' torque at rest (holds the weight)
    joint_inertia: np.ndarray  #: (m, 3) kg m^2, the subtree each joint carries
    rotational_arm2: np.ndarray  #: (m,) m^2, the drag's spread about each force point
    root_stiffness: float  #: N m/rad, k_r of the root plate (inf: clamped)
    stiffened: int  #: joints stiffened against buckling under the weight
    first_frequency: float  #: Hz, the lowest mode (inverse iteration)
    sway_frequency: float  #: Hz, the tree's sway (`trunk_mode`)
    sway_mass: float  #: the sway's effective mass over the tree's (`trunk_mode`)


def tree_mechanics(tree: TreeModel, params: BranchParameters) -> TreeMechanics:
    """Mass, stiffness, damping and the rest pose's preload of one tree's joints."""
    mass, com, inertia = _segment_dynamics(tree, params.leaf_mass_per_area)
    rule = joint_stiffness if params.stiffness == "drawn" else leonardo_joint_stiffness
    stiffness = rule(tree, params.min_joint_radius, params.twist_stiffness_ratio)
    k_r = root_spring(tree, params)
    stiffness = with_root_spring(stiffness, tree, k_r)
    loads = joint_loads(tree, mass, com, inertia, params.gravity)
    # --- the weight must not buckle the tree: each joint's spring >= BUCKLING_MARGIN x
    # the pull of its weight with its subtree free to fold (`kernels.buckling`) ---
    stiffened = np.zeros(tree.segment_count, dtype=bool)
    if params.gravity > 0.0:
        pose = rest_pose(tree)
        axes = np.stack(
            [
                quat.rotate(pose.rotation, np.broadcast_to(e, (tree.segment_count, 3)))
                for e in np.eye(3)
            ],
            axis=2,
        )
        x = pose.base + quat.rotate(pose.rotation, com)
        stiffness = np.ascontiguousarray(stiffness)
        stiffened, _ = guard_buckling(
            tree.segment_parent.astype(np.int64), np.ascontiguousarray(axes), pose.base,
            mass, x, np.array([0.0, 0.0, -params.gravity]), stiffness, BUCKLING_MARGIN,
        )  # fmt: skip
    # the lowest mode with the weight's stiffness (a hanging branch swings as a pendulum,
    # a crown above its joint softens it; diagonal, per joint): zero without gravity
    effective = stiffness + loads.gravity_stiffness
    f1 = first_mode_frequency(tree, mass, com[:, 2], inertia, effective)
    # the whole tree's sway: the mode of the largest effective mass (the lowest mode can
    # be one branch's)
    sway, sway_mass = trunk_mode(
        tree, mass, com[:, 2], inertia, stiffness, params.gravity, loads.gravity_stiffness
    )
    carried = loads.inertia
    if params.damping == "structural":
        carried = carried_inertia(tree, mass, com, inertia, stiffness, loads)
        damping = 2.0 * params.damping_ratio * np.sqrt(stiffness * carried)
    else:
        damping = stiffness * (2.0 * params.damping_ratio / (2.0 * np.pi * f1))
    # the drag spread over the leaves around and along each segment resists its turning
    # (structural damping: the joints' own damping is light, the leaves' is not)
    arm2 = np.zeros(tree.segment_count)
    if params.damping == "structural":
        arm2 = (2.0 / 3.0) * (_leaf_radius2(tree) + tree.segment_length**2 / 12.0)
    # the springs hold the rest pose's weight: the generated shape is the loaded one
    preload = -loads.weight_moment if params.gravity > 0.0 else np.zeros_like(stiffness)
    return TreeMechanics(
        mass,
        com,
        inertia,
        stiffness,
        damping,
        preload,
        carried,
        arm2,
        k_r,
        int(stiffened.sum()),
        f1,
        sway,
        sway_mass,
    )


def build_forest(stand: Stand, params: BranchParameters) -> Forest:
    """Join the trees of `stand` into one Forest with their dynamic properties."""
    parts = []
    first = [0]
    frequencies = []
    for tree, position, angle in zip(stand.trees, stand.position, stand.rotation, strict=True):
        mech = tree_mechanics(tree, params)
        mass, com, inertia = mech.mass, mech.com, mech.inertia
        stiffness, damping = mech.stiffness, mech.damping
        frequencies.append(mech.first_frequency)
        # the root's rest frame: the tree frame placed in the world
        turn = quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.array(angle))
        rest_rotation = tree.segment_rest_rotation.copy()
        rest_offset = tree.segment_rest_offset.copy()
        roots = tree.segment_parent < 0
        rest_rotation[roots] = quat.multiply(turn, rest_rotation[roots])
        rest_offset[roots] = quat.rotate(turn, rest_offset[roots]) + position
        parent = tree.segment_parent.astype(np.int64)
        parent = np.where(parent >= 0, parent + first[-1], -1)
        # the segment's own inertia about its base, for the independent model
        d = com[:, 2]
        base_inertia = inertia.copy()
        base_inertia[:, :2] += (mass * d * d)[:, None]
        if params.model == "independent":
            omega = 2.0 * np.pi * params.independent_frequency
            mature = tree.segment_youngs_modulus.max()
            stiffness = base_inertia * omega**2 * (tree.segment_youngs_modulus / mature)[:, None]
            damping = 2.0 * params.damping_ratio * np.sqrt(stiffness * base_inertia)
        parts.append(
            dict(
                parent=parent,
                rest_offset=rest_offset,
                rest_rotation=rest_rotation,
                length=tree.segment_length,
                radius_base=tree.segment_radius_base,
                radius_tip=tree.segment_radius_tip,
                leaf_area=tree.segment_leaf_area,
                mass=mass,
                com_local=com,
                inertia_local=inertia,
                stiffness=stiffness,
                damping=damping,
                base_inertia=base_inertia,
                preload=mech.preload if params.model == "articulated" else 0.0 * stiffness,
                rotational_arm2=mech.rotational_arm2
                if params.model == "articulated"
                else 0.0 * mech.rotational_arm2,
            )
        )
        first.append(first[-1] + tree.segment_count)
    joined = {
        key: np.ascontiguousarray(np.concatenate([p[key] for p in parts])) for key in parts[0]
    }
    gravity = np.array([0.0, 0.0, -params.gravity if params.model == "articulated" else 0.0])
    return Forest(
        tree_first=np.array(first, dtype=np.int64),
        first_frequency=np.array(frequencies),
        gravity=gravity,
        structural_damping=params.damping == "structural",
        **joined,
    )


class BranchDynamics:
    """The joints of every segment and the step that advances them.

    state: `BranchState` (joint_rotation (m, 4), joint_velocity and joint_accel (m, 3),
    what a checkpoint holds); base (m, 3) m and rotation (m, 4): the world pose it
    gives; base_load: (t, 6) per tree [moment about its base N m; force N] of the last
    step (articulated: the full joint reaction; independent: the sum of r x F of the
    loads, the thesis's model having no reaction).
    """

    def __init__(self, forest: Forest, model: str):
        if model not in BRANCH_MODELS:
            raise ValueError(f"unknown branch model {model!r}; one of {BRANCH_MODELS}")
        self.forest = forest
        self.model = model
        m = forest.segment_count
        self.state = BranchState.at_rest(m)
        self.base = np.zeros((m, 3))
        self.rotation = np.zeros((m, 4))
        self.base_load = np.zeros((forest.tree_count, 6))
        self._torque = np.zeros((m, 3))
        self._no_jacobian = np.zeros((m, 3, 3))
        self._scratch = scratch_arrays(m) if model == "articulated" else None
        self._spin = np.zeros((m, 3))
        self._spins = np.zeros(forest.tree_count)
        self.update_pose()

    @property
    def joint_rotation(self) -> np.ndarray:
        """(m, 4), the state's joint quaternions."""
        return self.state.joint_rotation

    @property
    def joint_velocity(self) -> np.ndarray:
        """(m, 3) rad/s, the state's joint rates."""
        return self.state.joint_velocity

    @property
    def joint_accel(self) -> np.ndarray:
        """(m, 3) rad/s^2, the state's last joint accelerations."""
        return self.state.joint_accel

    def update_pose(self) -> None:
        """Recompute base/rotation from the joint rotations (after loading a state)."""
        f = self.forest
        posed_frames(
            f.parent, f.rest_offset, f.rest_rotation, self.joint_rotation, self.base, self.rotation
        )

    def point_velocity(self, points: np.ndarray) -> np.ndarray:
        """(m, 3) m/s: world velocity of one point (m, 3) m on each segment, from the
        current joint rates (consistent with the state, unlike a finite difference)."""
        out = np.empty((self.forest.segment_count, 3))
        point_velocities(
            self.forest.parent,
            self.base,
            self.rotation,
            self.joint_velocity,
            np.ascontiguousarray(points, dtype=np.float64),
            out,
        )
        return out

    def segments(self) -> Segments:
        """The segments' mid-points, velocities, axes and pose now."""
        axis = self.axis()
        mid = self.base + 0.5 * axis * self.forest.length[:, None]
        return Segments(mid, self.point_velocity(mid), axis, self.base, self.rotation)

    def base_bending(self) -> np.ndarray:
        """(t,) N m: the bending moment at each tree's base in the last step (the
        horizontal part of the base moment)."""
        return np.hypot(self.base_load[:, 0], self.base_load[:, 1])

    def axis(self) -> np.ndarray:
        """(m, 3) unit direction of each segment in the world."""
        out = np.empty_like(self.base)
        segment_axes(self.rotation, out)
        return out

    def tip(self) -> np.ndarray:
        """(m, 3) m, world tip of each segment."""
        return self.base + self.axis() * self.forest.length[:, None]

    def tree_subcycles(self, dt: float) -> np.ndarray:
        """(t,) int64: the articulated steps each tree's next dt takes: enough that its
        fastest segment turns by at most `SPIN_PER_STEP` rad a step, at most
        `MAX_SUBCYCLES` (1 for a tree whose spin is not finite, and for the independent
        model). The velocity products (Coriolis, gyroscopic) are explicit: the weeping
        willow's whips, with its weight, in a 9 m/s wind ran away at 0.5 rad a step (at
        96 and 24 steps/s) and at 0.2 (at 24 steps/s), and held at 0.1
        (test_articulated_step). The trees' steps are their own, so each tree is split
        by its own spin, not the stand's fastest (issue 34: over the 18-tree stand's
        first second, 0.78x the segment-steps)."""
        f = self.forest
        if self.model != "articulated":
            return np.ones(f.tree_count, dtype=np.int64)
        # the trees are the parallel blocks, as in the step; a region a step for one
        # small tree cost more than the walk (a twig's 10,000 steps: 13 s -> 320 s with
        # the other core busy)
        with threads_for("tree_spin", f.segment_count if f.tree_count > 1 else 0):
            tree_spin(
                f.tree_first, f.parent, self.rotation, self.joint_velocity, self._spin, self._spins
            )
        spins = np.where(np.isfinite(self._spins), self._spins, 0.0)
        return np.clip(np.ceil(spins * dt / SPIN_PER_STEP), 1, MAX_SUBCYCLES).astype(np.int64)

    def subcycles(self, dt: float) -> int:
        """The most articulated steps any tree's next dt takes (`tree_subcycles`)."""
        cycles = self.tree_subcycles(dt)
        return int(cycles.max()) if len(cycles) else 1

    def step(
        self,
        force: np.ndarray,
        force_point: np.ndarray,
        dt: float,
        drag_jacobian: np.ndarray | None = None,
    ) -> np.ndarray:
        """Advance by dt seconds under world forces (m, 3) N applied at points (m, 3) m;
        returns the forces the step applied, (m, 3) N.

        drag_jacobian (m, 3, 3) N s/m, or None (explicit forces): the derivative of each
        force with respect to the air's velocity relative to its point, which makes the
        force implicit in the segment's own motion, F0 - C (v' - v) (the drag's
        linearisation, `SegmentDrag.linearised`). The step is then stable for any drag,
        and the substeps follow the branches' stiffness, not their drag. The returned
        forces are F0 - C (v' - v): what the branches took from the air over dt.
        """
        f = self.forest
        force = np.ascontiguousarray(force, dtype=np.float64)
        force_point = np.ascontiguousarray(force_point, dtype=np.float64)
        if drag_jacobian is None:
            drag_jacobian = self._no_jacobian
        drag_jacobian = np.ascontiguousarray(drag_jacobian, dtype=np.float64)
        applied = np.empty_like(force)
        if self.model == "articulated":
            # the trees are the parallel blocks: a single tree has nothing to share
            trees_work = f.segment_count if f.tree_count > 1 else 0
            cycles = self.tree_subcycles(dt)
            with threads_for("articulated", trees_work):
                articulated_step(
                    f.tree_first,
                    cycles,
                    f.parent,
                    f.rest_offset,
                    f.rest_rotation,
                    f.mass,
                    f.com_local,
                    f.inertia_local,
                    f.stiffness,
                    f.damping,
                    self.joint_rotation,
                    self.joint_velocity,
                    self.joint_accel,
                    force,
                    force_point,
                    drag_jacobian,
                    applied,
                    self._torque,
                    f.gravity,
                    f.preload,
                    f.rotational_arm2,
                    RESOLVED_STEP if f.structural_damping else 0.0,
                    float(dt),
                    self.base,
                    self.rotation,
                    self.base_load,
                    *self._scratch,
                )
        else:
            self._independent_base_load(force, force_point)
            with threads_for("independent", f.segment_count):
                independent_step(
                    f.parent,
                    f.rest_offset,
                    f.rest_rotation,
                    f.base_inertia,
                    f.stiffness,
                    f.damping,
                    self.joint_rotation,
                    self.joint_velocity,
                    force,
                    force_point,
                    drag_jacobian,
                    applied,
                    self._torque,
                    float(dt),
                    self.base,
                    self.rotation,
                )
        return applied

    def _independent_base_load(self, force, force_point) -> None:
        f = self.forest
        tree = f.tree_of_segment()
        roots = f.tree_first[:-1]
        arm = force_point - self.base[roots][tree]
        moment = np.cross(arm, force)
        self.base_load[:] = 0.0
        for c in range(3):
            self.base_load[:, c] = np.bincount(tree, moment[:, c], minlength=f.tree_count)
            self.base_load[:, 3 + c] = np.bincount(tree, force[:, c], minlength=f.tree_count)

    def load_state(self, state: BranchState) -> None:
        """Continue from `state` (a checkpoint's), its pose included."""
        self.state.joint_rotation[:] = state.joint_rotation
        self.state.joint_velocity[:] = state.joint_velocity
        self.state.joint_accel[:] = state.joint_accel
        self.update_pose()

    def kinetic_and_potential_energy(self) -> tuple[float, float]:
        """(kinetic, spring potential) energy in J. World angular velocities are composed
        from the joint rates root to leaves, each segment's COM velocity from its
        joint's; potential is 1/2 k theta^2 per joint axis."""
        f = self.forest
        m = f.segment_count
        R = self.rotation
        omega_world = np.zeros((m, 3))
        vel_base = np.zeros((m, 3))
        w_local = quat.rotate(R, self.joint_velocity)
        com_world = self.base + quat.rotate(R, f.com_local)
        for i in range(m):
            p = f.parent[i]
            if p >= 0:
                omega_world[i] = omega_world[p] + w_local[i]
                vel_base[i] = vel_base[p] + np.cross(omega_world[p], self.base[i] - self.base[p])
            else:
                omega_world[i] = w_local[i]
        v_com = vel_base + np.cross(omega_world, com_world - self.base)
        w_body = quat.rotate(quat.conjugate(R), omega_world)
        kinetic = 0.5 * np.sum(f.mass * np.sum(v_com**2, axis=1)) + 0.5 * np.sum(
            f.inertia_local * w_body**2
        )
        theta = 2.0 * libm.arctan2(
            np.linalg.norm(self.joint_rotation[:, 1:], axis=1), np.abs(self.joint_rotation[:, 0])
        )
        axis = self.joint_rotation[:, 1:] / np.maximum(
            np.linalg.norm(self.joint_rotation[:, 1:], axis=1, keepdims=True), 1e-300
        )
        rotvec = (
            axis
            * (
                theta
                * np.sign(np.where(self.joint_rotation[:, 0] == 0, 1, self.joint_rotation[:, 0]))
            )[:, None]
        )
        potential = 0.5 * np.sum(f.stiffness * rotvec**2)
        return float(kinetic), float(potential)
