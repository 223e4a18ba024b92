"""Aerodynamic drag on the branch segments [DESIGN §1 stage 8; kernels/drag.py].

F = 1/2 rho C_d A |U - v| (U - v) on every segment: the wood as a cylinder in cross
flow (silhouette 2 r L, only the velocity normal to the segment drags), the leaves on
their projected area (with, optionally, Vogel's streamlining of the crown above a
reference speed). `SegmentDrag.linearised` gives the drag and its derivative, which the
branch solve (implicit drag) and the air's side of the exchange (`physics.exchange`)
both use: one drag law on both sides.
"""

from dataclasses import dataclass

import numpy as np

from treewind.kernels.drag import segment_drag
from treewind.kernels.threads import threads_for
from treewind.units import AIR_DENSITY

#: Fraction of a leaf's area facing the flow: the mean |cos| of randomly oriented cards.
LEAF_PROJECTION = 0.5


@dataclass(frozen=True)
class DragParameters:
    """Plain values of the drag (from the config's `branches` section)."""

    cd_wood: float  #: C_d of wood, a cylinder in cross flow
    cd_leaf: float  #: C_d of leaves per unit projected area
    vogel_exponent: float  #: b in [-1, 0]; 0: no streamlining
    reference_speed: float  #: m/s, below which leaves keep their area


class SegmentDrag:
    """The drag on every segment of a forest."""

    def __init__(self, forest, params: DragParameters):
        self.forest = forest
        self.params = params
        self.radius = 0.5 * (forest.radius_base + forest.radius_tip)  #: (m,) m, mean radius

    def linearised(self, wind: np.ndarray, segments) -> tuple[np.ndarray, np.ndarray]:
        """The drag of wind (m, 3) m/s on the segments, (m, 3) N, and its derivative
        with respect to the relative velocity wind - segment velocity, (m, 3, 3) N s/m:
        the implicit drag's damping matrix (`kernels.drag.segment_drag`)."""
        f, p = self.forest, self.params
        out = np.empty((f.segment_count, 3))
        jacobian = np.empty((f.segment_count, 3, 3))
        with threads_for("drag", f.segment_count):
            segment_drag(
                wind,
                segments.velocity,
                segments.axis,
                f.length,
                self.radius,
                f.leaf_area,
                p.cd_wood,
                p.cd_leaf,
                AIR_DENSITY,
                LEAF_PROJECTION,
                p.vogel_exponent,
                p.reference_speed,
                out,
                jacobian,
            )
        return out, jacobian
