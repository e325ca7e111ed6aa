"""Issue 22 item 3: no ``assert`` as a runtime check in the packages: ``python -O`` removes every
one, and a step run out of order would then fail as an AttributeError on None somewhere later,
or not at all. The narrowing checks are :func:`vt_offboard.errors.required` instead, which holds
under ``-O`` and names what is missing."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _asserts(package: Path) -> list[str]:
    return [
        f"{path.relative_to(package.parent)}:{node.lineno}"
        for path in sorted(package.rglob("*.py"))
        for node in ast.walk(ast.parse(path.read_text(), str(path)))
        if isinstance(node, ast.Assert)
    ]


def test_the_scan_finds_a_planted_assert(tmp_path: Path) -> None:
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "sub" / "m.py").write_text("def f(x):\n    y = x\n    assert y is not None\n")
    assert _asserts(pkg) == ["pkg/sub/m.py:3"]


def test_no_assert_in_vt_offboard_or_sitl_mock() -> None:
    assert _asserts(ROOT / "vt_offboard") == []
    assert _asserts(ROOT / "sitl_mock") == []


def test_a_step_before_discovery_is_named_under_python_O() -> None:
    """Under ``-O``: a parameter read on a session that never discovered its autopilot raises
    SequenceError naming what is missing (an assert would be gone, and the read would fail on
    ``None.system_id``)."""
    code = (
        "from vt_offboard.errors import SequenceError\n"
        "from vt_offboard.mavlink.link import Link, open_transport\n"
        "from vt_offboard.mavlink.session import Session\n"
        "assert False, 'asserts are on: not running under -O'\n"
    )
    probe = subprocess.run(
        [sys.executable, "-O", "-c", code], check=False, capture_output=True, text=True
    )
    assert probe.returncode == 0, probe.stderr  # the assert above vanished: -O is in force
    code = code.replace("assert False, 'asserts are on: not running under -O'\n", "") + (
        "s = Session(Link(open_transport('udpout:127.0.0.1:9'), system_id=245))\n"
        "try:\n"
        "    s.read_param('MPC_THR_HOVER')\n"
        "except SequenceError as exc:\n"
        "    print(exc)\n"
    )
    out = subprocess.run(
        [sys.executable, "-O", "-c", code], check=False, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "the autopilot's address (discover) is not set up yet"
