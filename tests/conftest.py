"""Shared fixtures. Reference inputs live in ../shared/ref (never copied in).

`make test` runs the suite in two processes (pytest-xdist, one per core, each test
file in one of them). Each then gives numba one thread by default: two processes of
two threads each on two cores made every parallel region wait for a descheduled thread
(a twig's 10,000 steps took 320 s instead of 13 s). The tests of two threads ask for
them (`numba.set_num_threads`, tests/test_reproducible.py), as numba still has them.
"""

import os
from pathlib import Path

import pytest


def pytest_configure(config):
    if os.environ.get("PYTEST_XDIST_WORKER"):
        import numba

        numba.set_num_threads(1)
    if os.environ.get("TREEWIND_COMPILE_LOG"):
        _log_numba_compilations(Path(os.environ["TREEWIND_COMPILE_LOG"]))


def _log_numba_compilations(log_path: Path) -> None:
    """Append one JSON line per numba compilation (a cache miss) to `log_path`.

    A profiling aid for the suite's time (`TREEWIND_COMPILE_LOG=/tmp/c.jsonl make
    test`): each line names the process, the test running, the kernel, its argument
    types, whether it was compiled for another kernel (nested), and the seconds it
    took, so that kernels compiled by both processes, or once per signature, show.
    """
    import json
    import threading
    import time

    from numba.core import event

    depth = threading.local()

    class CompileLog(event.Listener):
        def on_start(self, ev):
            stack = getattr(depth, "stack", None)
            if stack is None:
                stack = depth.stack = []
            stack.append(time.perf_counter())

        def on_end(self, ev):
            started = depth.stack.pop()
            dispatcher = ev.data["dispatcher"]
            record = {
                "worker": os.environ.get("PYTEST_XDIST_WORKER", "main"),
                "test": os.environ.get("PYTEST_CURRENT_TEST", ""),
                "kernel": f"{dispatcher.py_func.__module__}.{dispatcher.py_func.__qualname__}",
                "args": str(ev.data["args"]),
                "nested": bool(depth.stack),
                "seconds": round(time.perf_counter() - started, 3),
            }
            with open(log_path, "a") as log:
                log.write(json.dumps(record) + "\n")

    event.register("numba:compile", CompileLog())


#: The order in which `make test` hands the test files to its two processes (pytest-xdist
#: with --dist loadfile --no-loadscope-reorder gives the next file to the first process
#: that is free). From a clean clone numba compiles ~400 s of kernels, and two processes
#: that meet the same kernel at once both compile it (93 s of them did). So the first
#: files split the two big families: the FLIP wind's (multigrid, transfers) in one
#: process, the branches' (articulated and independent steps, growth, buckling) in the
#: other; then the coupled runs, longest first, so that the last files are short ones.
#: Files not named follow in collection order.
FILE_ORDER = [
    # the FLIP wind's kernels (~100 s to compile), in the first process
    "test_flip.py",
    # the branches' and the trees' kernels (~100 s), in the second, while the first
    # compiles the wind's
    "test_articulated_step.py",
    "test_branch_dynamics.py",
    "test_tree_mechanics.py",
    "test_weberpenn.py",
    # the coupled runs (exchange, k-epsilon, LES), longest first
    "test_hostile_runs.py",
    "test_tree_cli_scene.py",
    "test_reproducible.py",
    "test_inflow.py",
    "test_turbulence.py",
    "test_sweep.py",
    "test_analyze.py",
    "test_exchange.py",
    "test_simulate.py",
    "test_config_fuzz.py",
    "test_gltf_anim.py",
    "test_golden_run.py",
]


def pytest_collection_modifyitems(session, config, items):
    """Sort the tests by `FILE_ORDER` of their files (stable: a file's own order
    stays)."""
    rank = {name: i for i, name in enumerate(FILE_ORDER)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


PROJECT_ROOT = Path(__file__).resolve().parents[1]
SHARED_REF = PROJECT_ROOT.parent / "shared" / "ref"


@pytest.fixture(scope="session")
def shared_ref() -> Path:
    """../shared/ref, or skip when this machine does not have it."""
    if not SHARED_REF.is_dir():
        pytest.skip(f"reference data not present at {SHARED_REF}")
    return SHARED_REF
