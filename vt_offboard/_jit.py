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


def jitable(fn: F) -> F:
    """``fn`` itself, a plain-Python helper of a kernel, also callable from compiled code
    (numba's ``register_jitable``, inlined there) when :data:`ENABLED`.

    Unlike :func:`jit` it stays a plain function when called from Python: no dispatcher, so
    it costs what Python costs and takes floats or numpy arrays alike. The law's one formula
    per term is written this way (:mod:`vt_offboard.control.law_core`).
    """
    if _NUMBA is None:
        return fn
    from numba.extending import register_jitable  # noqa: PLC0415 (numba is loaded)

    registered: F = register_jitable(inline="always", error_model="numpy")(fn)
    return registered


def jitable_as(fn: F, compiled: Callable[..., Any]) -> F:
    """``fn`` itself, whose compiled callers run ``compiled`` instead (the same arguments;
    numba's ``overload``, inlined), when :data:`ENABLED`: for a helper whose Python form must
    tell a float from an array, which compiled code (floats only) need not."""
    if _NUMBA is None:
        return fn
    from numba.extending import overload  # noqa: PLC0415 (numba is loaded)

    def typer(*_types: Any) -> Callable[..., Any]:  # numba passes the argument types
        return compiled

    overload(fn, inline="always", strict=False)(typer)
    return fn


__all__ = ["ENABLED", "jit", "jit_inline", "jitable", "jitable_as"]
