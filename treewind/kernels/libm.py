"""Elementwise math through the C library, the same bits on every x86-64 host.

numpy picks its float64 transcendental loops by the CPU it runs on: on a host with
AVX-512 (numpy's X86_V4 target) `power`, `arctan2`, `sin`, `cos`, `log`, `exp`, ... run
Intel SVML-derived SIMD kernels, on an AVX2 host some run numpy's own AVX2 kernels and
the rest the C library's scalar functions (`numpy.lib.introspect.opt_func_info` lists
which). The kernels agree to an ulp or two, not bit for bit, so a tree grown from the
same seed had radii and leaf frames differing in their last bits between an Intel and an
AMD host (issue 31), and every load computed from them after.

These ufuncs do the same through numba, whose `math` functions compile to calls of the C
library's scalar `pow`, `atan2`, `sin`, ... whatever the CPU: on one C library (glibc's
libm, which picks the same variant on every host with FMA, as every host of this machine
kind has) they give the same bits everywhere, and they are the bits numpy's scalar
fallback gives. Use them outside the numba kernels wherever a result reaches an output;
the kernels themselves call `math`/`np` functions that numba already compiles this way.

Each is a numpy ufunc (broadcasting, `out=`, scalars), float32 in float32 out and
anything else as float64, like numpy's.
"""

import math

from numba import vectorize

_UNARY = ["float32(float32)", "float64(float64)"]
_BINARY = ["float32(float32, float32)", "float64(float64, float64)"]


def _sin(x):
    """sin x (rad)."""
    return math.sin(x)


def _cos(x):
    """cos x (rad)."""
    return math.cos(x)


def _log(x):
    """The natural logarithm of x."""
    return math.log(x)


def _power(x, y):
    """x ** y (the C library's pow; numpy's `**` takes SIMD `power` for exponents other
    than -1, 0, 0.5, 1 and 2)."""
    return math.pow(x, y)


def _arctan2(y, x):
    """The angle of (x, y) in (-pi, pi], rad."""
    return math.atan2(y, x)


#: name -> (signatures, scalar function) of each ufunc
_UFUNCS = {
    "sin": (_UNARY, _sin),
    "cos": (_UNARY, _cos),
    "log": (_UNARY, _log),
    "power": (_BINARY, _power),
    "arctan2": (_BINARY, _arctan2),
}

__all__ = list(_UFUNCS)


def __getattr__(name: str):
    """Each ufunc is made on first use (PEP 562): `vectorize` loads its compiled
    signatures when called, and the five took 1.8 s of every process's import of
    treewind (a `treewind --help` waited for them) whether it used them or not."""
    if name not in _UFUNCS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    signatures, scalar = _UFUNCS[name]
    ufunc = vectorize(signatures, cache=True)(scalar)
    ufunc.__doc__ = scalar.__doc__
    globals()[name] = ufunc  # later lookups find it without this function
    return ufunc
