"""numba's on-disk cache is keyed by the decorated function's own file; a compiled kernel that
inlines a helper of another module ran the old helper after that module changed (the campaign's
loop inlines the law, the model and the noise). :mod:`vt_offboard._jit` keeps the cache in a
directory per version of the whole package, so an edit anywhere in it recompiles."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from vt_offboard import _jit

ROOT = Path(__file__).resolve().parents[2]

CALLER = """
from kpkg.callee import step
from vt_offboard._jit import jit

@jit
def run(x):
    return step(x)
"""


def _callee(increment: int) -> str:
    return (
        "from vt_offboard._jit import jitable\n\n"
        "@jitable\n"
        f"def step(x):\n    return x + {increment}.0\n"
    )


def _run(tmp: Path) -> float:
    env = {
        **os.environ,
        "PYTHONPATH": f"{tmp}{os.pathsep}{ROOT}",
        "XDG_CACHE_HOME": str(tmp / "cache"),
    }
    env.pop("NUMBA_CACHE_DIR", None)
    env.pop("VT_PURE", None)
    out = subprocess.run(
        [sys.executable, "-c", "from kpkg.caller import run; print(run(1.0))"],
        check=True,
        capture_output=True,
        text=True,
        env=env,
    )
    return float(out.stdout)


@pytest.mark.skipif(not _jit.ENABLED, reason="numba is not installed (or VT_PURE=1)")
def test_an_edited_callee_in_another_module_is_recompiled(tmp_path: Path) -> None:
    pkg = tmp_path / "kpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "caller.py").write_text(CALLER)
    (pkg / "callee.py").write_text(_callee(1))
    assert _run(tmp_path) == 2.0
    assert _run(tmp_path) == 2.0  # from the cache
    (pkg / "callee.py").write_text(_callee(2))  # the caller's file is unchanged
    assert _run(tmp_path) == 3.0, "the old helper ran from a stale cache"
    versions = sorted((tmp_path / "cache" / "vt-offboard" / "numba").glob("kpkg-*"))
    assert len(versions) == 2
    for v in versions:  # each version's compiled code is on disk: caching still works
        assert list(v.rglob("*.nbi")), f"no numba index in {v}"


def test_the_source_key_follows_every_file_of_the_package(tmp_path: Path) -> None:
    pkg = tmp_path / "p"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "m.py").write_text("X = 1\n")
    key = _jit.source_key.__wrapped__(pkg)
    assert _jit.source_key.__wrapped__(pkg) == key  # unchanged sources: the same directory
    (pkg / "sub" / "m.py").write_text("X = 2\n")
    assert _jit.source_key.__wrapped__(pkg) != key
    (pkg / "sub" / "m.py").write_text("X = 1\n")
    (pkg / "sub" / "n.py").write_text("")  # a new module counts too
    assert _jit.source_key.__wrapped__(pkg) != key


def test_old_versions_beyond_the_newest_are_pruned(tmp_path: Path) -> None:
    pkg = tmp_path / "p"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    base = tmp_path / "cache"
    for i in range(_jit.KEEP_VERSIONS + 2):
        old = base / f"p-old{i}"
        old.mkdir(parents=True)
        os.utime(old, (1000.0 + i, 1000.0 + i))
    (base / "other-pkg").mkdir()  # another package's cache is not ours to prune
    here = _jit.cache_dir(pkg, base)
    kept = sorted(p.name for p in base.glob("p-*"))
    newest = [f"p-old{i}" for i in range(_jit.KEEP_VERSIONS + 1, 2, -1)][: _jit.KEEP_VERSIONS - 1]
    assert kept == sorted([here.name, *newest])
    assert (base / "other-pkg").is_dir()


def test_package_root_is_the_top_level_package() -> None:
    from vt_offboard.control import law_core

    assert _jit.package_root(law_core.law_scalar) == ROOT / "vt_offboard"
