"""The import rules of ``docs/architecture.md``, read from the source (every ``import``, also
those inside functions, walked with ``ast``): the law pure, the frame boundary alone, the
decision socket-free, MAVLink ignorant of the law, the offline tools offline, the command line
on top, ``sitl_mock`` apart, no cycle (issue 11, issue 22).

Each rule is a function of the walked source that returns the imports breaking it; the tests
run it on the tree (nothing may break it) and on the tree with one offending import planted
(that import must be named), so each rule is seen to catch what it forbids."""

from __future__ import annotations

import ast
import functools
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("vt_offboard", "sitl_mock")


def _module(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _files() -> dict[str, Path]:
    """Every module of both packages → its file."""
    return {_module(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}


@dataclass
class Imports:
    """What one module imports: modules of the two packages, top-level names outside them,
    and whether it has a ``global`` statement."""

    modules: set[str] = field(default_factory=set)
    external: set[str] = field(default_factory=set)
    has_global: bool = False


def module_imports(mod: str, source: str, files: dict[str, Path], is_pkg: bool) -> Imports:
    """The imports of module ``mod`` whose text is ``source`` (``from a import b`` counts
    ``a.b`` when that is a module, else ``a``)."""
    out = Imports()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Global):
            out.has_global = True
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = mod.split(".") if is_pkg else mod.split(".")[:-1]
                pkg = pkg[: len(pkg) - node.level + 1]
                base = ".".join([*pkg, base] if base else pkg)
            names = [
                f"{base}.{a.name}" if f"{base}.{a.name}" in files else base for a in node.names
            ]
        for name in names:
            if name.split(".")[0] not in PACKAGES:
                out.external.add(name.split(".")[0])
                continue
            n = name
            while n and n not in files:
                n = n.rpartition(".")[0]
            if n and n != mod:
                out.modules.add(n)
    return out


Tree = dict[str, Imports]


@functools.cache
def _files_and_tree(package: str) -> tuple[dict[str, Path], Tree]:
    files = _files()
    tree = {
        mod: module_imports(
            mod, path.read_text(encoding="utf-8"), files, path.name == "__init__.py"
        )
        for mod, path in files.items()
        if mod.split(".")[0] == package
    }
    return files, tree


def walk(package: str, planted: dict[str, str] | None = None) -> Tree:
    """module of ``package`` → its imports; ``planted`` adds source lines to modules (the
    tests' offending imports)."""
    files, base = _files_and_tree(package)
    tree = dict(base)
    for mod, line in (planted or {}).items():
        path = files[mod]
        text = path.read_text(encoding="utf-8") + "\n" + line + "\n"
        tree[mod] = module_imports(mod, text, files, path.name == "__init__.py")
    return tree


def import_graph(package: str) -> dict[str, set[str]]:
    """module → the modules of the two packages it imports."""
    return {m: i.modules for m, i in walk(package).items()}


def _in(mod: str, *areas: str) -> bool:
    """Whether ``mod`` is one of ``areas`` (``vt_offboard``-relative names) or inside one."""
    return any(mod == f"vt_offboard.{a}" or mod.startswith(f"vt_offboard.{a}.") for a in areas)


# -- the rules (docs/architecture.md, "Import rules"): each returns what breaks it ------------
#: what the law may import from outside the package: computation, no I/O, no clock
LAW_EXTERNAL = {
    "__future__",
    "math",
    "dataclasses",
    "typing",
    "collections",
    "functools",
    "enum",
    "sys",
    "numpy",
    "numba",
}
#: modules that do I/O or read a clock
IO_MODULES = {"socket", "select", "time", "threading", "subprocess", "os"}
#: the modules of a running flight (and the command line): what the decision never imports
FLIGHT = (
    "bridge",
    "setup_phase",
    "attach",
    "shadow",
    "streaming",
    "handover",
    "recorder",
    "flightlog",
    "cli",
)
#: the modules of the decision: estimate and time in, command out
DECISION = ("flight", "trajectory", "supervisor", "pilot", "authority", "preflight", "simulate")
MAVLINK_IO = (
    "mavlink.link",
    "mavlink.transport",
    "mavlink.connection",
    "mavlink.session",
    "mavlink.tlog",
    "mavlink.pacing",
    "mavlink.signing",
)


def rule_law_is_pure(t: Tree) -> list[str]:
    """1. ``control/`` imports only itself, ``errors`` and ``_jit``, computation modules from
    outside, and has no ``global`` statement."""
    bad = []
    for m, i in t.items():
        if not _in(m, "control"):
            continue
        bad += [f"{m} imports {d}" for d in i.modules if not _in(d, "control", "errors", "_jit")]
        bad += [f"{m} imports {x}" for x in i.external - LAW_EXTERNAL]
        bad += [f"{m} has a global statement"] if i.has_global else []
    return bad


def rule_frames_stand_alone(t: Tree) -> list[str]:
    """2. ``frames`` and ``errors`` import nothing of the package; ``frames`` only math,
    typing and numpy."""
    bad = [
        f"{m} imports {d}"
        for m in ("vt_offboard.frames", "vt_offboard.errors")
        for d in t[m].modules
    ]
    extra = t["vt_offboard.frames"].external - {"__future__", "math", "typing", "numpy"}
    return bad + [f"vt_offboard.frames imports {x}" for x in extra]


def rule_decision_is_socket_free(t: Tree) -> list[str]:
    """3. The decision's modules import no I/O module, no MAVLink I/O, no module of a flight."""
    bad = []
    for m, i in t.items():
        if not _in(m, *DECISION):
            continue
        bad += [f"{m} imports {x}" for x in i.external & IO_MODULES]
        bad += [f"{m} imports {d}" for d in i.modules if _in(d, *MAVLINK_IO, *FLIGHT)]
    return bad


def rule_mavlink_knows_no_law(t: Tree) -> list[str]:
    """4. ``mavlink/`` imports only itself, ``errors``, ``frames`` and ``stop``."""
    allowed = ("mavlink", "errors", "frames", "stop")
    return [
        f"{m} imports {d}"
        for m, i in t.items()
        if _in(m, "mavlink")
        for d in i.modules
        if not _in(d, *allowed)
    ]


def rule_offline_stays_offline(t: Tree) -> list[str]:
    """5. ``replay/``, ``campaign/``, ``simulate`` and ``plots`` import (directly) nothing from
    ``mavlink/`` and no module of a flight."""
    return [
        f"{m} imports {d}"
        for m, i in t.items()
        if _in(m, "replay", "campaign", "simulate", "plots")
        for d in i.modules
        if _in(d, "mavlink", "bridge", "setup_phase", "attach", "shadow", "streaming", "handover")
    ]


def rule_only_entry_imports_cli(t: Tree) -> list[str]:
    """6. Only ``entry`` imports the command line (``cli/``: its modules import each other)."""
    return [
        f"{m} imports {d}"
        for m, i in t.items()
        if m != "vt_offboard.entry" and not _in(m, "cli")
        for d in i.modules
        if _in(d, "cli")
    ]


def rule_mock_is_apart(t: Tree) -> list[str]:
    """7. (``vt_offboard``'s side) it imports of ``sitl_mock`` only ``declare``, and
    ``process`` in the command line."""
    return [
        f"{m} imports {d}"
        for m, i in t.items()
        for d in i.modules
        if d.startswith("sitl_mock")
        and d != "sitl_mock.declare"
        and not (_in(m, "cli") and d == "sitl_mock.process")
    ]


RULES: dict[str, Callable[[Tree], list[str]]] = {
    "the law is pure": rule_law_is_pure,
    "the frame boundary stands alone": rule_frames_stand_alone,
    "the decision is socket-free": rule_decision_is_socket_free,
    "mavlink knows no law": rule_mavlink_knows_no_law,
    "offline stays offline": rule_offline_stays_offline,
    "only entry imports cli": rule_only_entry_imports_cli,
    "the mock is apart": rule_mock_is_apart,
}

#: for each rule, one import that breaks it: (the module it is planted in, the line)
PLANTED: dict[str, tuple[str, str]] = {
    "the law is pure": ("vt_offboard.control.vector_thrust", "import time"),
    "the frame boundary stands alone": ("vt_offboard.frames", "from vt_offboard import errors"),
    "the decision is socket-free": (
        "vt_offboard.pilot",
        "def f():\n    from vt_offboard.mavlink.session import Session",
    ),
    "mavlink knows no law": (
        "vt_offboard.mavlink.telemetry",
        "from vt_offboard.control import geometry",
    ),
    "offline stays offline": ("vt_offboard.replay.analysis", "import vt_offboard.bridge"),
    "only entry imports cli": ("vt_offboard.recorder", "from vt_offboard import cli"),
    "the mock is apart": ("vt_offboard.flight", "from sitl_mock.modes import Autopilot"),
}


@pytest.mark.parametrize("rule", sorted(RULES))
def test_the_source_keeps_the_rule(rule: str) -> None:
    tree = walk("vt_offboard")
    assert "vt_offboard.config" in tree["vt_offboard.cli.common"].modules  # the walk sees imports
    # also in functions
    assert "vt_offboard.fly_config" in tree["vt_offboard.settings.commands"].modules
    assert RULES[rule](tree) == [], rule


@pytest.mark.parametrize("rule", sorted(RULES))
def test_a_planted_import_breaks_the_rule_and_is_named(rule: str) -> None:
    mod, line = PLANTED[rule]
    bad = RULES[rule](walk("vt_offboard", {mod: line}))
    assert bad, f"{rule}: planting {line!r} in {mod} went unseen"
    assert all(b.startswith(mod) for b in bad), bad


def test_a_command_module_imported_from_below_is_seen_and_cli_may_import_itself() -> None:
    """Rule 6 reads ``cli/`` as one area: its modules import each other; from outside, one of
    its modules is the command line as much as its package."""
    planted = "from vt_offboard.cli.fly import _print_report"
    bad = rule_only_entry_imports_cli(walk("vt_offboard", {"vt_offboard.recorder": planted}))
    assert bad == ["vt_offboard.recorder imports vt_offboard.cli.fly"], bad
    tree = walk("vt_offboard")
    assert "vt_offboard.cli.common" in tree["vt_offboard.cli.fly"].modules
    assert rule_only_entry_imports_cli(tree) == []


def test_a_global_statement_in_the_law_is_seen() -> None:
    bad = rule_law_is_pure(
        walk("vt_offboard", {"vt_offboard.control.geometry": "def f():\n    global X"})
    )
    assert bad == ["vt_offboard.control.geometry has a global statement"], bad


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle (through the package's own modules), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph.get(m, ())):
            # importing a submodule imports its package first: not a cycle of ours
            if d not in graph or m.startswith(d + "."):
                continue
            if state.get(d) == 1:
                return [*stack[stack.index(d) :], d]
            if d not in state and (c := visit(d)):
                return c
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (c := visit(m)):
            return c
    return None


def test_the_import_graph_finds_a_planted_cycle() -> None:
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_vt_offboard_has_no_import_cycle() -> None:
    graph = import_graph("vt_offboard")
    assert _cycle(graph) is None, " → ".join(_cycle(graph) or [])


def test_the_console_entry_installs_its_handlers_before_anything_slow() -> None:
    """A Ctrl-C in the first seconds must meet our handler, not Python's KeyboardInterrupt:
    the entry and what it imports before the handlers are the standard library alone."""
    tree = walk("vt_offboard")
    assert tree["vt_offboard.stop"].modules == set(), tree["vt_offboard.stop"].modules
    assert tree["vt_offboard.entry"].modules == {"vt_offboard.stop", "vt_offboard.cli"}
    assert tree["vt_offboard.stop"].external - {"__future__"} <= set(sys.stdlib_module_names)


def test_sitl_mock_never_imports_vt_offboard() -> None:
    graph = import_graph("sitl_mock")
    assert "sitl_mock.autopilot" in graph["sitl_mock.endpoint"]
    bad = sorted((m, d) for m, deps in graph.items() for d in deps if d.startswith("vt_offboard"))
    assert bad == [], bad
    planted = walk("sitl_mock", {"sitl_mock.link": "from vt_offboard.frames import enu_to_ned"})
    assert "vt_offboard.frames" in planted["sitl_mock.link"].modules


def test_the_shared_declarations_are_the_standard_library_alone() -> None:
    """``sitl_mock.declare`` serves both command lines: it imports neither package (so it can
    leave ``sitl_mock`` for a package of its own) and only the standard library."""
    tree = walk("sitl_mock")
    assert tree["sitl_mock.declare"].modules == set(), tree["sitl_mock.declare"].modules
    assert "sitl_mock.declare" in import_graph("vt_offboard")["vt_offboard.settings.base"]
    ext = tree["sitl_mock.declare"].external
    assert ext - {"__future__"} <= set(sys.stdlib_module_names), ext
