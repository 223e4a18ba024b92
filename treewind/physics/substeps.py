"""How many substeps a frame takes [DESIGN §1: "each frame is split into substeps by
the CFL number of the fluid and by the branch integrator's needs"].

- The branches: the drag is implicit in their motion and the joint springs are
  integrated by Newmark's average acceleration rule, both stable at any step, so the
  step is chosen for accuracy: at least `STEPS_PER_PERIOD` steps in the period of the
  stiffest tree's first mode (Newmark's period error is then below 1%: (omega h)^2 / 12
  at omega h = 2 pi / 20; Bathe 1996, §9.4.4).
- The FLIP wind moves its particles at most `cfl` cells a wind step. The wind steps
  every `every` branch substeps; the substeps between two wind steps share its sample,
  and the wind's step takes the mean of what they applied.
"""

from dataclasses import dataclass

import numpy as np

#: Branch substeps in the first mode's period, at least.
STEPS_PER_PERIOD = 20


@dataclass(frozen=True)
class SubstepPlan:
    substeps: int  #: branch substeps per frame
    wind_steps: int  #: FLIP steps per frame (0: a prescribed wind, read every substep)
    needed: int  #: substeps the branches and the wind ask for, before time.max_substeps

    @property
    def every(self) -> int:
        """Branch substeps per wind step (1 for a prescribed wind)."""
        return self.substeps // self.wind_steps if self.wind_steps else 1


def plan_substeps(
    frequency: float, fps: float, max_substeps: int, wind_cfl_dt: float | None
) -> SubstepPlan:
    """The substeps of a frame for trees whose stiffest first mode is `frequency` (Hz);
    wind_cfl_dt (s): the longest FLIP step the CFL number allows, or None for a
    prescribed wind."""
    needed = max(1, int(np.ceil(STEPS_PER_PERIOD * frequency / fps)))
    if wind_cfl_dt is None:
        return SubstepPlan(int(np.clip(needed, 1, max_substeps)), 0, needed)
    wind = int(np.clip(np.ceil(1.0 / (fps * wind_cfl_dt)), 1, max_substeps))
    ratio = int(np.ceil(needed / wind))
    needed = max(needed, wind)
    return SubstepPlan(wind * max(1, min(ratio, max_substeps // wind)), wind, needed)
