"""The compiled path: one decorator that compiles a plain-Python kernel with numba, or not.

A kernel is written once, as plain Python over floats (and numpy arrays) in numba's subset.
:func:`jit` compiles it with ``numba.njit(cache=True)`` when numba imports and the environment
variable ``VT_PURE`` is not ``1``; otherwise it returns the function unchanged, so the pure
path always runs (slowly, for a per-element loop). ``fastmath`` stays off: the compiled code
rounds as the pure code does (IEEE, no reassociation), so the two agree to rounding.

:data:`ENABLED` tells a caller whether kernels are compiled (a caller with a faster pure path
of its own, such as the campaign's numpy closed loop, uses that one when they are not).

numba's on-disk cache is keyed by the source file of the decorated function only: a kernel
that inlines a kernel of *another* module (the campaign's loop inlines the law, the model and
the noise) would not be recompiled when only that other module changes, and would run the old
law. So the cache lives in a directory of its own per version of the whole package
(:func:`cache_dir`: a hash of every ``.py`` file of the kernel's top-level package), under
``NUMBA_CACHE_DIR`` when set, else ``$XDG_CACHE_HOME/vt-offboard/numba`` (``~/.cache``); the
four newest versions are kept.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import shutil
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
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


#: how many versions of a package's compiled kernels are kept on disk
KEEP_VERSIONS = 4


def package_root(fn: Callable[..., Any]) -> Path | None:
    """The directory of ``fn``'s top-level package (None for a function of no file)."""
    file = getattr(sys.modules.get(fn.__module__), "__file__", None)
    if file is None:
        return None
    root = Path(file).resolve().parent
    if not (root / "__init__.py").exists():
        return root  # a module outside any package: its own directory
    while (root.parent / "__init__.py").exists():
        root = root.parent
    return root


@functools.cache
def source_key(root: Path) -> str:
    """A hash of every ``.py`` file under ``root`` (names and contents): it changes when any
    of them does."""
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def cache_dir(root: Path, base: Path) -> Path:
    """The cache directory of ``root``'s kernels as its sources are now, under ``base``; older
    versions beyond the :data:`KEEP_VERSIONS` newest are removed (a removal that fails, say
    because another process removes it too, is left)."""
    here = base / f"{root.name}-{source_key(root)}"
    here.mkdir(parents=True, exist_ok=True)
    os.utime(here)  # the newest: the one in use
    others = sorted(
        (p for p in base.glob(f"{root.name}-*") if p.is_dir() and p != here),
        key=lambda p: p.stat().st_mtime,
        reverse=True,
    )
    for old in others[KEEP_VERSIONS - 1 :]:
        shutil.rmtree(old, ignore_errors=True)
    return here


def _cache_base(user_dir: str) -> Path | None:
    if user_dir:
        return Path(user_dir)
    xdg = os.environ.get("XDG_CACHE_HOME")
    try:
        home = Path(xdg) if xdg else Path.home() / ".cache"
    except RuntimeError:  # no home directory: numba's own cache beside the sources
        return None
    return home / "vt-offboard" / "numba"


@contextlib.contextmanager
def _cached_in_package_dir(fn: Callable[..., Any]) -> Iterator[None]:
    """numba's cache directory set to :func:`cache_dir` of ``fn``'s package while ``fn`` is
    decorated (numba fixes a function's cache path then), and restored after: numba's setting
    is the process's, other users of numba keep theirs."""
    numba = _NUMBA
    root = package_root(fn)
    before = numba.config.CACHE_DIR
    base = _cache_base(before)
    if root is None or base is None:
        yield
        return
    try:
        numba.config.CACHE_DIR = str(cache_dir(root, base))
    except OSError:  # not writable: numba's own cache beside the sources
        yield
        return
    try:
        yield
    finally:
        numba.config.CACHE_DIR = before


def jit(fn: F) -> F:
    """``numba.njit(cache=True)`` of ``fn`` (no fastmath) when :data:`ENABLED`, else ``fn``.

    The compiled function keeps the plain one as ``.py_func``.
    """
    if _NUMBA is None:
        return fn
    with _cached_in_package_dir(fn):
        compiled: F = _NUMBA.njit(cache=True, fastmath=False, error_model="numpy")(fn)
    return compiled


def jit_inline(fn: F) -> F:
    """:func:`jit` with numba's ``inline="always"``: a compiled caller gets the body itself
    (no call, and the outputs it does not use are never computed), for a small kernel
    called from compiled loops, such as the law's. Called from Python it is :func:`jit`'s.
    """
    if _NUMBA is None:
        return fn
    with _cached_in_package_dir(fn):
        compiled: F = _NUMBA.njit(cache=True, fastmath=False, error_model="numpy", inline="always")(
            fn
        )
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
