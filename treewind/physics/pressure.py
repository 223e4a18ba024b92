"""The pressure projection of the FLIP wind [DESIGN §1 stage 3; Bridson 2015, ch. 5]: the
grid made divergence-free by preconditioned conjugate gradients, warm-started from the
last step's pressure.

Two preconditioners, the same matrix and stopping rule (|r| <= rtol |b|):

- `multigrid` (the default): one V-cycle of a Galerkin aggregation hierarchy
  (`kernels/multigrid.py`; McAdams, Sifakis & Teran 2010). About 10 iterations to 1e-5
  on every box measured (32 x 16 x 16 to 240 x 8 x 24), each a few stencil sweeps, all
  parallel.
- `mic0`: the first release's modified incomplete Cholesky (`kernels/pressure.py`;
  Bridson 2015, §5.4): cheap iterations, but their number grows with the box's length
  (54 at 64 x 32 x 32, 157 at 240 x 8 x 24), and its triangular sweeps are serial.

Boundaries of the wind box: x = 0 fixed (inflow), x = L open (p = 0 outside), ground
and sky fixed (slip), the y sides periodic or fixed.
"""

import numpy as np

from treewind.kernels.multigrid import Hierarchy, mgpcg_solve
from treewind.kernels.pressure import divergence, mic0_factor, pcg_solve, subtract_gradient
from treewind.kernels.threads import threads_for

#: The projection's safety stop (both solvers converge in tens of iterations here).
MAX_ITERATIONS = 1000
#: Modification weight of the incomplete Cholesky factor [Bridson 2015, fig. 5.7].
MIC_TAU = 0.97
#: Red-black Gauss-Seidel sweeps before and after each coarse correction.
MULTIGRID_SWEEPS = 1
#: Scale of the coarse correction in the V-cycle. A piecewise-constant coarse space
#: under-corrects the smooth error (its Galerkin operator is too stiff by about 2 for
#: the Laplacian; Braess 1995, the over-correction of aggregation multigrid); 1.5 cut
#: the iterations to 1e-5 from 15 to 10 on the 64 x 32 x 32 box (1.8: the same 10).
#: Below 2 the V-cycle stays a positive definite operator, as CG needs.
COARSE_WEIGHT = 1.5

SOLVERS = ("multigrid", "mic0")


class Projection:
    """pressure (nx, ny, nz): the last solution s = dt p / (rho h), the warm start;
    last_iterations, last_residual: the last solve's CG iterations and |r| / |b|."""

    def __init__(self, shape: tuple, y_periodic: bool, rtol: float, solver: str = "multigrid"):
        if solver not in SOLVERS:
            raise ValueError(f"unknown pressure solver {solver!r}; one of {SOLVERS}")
        self.shape, self.y_periodic, self.rtol, self.solver = shape, y_periodic, rtol, solver
        self.pressure = np.zeros(shape)
        if solver == "mic0":
            self.precon = np.zeros(shape)
            mic0_factor(*shape, True, y_periodic, MIC_TAU, self.precon)
        else:
            self.hierarchy = Hierarchy(shape, True, y_periodic)
        self.last_iterations = 0
        self.last_residual = 0.0

    def divergence(self, u, v, w) -> np.ndarray:
        """(nx, ny, nz) m/s: the net outflow of every cell (divide by h for 1/s)."""
        out = np.empty(self.shape)
        with threads_for("divergence", out.size):
            divergence(u, v, w, out)
        return out

    def solve(self, b: np.ndarray) -> None:
        """pressure = A^-1 b to the tolerance, from the last pressure."""
        cells = self.pressure.size
        if self.solver == "mic0":
            with threads_for("pcg", cells):
                self.last_iterations, self.last_residual = pcg_solve(
                    b, self.pressure, self.precon, True, self.y_periodic, self.rtol,
                    MAX_ITERATIONS,
                )  # fmt: skip
            return
        h = self.hierarchy
        with threads_for("multigrid", cells):
            self.last_iterations, self.last_residual = mgpcg_solve(
                b, self.pressure, h.diag, h.ax, h.ay, h.az, h.x, h.r, h.bottom_inverse,
                True, self.y_periodic, self.rtol, MAX_ITERATIONS, MULTIGRID_SWEEPS,
                COARSE_WEIGHT,
            )  # fmt: skip

    def __call__(self, u, v, w) -> None:
        """Make the face velocities u, v, w (m/s) divergence-free, in place."""
        self.solve(-self.divergence(u, v, w))
        with threads_for("subtract_gradient", self.pressure.size):
            subtract_gradient(self.pressure, u, v, w, True, self.y_periodic)
