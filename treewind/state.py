"""Dataclasses of arrays: the static description of the trees, and the time-varying
state of a run [STYLE §2: static model apart from state; warp.sim's Model and State].

Every array is a structure-of-arrays field over segments (or leaves, particles); the
shape, dtype and unit of each is given beside it. Segments are in parent-before-child
order.

The time-varying state (`BranchState`, `FlipState`, `ArborealState`, gathered in
`SimState`) is exactly what a checkpoint saves and a resumed run restores: everything
else of a run is rebuilt from its config, the same bits every time.
"""

from dataclasses import MISSING, dataclass, field, fields

import numpy as np


@dataclass(frozen=True, eq=False)
class TreeModel:
    """The static description of one tree (built once by `trees.builder.TreeBuilder`).

    Segment frames: each segment is a tapered rod along the +z axis of its own frame,
    from its base (local origin) to its tip (local z = length). Its frame is given
    relative to its parent's frame: world rotation R_i = R_parent * rest_rotation[i],
    world base b_i = b_parent + R_parent * rest_offset[i]. The root's parent frame is
    the tree frame: z up, origin at the base of the trunk.

    Leaf frames: a leaf card lies in its local x-z plane, +z from the leaf's base to its
    tip, +y its normal; given relative to its segment's frame.
    """

    name: str
    # --- segments, m of them ---
    segment_parent: np.ndarray  #: (m,) int32, parent index, -1 at the root
    segment_rest_offset: np.ndarray  #: (m, 3) float64, m, base in the parent's frame
    segment_rest_rotation: np.ndarray  #: (m, 4) float64, unit quaternion (w,x,y,z) to parent
    segment_length: np.ndarray  #: (m,) float64, m
    segment_radius_base: np.ndarray  #: (m,) float64, m
    segment_radius_tip: np.ndarray  #: (m,) float64, m
    segment_density: np.ndarray  #: (m,) float64, kg/m^3, wood
    segment_youngs_modulus: np.ndarray  #: (m,) float64, Pa, wood
    segment_leaf_area: np.ndarray  #: (m,) float64, m^2, one-sided area of attached leaves
    segment_leaf_count: np.ndarray  #: (m,) int32, leaves attached
    segment_branch: np.ndarray  #: (m,) int32, id of the stem the segment belongs to
    segment_order: np.ndarray  #: (m,) int32, branch order, trunk 0
    # --- leaves, l of them ---
    leaf_segment: np.ndarray  #: (l,) int32, segment holding the leaf
    leaf_offset: np.ndarray  #: (l, 3) float64, m, leaf centre in the segment's frame
    leaf_rotation: np.ndarray  #: (l, 4) float64, unit quaternion, leaf frame to segment frame
    leaf_size: np.ndarray  #: (l, 2) float64, m, (length, width) of the card
    # --- how the tree was made ---
    #: (m,) float64: segment_radius_base over the drawn radius, > 1 where the pipe model
    #: thickened a twig for its leaves (`trees.pipe_model`); None: not known
    segment_thickening: np.ndarray | None = None
    #: the root plate's species class for the anchorage (`trees.anchorage`); '': none
    anchorage_class: str = ""

    @property
    def segment_count(self) -> int:
        return int(self.segment_parent.shape[0])

    @property
    def leaf_count(self) -> int:
        return int(self.leaf_segment.shape[0])

    def arrays(self) -> dict[str, np.ndarray]:
        """Every array field by name (for caches and tests)."""
        return {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if isinstance(getattr(self, f.name), np.ndarray)
        }


@dataclass(frozen=True, eq=False)
class Stand:
    """Trees placed in the world.

    trees:    list of n TreeModel, each in its own tree frame (base at the origin)
    position: (n, 3) float64, m, world position of each tree's base
    rotation: (n,) float64, rad, rotation of each tree about the world z axis
    """

    trees: list
    position: np.ndarray
    rotation: np.ndarray

    @property
    def tree_count(self) -> int:
        return len(self.trees)

    @property
    def segment_count(self) -> int:
        return sum(t.segment_count for t in self.trees)


# --- the time-varying state of a run ---------------------------------------------------


@dataclass
class BranchState:
    """The joints of every segment [DESIGN §4; kernels/branches.py].

    joint_rotation: (m, 4) float64, unit quaternion, each joint's rotation from rest
    joint_velocity: (m, 3) float64, rad/s, relative to the parent, segment frame
    joint_accel:    (m, 3) float64, rad/s^2, the last step's (Newmark)
    """

    joint_rotation: np.ndarray
    joint_velocity: np.ndarray
    joint_accel: np.ndarray

    @classmethod
    def at_rest(cls, segment_count: int) -> "BranchState":
        m = segment_count
        return cls(np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (m, 1)), np.zeros((m, 3)),
                   np.zeros((m, 3)))  # fmt: skip


@dataclass
class FlipState:
    """The FLIP wind [physics/flip.py]: its particles, its grid and its random stream.

    position (n, 3) m, velocity (n, 3) m/s; affine (n, 3, 3) 1/s (APIC) or (0, 3, 3);
    tke (n, 2) [k m^2/s^2, eps m^2/s^3] or (0, 2) without the budget; u, v, w: the face
    velocities, m/s; pressure (nx, ny, nz): the last projection's s (its warm start);
    rng: (bytes,) uint8, the random generator's state as JSON; momentum_lost: (3,) kg
    m/s, the exchange's take from the air since the start (a checkpoint from before it
    was saved resumes it from zero)
    """

    position: np.ndarray
    velocity: np.ndarray
    affine: np.ndarray
    tke: np.ndarray
    u: np.ndarray
    v: np.ndarray
    w: np.ndarray
    pressure: np.ndarray
    rng: np.ndarray
    momentum_lost: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass
class ArborealState:
    """The tke each segment holds [Selino 2011, §3.1.2]: k (m,) m^2/s^2, eps (m,) m^2/s^3."""

    k: np.ndarray
    eps: np.ndarray


@dataclass
class NoiseState:
    """The coherent noise's drift [issues 19, 33]: drift (m, 3) m, the integral of the
    convection velocity since t = 0, the same for every segment (`CoherentNoiseSampler`,
    `Simulation.convection`)."""

    drift: np.ndarray


@dataclass
class FrameLoads:
    """What the branches carried over the last frame, for the outputs (recomputed every
    frame, not checkpointed).

    drag:             (m, 3) float64, N, the force on each segment in the last substep
    wind:             (m, 3) float64, m/s, the resolved wind at each segment in the last
                      wind step (before the synthesised turbulence)
    tke:              (m,) float64, m^2/s^2, the tke that drove each segment
    peak_base_moment: (t,) float64, N m, the largest bending moment at each tree's base
    """

    drag: np.ndarray
    wind: np.ndarray
    tke: np.ndarray
    peak_base_moment: np.ndarray


@dataclass
class SimState:
    """The time-varying state of a run: the branches, the wind (None: the prescribed
    wind has none), the arboreal tke (None without the k-epsilon budget) and the
    coherent noise's drift (None with independent sampling).
    `checkpoint()` and `from_checkpoint()` turn it into flat arrays and back."""

    branches: BranchState
    wind: FlipState | None = None
    arboreal: ArborealState | None = None
    noise: NoiseState | None = None

    _PARTS = {
        "branches": BranchState,
        "wind": FlipState,
        "arboreal": ArborealState,
        "noise": NoiseState,
    }

    def checkpoint(self) -> dict[str, np.ndarray]:
        """{'part.field': array} of every checkpointed part."""
        out = {}
        for name in self._PARTS:
            part = getattr(self, name)
            if part is not None:
                out.update({f"{name}.{f.name}": getattr(part, f.name) for f in fields(part)})
        return out

    @classmethod
    def parts_of(cls, arrays: dict[str, np.ndarray]) -> dict:
        """The parts (BranchState, ...) held in checkpoint arrays; a part is missing when
        none of its fields are there. KeyError names a field that a part lacks."""
        parts = {}
        for name, kind in cls._PARTS.items():
            names = [f.name for f in fields(kind)]
            if any(f"{name}.{n}" in arrays for n in names):
                required = [f.name for f in fields(kind) if f.default_factory is MISSING]
                given = {n: arrays[f"{name}.{n}"] for n in required}  # KeyError if lacking
                given.update({n: arrays[f"{name}.{n}"] for n in names if f"{name}.{n}" in arrays})
                parts[name] = kind(**given)
        return parts
