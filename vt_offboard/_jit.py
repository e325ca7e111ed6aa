"""The compiled path: one decorator that compiles a plain-Python kernel with numba, or not.

A kernel is written once, as plain Python over floats (and numpy arrays) in numba's subset.
:func:`jit` compiles it with ``numba.njit(cache=True)`` when numba imports and the environment
variable ``VT_PURE`` is not ``1``; otherwise it returns the function unchanged, so the pure
path always runs (slowly, for a per-element loop). ``fastmath`` stays off: the compiled code
rounds as the pure code does (IEEE, no reassociation), so the two agree to rounding.

:data:`ENABLED` tells a caller whether kernels are compiled (a caller with a faster pure path
of its own, such as the campaign's numpy closed loop, uses that one when they are not).

numba's on-disk cache (``__pycache__/*.nbi``, ``*.nbc`` beside the source) is keyed by the
source file of the decorated function only: a kernel that calls a kernel of *another* module
is not recompiled when only that other module changes. Touch the caller's file (or delete
its cache files) after editing a callee; the campaign's equivalence tests catch a stale one.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])


def _numba() -> Any:
    if os.environ.get("VT_PURE") == "1":
        return None
    try:
        import numba  # noqa: PLC0415 (optional: the extra ``fast``)
    except ImportError:
        return None
    return numba


_NUMBA = _numba()
#: True when :func:`jit` compiles (numba imported and ``VT_PURE`` unset).
ENABLED: bool = _NUMBA is not None


def jit(fn: F) -> F:
    """``numba.njit(cache=True)`` of ``fn`` (no fastmath) when :data:`ENABLED`, else ``fn``.

    The compiled function keeps the plain one as ``.py_func``.
    """
    if _NUMBA is None:
        return fn
    compiled: F = _NUMBA.njit(cache=True, fastmath=False, error_model="numpy")(fn)
    return compiled


def jit_inline(fn: F) -> F:
    """:func:`jit` with numba's ``inline="always"``: a compiled caller gets the body itself
    (no call, and the outputs it does not use are never computed), for a small kernel
    called from compiled loops, such as the law's. Called from Python it is :func:`jit`'s.
    """
    if _NUMBA is None:
        return fn
    compiled: F = _NUMBA.njit(cache=True, fastmath=False, error_model="numpy", inline="always")(fn)
    return compiled


__all__ = ["ENABLED", "jit", "jit_inline"]
