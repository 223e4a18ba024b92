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


PROJECT_ROOT = Path(__file__).resolve().parents[1]
SHARED_REF = PROJECT_ROOT.parent / "shared" / "ref"


@pytest.fixture(scope="session")
def shared_ref() -> Path:
    """../shared/ref, or skip when this machine does not have it."""
    if not SHARED_REF.is_dir():
        pytest.skip(f"reference data not present at {SHARED_REF}")
    return SHARED_REF
