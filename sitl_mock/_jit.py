"""The mock's compiled path: one decorator that compiles a plain-Python kernel with numba when it
can, and leaves it as it is otherwise.

The kernels (:mod:`sitl_mock.dynamics`, :mod:`sitl_mock.rate_loop`,
:mod:`sitl_mock.flight_control`, :mod:`sitl_mock.estimator`) are written once, over floats and
tuples of floats, in the subset numba compiles; the pure path runs the very same functions in
CPython. numba is the optional extra ``fast``; ``VT_PURE=1`` in the environment keeps the pure
path even when numba is installed. ``fastmath`` stays off so that the compiled path agrees with the
pure one to rounding (tests/mock/test_compiled.py pins them to 1e-12). ``sitl_mock`` never imports
``vt_offboard``, so it has its own copy of this decorator.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable, Iterable
from typing import Any, TypeVar, cast

import numpy as np

F = TypeVar("F", bound=Callable[..., Any])


def _numba() -> Any:
    if os.environ.get("VT_PURE") == "1":
        return None
    try:  # the optional extra: imported by name, only when wanted
        return importlib.import_module("numba")
    except ImportError:  # the extra is not installed: the pure path
        return None


_NUMBA = _numba()
#: Whether the kernels are compiled (numba imported and VT_PURE not set).
COMPILED: bool = _NUMBA is not None


def kernel(fn: F) -> F:
    """``fn`` compiled (nopython, cached on disk, no fastmath), or ``fn`` itself on the pure path.
    The compiled function keeps the Python one as ``.py_func``."""
    if _NUMBA is None:
        return fn
    return cast(F, _NUMBA.njit(cache=True, fastmath=False)(fn))


def python_of(fn: Callable[..., Any]) -> Callable[..., Any]:
    """The plain-Python function behind a kernel (itself on the pure path)."""
    return cast(Callable[..., Any], getattr(fn, "py_func", fn))


def buffer(values: Iterable[float]) -> Any:
    """A mutable vector of floats a kernel reads and writes: a float64 numpy array on the
    compiled path (numba takes it without converting), a list on the pure path (CPython indexes
    a list far faster than a numpy array)."""
    if _NUMBA is None:
        return [float(v) for v in values]
    return np.array(list(values), dtype=np.float64)


def as_floats(buf: Any) -> list[float]:
    """A kernel buffer's values as Python floats."""
    return buf.tolist() if _NUMBA is not None else list(buf)
