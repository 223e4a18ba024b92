"""Threads: what a parallel region costs, where a parallel loop starts to pay, each
kernel's serial cost per item (the table `treewind.kernels.threads` decides with), and
the FLIP step at 1 and 2 threads.

- Region overhead: an empty 2-block parallel region on 2 threads and on 1, and the
  same loop in plain njit; on an idle machine and with busy processes on the cores
  ("under load": the join then waits for a descheduled thread). Medians and means.
- Crossover: two kernels on 1 and on 2 threads over growing sizes (the PCG iteration's
  two regions, memory-bound, per cell; G2P + advection, compute-bound, per particle);
  the crossover is the first size at which 2 threads are faster, with the 1-thread
  time there.
- Per kernel: seconds per item on one thread and the 2-thread speed-up at the size of
  the 64 x 32 x 32 benchmark box (particles, cells) or the 18-tree stand (segments),
  beside SERIAL_SECONDS_PER_ITEM, the table `threads_for` decides with.
"""

import multiprocessing
import statistics
import sys
import time
from pathlib import Path

import numba
import numpy as np
from numba import njit, prange

HERE = Path(__file__).resolve().parent
ALL = numba.config.NUMBA_NUM_THREADS  #: numba's threads in this process ("2 threads")


def _median(fn, budget=0.4, at_least=5, prepare=None) -> float:
    """Median seconds of fn() over repeated calls for about `budget` seconds (prepare()
    runs untimed before each call)."""
    if prepare:
        prepare()
    fn()  # warm-up
    times = []
    end = time.perf_counter() + budget
    while len(times) < at_least or time.perf_counter() < end:
        if prepare:
            prepare()
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


@njit(cache=True, parallel=True)
def _empty_region(out):
    for b in prange(2):
        out[b] += 1.0


@njit(cache=True)
def _empty_serial(out):
    for b in range(2):
        out[b] += 1.0


def _busy(stop_at: float) -> None:
    while time.perf_counter() < stop_at:
        pass


def _stats(fn, budget=1.0) -> tuple[float, float, float]:
    """(median, mean, longest) seconds of fn() over about `budget` seconds."""
    fn()
    times = []
    end = time.perf_counter() + budget
    while time.perf_counter() < end:
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), statistics.fmean(times), max(times)


def region_overhead() -> dict:
    """Median and mean cost of an empty region, idle and with 1 or 2 busy processes."""
    out = np.zeros(2)
    result = {}
    for busy_count in (0, 1, 2):
        busy = [
            multiprocessing.Process(target=_busy, args=(time.perf_counter() + 30,))
            for _ in range(busy_count)
        ]
        for b in busy:
            b.start()
        time.sleep(0.2 if busy else 0.0)
        try:
            numba.set_num_threads(ALL)
            two = _stats(lambda: _empty_region(out))
            numba.set_num_threads(1)
            one = _stats(lambda: _empty_region(out))
            numba.set_num_threads(ALL)
            serial = _stats(lambda: _empty_serial(out))
        finally:
            for b in busy:
                b.terminate()
                b.join()
        label = "idle" if not busy_count else f"{busy_count} busy process{'es' * (busy_count > 1)}"
        result[label] = {"threads_2": two, "threads_1": one, "njit": serial}
    return result


def _box(shape, tke=False):
    from treewind.parameters import default_flip_parameters, default_tke_parameters
    from treewind.physics.flip import FlipWind
    from treewind.physics.wind import MeanWind, Profile

    # the log profile of the former defaults: z0 = 0.1 m, 10 m reference, no displacement
    profile = Profile.log(roughness_length=0.1, reference_height=10.0, displacement_height=0.0)
    wind = MeanWind([0.0], [5.0], profile, direction=0.0, gusts=None)
    params = default_flip_parameters(
        origin=(0.0, -shape[1] / 2, 0.0), size=shape, cell=1.0, seed=0,
        tke=default_tke_parameters() if tke else None,
    )  # fmt: skip
    return FlipWind(params, wind)


def _pcg_iteration(flip):
    """The two parallel regions of one PCG iteration on the box's grid."""
    from treewind.kernels.pressure import _new_direction, _step_solution

    rng = np.random.default_rng(0)
    z = rng.normal(size=flip.shape)
    d, q, s, r = (rng.normal(size=flip.shape) for _ in range(4))
    partial = np.empty(flip.shape[0])

    def call():
        _new_direction(z, 0.5, d, q, True, flip.y_periodic, partial)
        _step_solution(s, r, d, q, 1e-3, partial)

    return call


def _g2p(flip):
    from treewind.kernels.transfer import g2p_advect_sorted

    saved = (flip.u.copy(), flip.v.copy(), flip.w.copy())
    position, velocity = flip.position.copy(), flip.velocity.copy()
    cell_of = np.empty(len(position), dtype=np.int32)
    margin = 1e-6 * flip.h

    def call(n=None):
        n = len(position) if n is None else n
        g2p_advect_sorted(
            flip.u, flip.v, flip.w, *saved, position[:n], velocity[:n], flip.origin, flip.h,
            flip.y_periodic, 0.95, 0.05, flip.origin, flip._hi, margin, cell_of[:n],
        )  # fmt: skip

    return call


def _timed_pair(call) -> tuple[float, float]:
    """(1-thread, 2-thread) medians of call()."""
    numba.set_num_threads(1)
    one = _median(call)
    numba.set_num_threads(ALL)
    return one, _median(call)


def crossover() -> list[dict]:
    rows = []
    sizes = ((8, 4, 4), (16, 8, 8), (32, 16, 16), (48, 24, 24), (64, 32, 32), (96, 48, 48))
    points = []
    for shape in sizes:
        flip = _box(shape)
        serial, par = _timed_pair(_pcg_iteration(flip))
        points.append((int(np.prod(shape)), serial, par))
        del flip
    rows.append({"kernel": "PCG iteration (2 regions), cells", "points": points})
    flip = _box((64, 32, 32))
    call = _g2p(flip)
    points = []
    for n in (1_000, 4_000, 16_000, 64_000, 256_000, flip.particle_count):
        serial, par = _timed_pair(lambda n=n: call(n))
        points.append((n, serial, par))
    rows.append({"kernel": "G2P + advection, particles", "points": points})
    for row in rows:
        faster = [p for p in row["points"] if p[2] < p[1]]
        row["crossover_items"] = faster[0][0] if faster else None
        row["serial_s_at_crossover"] = faster[0][1] if faster else None
    return rows


def per_kernel() -> list[dict]:
    """Serial s/item and 2-thread speed-up of every threaded kernel at benchmark size."""
    from treewind.kernels import branches as kb
    from treewind.kernels import exchange as kx
    from treewind.kernels import noise as kn
    from treewind.kernels import pressure as kp
    from treewind.kernels import transfer as kt
    from treewind.kernels import turbulence as ku
    from treewind.kernels.drag import segment_drag
    from treewind.kernels.threads import SERIAL_SECONDS_PER_ITEM

    flip = _box((64, 32, 32), tke=True)
    n, cells = flip.particle_count, int(np.prod(flip.shape))
    out = np.empty(flip.shape)
    cell_pairs = np.empty(flip.shape + (2,))
    vel = np.empty((n, 3))
    q = np.empty(n)
    tke = flip.tke.copy()
    zero, strain = np.zeros(flip.shape), np.full(n, 0.01)
    wu, wv, ww = (np.empty_like(g) for g in (flip.u, flip.v, flip.w))
    u, v, w = flip.u.copy(), flip.v.copy(), flip.w.copy()
    order_all = np.arange(n, dtype=np.int32)
    rows_out = np.empty_like(flip.position)
    from treewind.kernels import multigrid as km

    hierarchy = flip.projection.hierarchy
    smooth_x, smooth_r = np.zeros(flip.shape), np.ones(flip.shape)
    small = _box((32, 16, 16))
    cell_start = np.zeros(int(np.prod(small.shape)) + 1, dtype=np.int64)
    order = np.empty(small.particle_count, dtype=np.int64)
    ku.particle_cells(small.position, small.origin, 1.0, *small.shape, cell_start, order)
    qs = np.empty(small.particle_count)
    wrap = small.shape[1] * 1.0
    kernels = {
        "divergence": (cells, lambda: kp.divergence(flip.u, flip.v, flip.w, out)),
        "pcg": (cells, _pcg_iteration(flip)),
        "subtract_gradient": (cells, lambda: kp.subtract_gradient(
            zero, u, v, w, True, True)),
        "p2g": (n, lambda: kt.particles_to_grid_sorted(
            flip.position, flip.velocity, flip.slab_start, flip.origin, 1.0, True,
            *flip._sums, flip.affine)),
        "max_abs": (n, lambda: kt.max_abs(flip.velocity, np.empty(2))),
        "gather_rows": (n, lambda: kt.gather_rows(flip.position, order_all, rows_out)),
        "multigrid": (cells, lambda: km._smooth_finest(
            0, smooth_x, smooth_r, hierarchy.diag[0], True)),
        "g2p": (n, _g2p(flip)),
        "sample_velocity": (n, lambda: kt.sample_velocity(
            flip.u, flip.v, flip.w, flip.position, flip.origin, 1.0, True, vel)),
        "cell_strain": (cells, lambda: ku.cell_strain(
            flip.u, flip.v, flip.w, 1, True, 1.0, 0.05, out)),
        "sample_cells": (n, lambda: ku.sample_cells(
            out, flip.position, flip.origin, 1.0, True, q)),
        "cell_mean_tke": (n, lambda: ku.cell_mean_tke_sorted(
            flip.position, flip.tke, flip.slab_start, flip.origin, 1.0, 1e-6, 1e-8,
            cell_pairs)),
        "k_eps": (n, lambda: ku.advance_k_eps(
            tke, strain, 0.05, 0.09, 1.44, 1.92, 1e-6, 1e-8, 1e-6)),
        "strain_particles": (small.particle_count, lambda: ku.strain_from_particles(
            small.position, small.velocity, cell_start, order, small.origin, 1.0,
            *small.shape, 1.0, wrap, qs)),
    }  # fmt: skip
    # the exchange's kernels at 100,000 drag points in the box (a stand's count)
    points = flip.origin + np.random.default_rng(1).random((100_000, 3)) * np.array(
        flip.shape, dtype=np.float64
    )
    values, sampled = np.ones((len(points), 3)), np.empty((len(points), 3))
    no_second = np.empty((0, 3))
    kernels["sample_points"] = (
        len(points),
        lambda: kx.sample_points(flip.u, flip.v, flip.w, points, flip.origin, 1.0, True, sampled),
    )
    kernels["spread_points"] = (len(points), lambda: kx.spread_points(
        points, values, flip.origin, 1.0, True, wu, wv, ww, no_second, wu, wv, ww))  # fmt: skip
    # the closure's kernels (issue 19) on the same box
    from treewind.kernels import closure as kc

    k_cells = np.full(flip.shape, 0.3)
    eps_cells = np.full(flip.shape, 0.01)
    field, diffusivity, change = k_cells.copy(), np.full(flip.shape, 0.5), np.empty(flip.shape)
    ratio = np.ones(flip.shape + (2,))
    rates, lengths = np.full(flip.shape, 0.1), np.full(flip.shape, np.inf)
    state = flip.tke.copy()
    kernels["closure_cells"] = (cells, lambda: kc.cell_diffusion(
        field, diffusivity, True, 1.0, 0.1, change))  # fmt: skip
    kernels["scale_particle_tke"] = (n, lambda: kc.scale_particle_tke(
        flip.position, state, flip.origin, 1.0, ratio, 1e-6, 1e-8))  # fmt: skip
    kernels["canopy_sources"] = (n, lambda: kc.canopy_tke_sources(
        flip.position, state, flip.origin, 1.0, rates, rates, 0.05, 0.78, 0.78))  # fmt: skip
    kernels["length_limit"] = (n, lambda: kc.limit_length_scale(
        flip.position, state, flip.origin, 1.0, 0.0, 0.05, np.inf, 0.09, 0.41,
        lengths))  # fmt: skip
    kernels["eddy_viscosity"] = (cells, lambda: kc.eddy_viscosity(
        k_cells, eps_cells, zero, 0.09, out))  # fmt: skip
    kernels.update(_segment_kernels(segment_drag, kn, kb))
    rows = []
    for name, (items, call) in kernels.items():
        serial, par = _timed_pair(call)
        rows.append({
            "kernel": name, "items": items, "serial_s_per_item": serial / items,
            "table_s_per_item": SERIAL_SECONDS_PER_ITEM[name], "speedup_2_threads": serial / par,
        })  # fmt: skip
    return rows


def _segment_kernels(segment_drag, kn, kb) -> dict:
    """The per-segment kernels on the 18-tree stand of bench_trees."""
    from bench_trees import STAND

    from treewind.config import parse_config
    from treewind.parameters import default_branch_parameters, default_noise_parameters
    from treewind.physics.branches import BranchDynamics, build_forest
    from treewind.physics.noise import NoiseSampler, build_noise_texture
    from treewind.scene import build_stand

    stand = build_stand(parse_config(STAND))
    result = {}
    rng = np.random.default_rng(0)
    for model in ("articulated", "independent"):
        forest = build_forest(stand, default_branch_parameters(model=model, min_joint_radius=0.002))
        dyn = BranchDynamics(forest, model)
        m = forest.segment_count
        force = rng.normal(scale=0.01, size=(m, 3))
        result[model] = (m, _branch_call(kb, model, forest, dyn, force, dyn.base.copy()))
    m = result["articulated"][0]
    wind, velocity = rng.normal(size=(m, 3)), rng.normal(size=(m, 3))
    axis = np.tile([0.0, 0.0, 1.0], (m, 1))
    ones, force, jacobian = np.full(m, 0.01), np.empty((m, 3)), np.empty((m, 3, 3))
    result["drag"] = (
        m,
        lambda: segment_drag(
            wind, velocity, axis, ones, ones, ones, 1.2, 0.3, 1.225, 0.5, -0.5, 5.0, force,
            jacobian,
        ),
    )  # fmt: skip
    sampler = NoiseSampler(build_noise_texture(default_noise_parameters(size=256)), m, 0)
    sample = np.empty((m, 3), dtype=np.float32)
    result["noise"] = (m, lambda: kn.sample_along_trajectories(
        sampler.texture, sampler.start, sampler.direction, 3.7, sample))  # fmt: skip
    return result


def _branch_call(kb, model, f, d, force, point):
    """One step of the branch kernel of `model` on forest f, state d, with the implicit
    drag of a uniform damping (as in a run)."""
    m = f.segment_count
    jacobian = np.zeros((m, 3, 3))
    jacobian[:, [0, 1, 2], [0, 1, 2]] = 1e-3  # N s/m
    applied = np.empty((m, 3))
    if model == "articulated":

        def call():
            kb.articulated_step(
                f.tree_first, np.ones(f.tree_count, dtype=np.int64), f.parent, f.rest_offset,
                f.rest_rotation, f.mass, f.com_local, f.inertia_local, f.stiffness,
                f.damping, d.joint_rotation, d.joint_velocity,
                d.joint_accel, force, point, jacobian, applied, d._torque, f.gravity,
                f.preload, f.rotational_arm2, 0.0, 1 / 96, d.base, d.rotation, d.base_load,
                *d._scratch,
            )  # fmt: skip
    else:

        def call():
            kb.independent_step(
                f.parent, f.rest_offset, f.rest_rotation, f.base_inertia, f.stiffness,
                f.damping, d.joint_rotation, d.joint_velocity, force, point, jacobian,
                applied, d._torque, 1 / 96, d.base, d.rotation,
            )  # fmt: skip

    return call


def run() -> list[dict]:
    from treewind.kernels.threads import PARALLEL_MIN_SECONDS

    if ALL < 2:
        print("bench_threads: NUMBA_NUM_THREADS < 2, nothing to compare")
        return []
    rows = []
    for label, o in region_overhead().items():
        (m2, a2, p2), (m1, a1, p1), (ms, _, _) = o["threads_2"], o["threads_1"], o["njit"]
        rows.append({
            "benchmark": f"parallel region, empty, {label}", "median_s": m2, "min_s": m2,
            "repeats": 0,
            "rate": f"2 threads median {m2 * 1e6:.1f} us (mean {a2 * 1e6:.1f}, max {p2 * 1e6:.0f});"
                    f" 1 thread {m1 * 1e6:.1f} us (mean {a1 * 1e6:.1f}, max {p1 * 1e6:.0f});"
                    f" njit {ms * 1e6:.2f} us",
        })  # fmt: skip
    for c in crossover():
        pts = "; ".join(f"{n:,}: {s * 1e6:.0f}/{p * 1e6:.0f} us" for n, s, p in c["points"])
        where = (f"2 threads win from {c['crossover_items']:,} items"
                 f" ({c['serial_s_at_crossover'] * 1e6:.0f} us on 1 thread)"
                 if c["crossover_items"] else "2 threads never win")  # fmt: skip
        rows.append({
            "benchmark": f"crossover, {c['kernel']}", "median_s": c["points"][-1][2],
            "min_s": c["points"][-1][2], "repeats": len(c["points"]),
            "rate": f"{where}; treewind threads from {PARALLEL_MIN_SECONDS * 1e3:g} ms of work;"
                    f" 1/2 threads: {pts}",
        })  # fmt: skip
    for k in per_kernel():
        rows.append({
            "benchmark": f"kernel {k['kernel']} ({k['items']:,} items)",
            "median_s": k["serial_s_per_item"] * k["items"],
            "min_s": k["serial_s_per_item"] * k["items"], "repeats": 0,
            "rate": f"1 thread {k['serial_s_per_item'] * 1e9:.1f} ns/item (table"
                    f" {k['table_s_per_item'] * 1e9:.1f}); 2 threads {k['speedup_2_threads']:.2f}x",
        })  # fmt: skip
    return rows


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    for row in run():
        print(f"{row['benchmark']}: {row['median_s'] * 1e3:.3f} ms; {row['rate']}")
