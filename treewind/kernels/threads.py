"""When a kernel's parallel loop gets more than one thread, and why its result never
depends on how many it gets.

Every parallel kernel is one `prange` loop (or two) over fixed blocks. The launchers in
`treewind.physics` run each call inside `threads_for(kernel, items)`, which gives numba
all its threads where the work pays for them and one thread elsewhere. (One thread runs
the very same compiled loop, at the serial speed of the parallel code: a separate
`range` copy of the loop compiled as plain `njit` was 1.6x slower (G2P), because numba
compiles a parallel loop's body knowing that its arrays do not alias.)

Why not always all threads. A numba parallel region costs a launch and a join: ~2 us
on an idle machine of our kind (2 cores, numba's omp layer), against ~0.8 us on one
thread. When the cores are busy with other work the join waits for a thread the OS has
descheduled, for up to a scheduler slice: an empty region's mean cost rises 5-20x and
single regions take up to 12 ms; in some measurements the median itself was 7.7 ms
(`benchmarks/bench_threads.py`, "parallel region ... busy"). A projection runs two
regions per PCG iteration, hundreds a step, so small grids paid seconds a frame for
nothing, and the test suite's time followed the machine's load. A loop therefore gets
threads only when its serial work is at least `PARALLEL_MIN_SECONDS`.

Why the same bits. A reduction whose partial sums follow the threads' schedule gives a
different round-off from run to run. Here every reduction is a sum of fixed blocks (the
slabs i of the grid, a fixed number of particle chunks), each summed serially, and the
blocks' results are added in block order; every other loop writes each item's result
on its own. So a run gives the same output at any thread count, run after run, and
killed and resumed.

The environment variable TREEWIND_THREADS sets the policy: `auto` (the default: the rule
above), `serial` (one thread always) or `parallel` (numba's threads for every kernel; the
tests use it to run small problems on two threads).
"""

import os
from contextlib import contextmanager

import numba

from treewind.errors import TreewindInputError, excerpt

#: Serial work of one parallel region, seconds, from which it gets all of numba's
#: threads. Measured on the 2-core machine kind (benchmarks/bench_threads.py): idle,
#: two threads win from ~20-130 us of work; with the cores busy, a region's join can
#: wait up to ~12 ms. From 2 ms of work a stall costs at most a few times the work, in a
#: few regions a step, while the large loops (10-100 ms a region) keep their speed-up.
PARALLEL_MIN_SECONDS = 2e-3

#: Serial cost of one item of each kernel's loop on one thread, seconds (medians on the
#: 2-core Xeon machine kind; `make bench` prints the measured figures beside these).
#: Items: cells for grid kernels ("pcg": one iteration's region, per cell), particles,
#: segments, drag points. The exchange's two (issue 18) were measured on a day the whole
#: table ran 2.5-4x slower and are scaled by sample_velocity's ratio that day
#: (287 and 201 ns against its 153). The closure's five (issue 19) likewise: measured
#: on sorted particles of the 64x32x32 box on a day sample_velocity took 180 ns, scaled
#: by 55/180. Issue 20's (the sorted layout's p2g and g2p, multigrid: one finest-level
#: half sweep, max_abs, gather_rows) likewise, on a day it took 147 ns (scaled by 55/147);
#: sort_cells (the reseeding's classification, counts and placement, per particle) is
#: estimated from the stage's time. Issue 20's second part: k_eps (the step rewritten with
#: the addition theorems) and cell_mean_tke (the sorted layout's slab kernel) on a day
#: sample_velocity took 242 ns (scaled by 55/242). tree_spin (issue 35: a rotation and a sum
#: per segment) is estimated at an eighth of sample_velocity's trilinear sample.
#: close_particle_tke (issue 34) fuses scale_particle_tke, canopy_sources and
#: length_limit: the sum of theirs. Issue 34 also corrected four entries that `make
#: bench` had measured at 3-9x the table (their kernels grew since: the log wall's strain,
#: the drag's Jacobian; the gather of a (n, 3) row): gather_rows, cell_strain,
#: cell_mean_tke and drag, from the bench of 2026-12-24 (sample_velocity 45.5 ns:
#: scaled by 55/45.5). The gathers of a reseeding then run on both threads.
SERIAL_SECONDS_PER_ITEM = {
    "divergence": 0.6e-9,
    "pcg": 3.4e-9,
    "multigrid": 2.4e-9,
    "subtract_gradient": 0.8e-9,
    "p2g": 38e-9,
    "g2p": 86e-9,
    "sample_velocity": 55e-9,
    "max_abs": 2.1e-9,
    "gather_rows": 6.9e-9,
    "sort_cells": 10e-9,
    "sample_points": 100e-9,
    "spread_points": 72e-9,
    "cell_strain": 39e-9,
    "sample_cells": 19e-9,
    "cell_mean_tke": 30e-9,
    "strain_particles": 6.8e-6,
    "k_eps": 34e-9,
    "drag": 50e-9,
    "noise": 38e-9,
    "articulated": 780e-9,
    "tree_spin": 10e-9,
    "independent": 950e-9,
    "closure_cells": 5.4e-9,
    "eddy_viscosity": 1.0e-9,
    "scale_particle_tke": 3.7e-9,
    "canopy_sources": 5.6e-9,
    "length_limit": 4.7e-9,
    "close_particle_tke": 14e-9,
}

POLICIES = ("auto", "serial", "parallel")
_forced: list[str] = []


def policy() -> str:
    """The threading policy in force: a `forced` block's, else TREEWIND_THREADS's."""
    if _forced:
        return _forced[-1]
    value = os.environ.get("TREEWIND_THREADS", "auto").strip().lower() or "auto"
    if value not in POLICIES:
        raise TreewindInputError(
            f"the environment variable TREEWIND_THREADS={excerpt(value)} is not a threading"
            f" policy: use one of {', '.join(POLICIES)} (auto, the default, gives a kernel"
            " numba's threads only where its work pays for them)."
        )
    return value


@contextmanager
def forced(name: str):
    """Run a block under another policy ('auto', 'serial' or 'parallel')."""
    if name not in POLICIES:
        raise ValueError(f"unknown threading policy {name!r}; one of {POLICIES}")
    _forced.append(name)
    try:
        yield
    finally:
        _forced.pop()


def worth_threads(kernel: str, items: int) -> bool:
    """True when `items` of `kernel` are serial work enough for threads to pay
    (`PARALLEL_MIN_SECONDS`)."""
    return items * SERIAL_SECONDS_PER_ITEM[kernel] >= PARALLEL_MIN_SECONDS


@contextmanager
def threads_for(kernel: str, items: int):
    """The kernel calls inside run on numba's threads if `items` of `kernel` are worth
    it under the policy, else on one thread. Changes the speed, never the result."""
    mode = policy()
    one = mode == "serial" or (mode == "auto" and not worth_threads(kernel, items))
    previous = numba.get_num_threads()
    if not one or previous == 1:
        yield
        return
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(previous)
