"""The projection's multigrid-preconditioned CG (kernels/multigrid.py, issue 20).

The hierarchy must be the Galerkin product P^T A P of the wind box's matrix (so every level
is symmetric positive definite), the V-cycle a symmetric operator (CG needs it), and the
solve must reach the tolerance on any box shape in a number of iterations that does not
grow with the grid [McAdams, Sifakis & Teran 2010; Tatebe 1993], where MIC(0)-PCG's grows
with the box's length.
"""

import numpy as np
import pytest

from treewind.kernels.multigrid import Hierarchy, apply_level, mgpcg_solve, v_cycle
from treewind.kernels.pressure import apply_laplacian, mic0_factor, pcg_solve
from treewind.physics.pressure import COARSE_WEIGHT, MULTIGRID_SWEEPS


def _dense(apply, shape) -> np.ndarray:
    """The matrix of a linear operator on (nx, ny, nz) arrays, column by column."""
    m = int(np.prod(shape))
    out = np.empty((m, m))
    unit = np.zeros(shape)
    for c in range(m):
        unit.flat[c] = 1.0
        out[:, c] = apply(unit).ravel()
        unit.flat[c] = 0.0
    return out


def _prolongation(fine, coarse) -> np.ndarray:
    """P: piecewise constant over the 2 x 2 x 2 aggregates, (fine cells, coarse cells)."""
    P = np.zeros((int(np.prod(fine)), int(np.prod(coarse))))
    for f, (i, j, k) in enumerate(np.ndindex(*fine)):
        P[f, np.ravel_multi_index((i // 2, j // 2, k // 2), coarse)] = 1.0
    return P


def _laplacian(periodic):
    def apply(s):
        out = np.empty_like(s)
        apply_laplacian(s, True, periodic, out)
        return out

    return apply


@pytest.mark.parametrize(
    "shape, periodic", [((5, 4, 3), True), ((6, 3, 4), False), ((4, 1, 3), True)]
)
def test_levels_are_the_galerkin_product_of_the_box_matrix(shape, periodic):
    """Level 0 is the projection's matrix (`pressure.apply_laplacian`: open outflow,
    fixed inflow, ground and sky, periodic or slip sides), and each coarser level is
    P^T A P exactly (odd sizes, the periodic wrap of 3 and of 1 cells included)."""
    h = Hierarchy(shape, True, periodic)
    A = _dense(_laplacian(periodic), shape)
    for lev in range(h.levels):

        def level_op(s, lev=lev):
            out = np.empty_like(s)
            apply_level(s, h.diag[lev], h.ax[lev], h.ay[lev], h.az[lev], periodic, out)
            return out

        got = _dense(level_op, h.shapes[lev])
        np.testing.assert_allclose(got, A, atol=1e-12)
        assert np.all(np.linalg.eigvalsh(got) > 0)  # symmetric positive definite
        if lev + 1 < h.levels:
            P = _prolongation(h.shapes[lev], h.shapes[lev + 1])
            A = P.T @ A @ P


def test_the_v_cycle_is_a_symmetric_positive_definite_operator():
    """<M x, y> = <x, M y> and <M x, x> > 0: conjugate gradients need a symmetric
    preconditioner. Even sizes, so that the red-black colouring has no same-coloured
    neighbours across the periodic wrap (an odd ny breaks the symmetry at round-off
    level only along that wrap)."""
    shape = (8, 4, 6)
    h = Hierarchy(shape, True, True)

    def M(r):
        v_cycle(r, h.diag, h.ax, h.ay, h.az, h.x, h.r, h.bottom_inverse, True,
                MULTIGRID_SWEEPS, COARSE_WEIGHT)  # fmt: skip
        return h.x[0].copy()

    dense = _dense(M, shape)
    np.testing.assert_allclose(dense, dense.T, atol=1e-12)
    assert np.linalg.eigvalsh(0.5 * (dense + dense.T)).min() > 0


def _solve(shape, periodic, solver, rtol=1e-5):
    b = np.random.default_rng(0).standard_normal(shape)
    s = np.zeros(shape)
    if solver == "multigrid":
        h = Hierarchy(shape, True, periodic)
        it, res = mgpcg_solve(
            b, s, h.diag, h.ax, h.ay, h.az, h.x, h.r, h.bottom_inverse, True, periodic, rtol,
            1000, MULTIGRID_SWEEPS, COARSE_WEIGHT,
        )  # fmt: skip
    else:
        precon = np.zeros(shape)
        mic0_factor(*shape, True, periodic, 0.97, precon)
        it, res = pcg_solve(b, s, precon, True, periodic, rtol, 1000)
    As = np.empty(shape)
    apply_laplacian(s, True, periodic, As)
    return it, np.linalg.norm(As - b) / np.linalg.norm(b), s


@pytest.mark.parametrize(
    "shape, periodic", [((16, 8, 8), True), ((45, 9, 13), False), ((120, 4, 12), True)]
)
def test_the_solve_reaches_the_tolerance_in_few_iterations_at_any_shape(shape, periodic):
    """|A s - b| <= 1e-5 |b| for a random b, in at most 12 iterations on a cube-ish box,
    an all-odd one and a long thin one (the windbreak's shape, halved), where MIC(0)-PCG
    takes from 26 to 150. The bound: 10 iterations were measured on every box from
    16 x 8 x 8 to 240 x 8 x 24; 12 leaves room for the random right-hand side."""
    it, residual, s = _solve(shape, periodic, "multigrid")
    assert residual <= 1e-5
    assert it <= 12
    mic_it, _, s_mic = _solve(shape, periodic, "mic0")
    assert mic_it > it
    # the same solution to the tolerance: |s - s_mic| / |s| <= cond-bounded 1e-5 x
    # (lambda_max / lambda_min ~ 4 n^2); the measured difference is far below
    assert np.linalg.norm(s - s_mic) / np.linalg.norm(s) < 1e-2


def test_iterations_do_not_grow_with_the_grid():
    """Doubling the box in every direction (8x the cells) adds at most 2 iterations to
    1e-5 [Tatebe 1993: MGCG's iteration count is nearly grid-independent]."""
    coarse, _, _ = _solve((16, 8, 8), True, "multigrid")
    fine, _, _ = _solve((32, 16, 16), True, "multigrid")
    assert fine <= coarse + 2
