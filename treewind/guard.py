"""The runaway guard: a callback of the frame loop that stops a run on a NaN or on a
joint turned past the model's range, before the frame is written [the NaN checker of
Oceananigans, `nan_checker.jl`]."""

import numpy as np

from treewind.io.writers import Callback
from treewind.kernels.branches import first_runaway_joint

#: A joint turned further than this from rest (rad) is a runaway: near pi the spring's
#: rotation vector (log of the joint quaternion) wraps around and the model stops
#: meaning anything. Twigs bent 90 degrees in a strong wind are still allowed.
RUNAWAY_ANGLE = 0.9 * np.pi


class SimulationError(Exception):
    """The run stopped on a numerical failure; completed frames are kept."""


class RunawayGuard(Callback):
    """Every frame: raise SimulationError naming frame, stage and segment when a joint
    is not finite or has turned more than RUNAWAY_ANGLE from rest."""

    def write(self, sim, frame: int, loads) -> None:
        b = sim.branches
        seg = first_runaway_joint(
            np.ascontiguousarray(b.joint_rotation), np.ascontiguousarray(b.joint_velocity),
            RUNAWAY_ANGLE,
        )  # fmt: skip
        if seg < 0:
            return
        tree = int(np.searchsorted(sim.forest.tree_first, seg, side="right") - 1)
        q = b.joint_rotation[seg]
        finite = np.isfinite(q).all() and np.isfinite(b.joint_velocity[seg]).all()
        angle = 2.0 * np.arctan2(np.linalg.norm(q[1:]), abs(q[0])) if finite else 0.0
        what = (
            "is not a finite number"
            if not finite
            else (f"turned {np.degrees(angle):.0f} degrees from rest")
        )
        raise SimulationError(
            f"frame {frame}, stage 'branch dynamics': segment {seg} (tree {tree}) {what};"
            f" the run stopped, frames 1-{frame - 1} are kept. Stiffer wood"
            " (branches.material), stiffer twist (branches.twist_stiffness_ratio: 1),"
            " more damping, crown streamlining (branches.streamlining) or a lower wind"
            " speed will hold it."
        )
