"""Issue 11: the package's import graph, read from the source (every ``import``, also those inside
functions): no cycle, nothing outside the command line imports ``vt_offboard.cli``, and
``sitl_mock`` never imports ``vt_offboard``."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _module(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def import_graph(package: str) -> dict[str, set[str]]:
    """module → the modules of ``package`` it imports (``from a import b`` counts ``a.b`` when
    that is a module, else ``a``)."""
    files = {_module(p): p for p in (ROOT / package).rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for mod, path in files.items():
        is_pkg = path.name == "__init__.py"
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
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
                n = name
                while n and n not in files:
                    n = n.rpartition(".")[0]
                if n and n != mod:
                    deps.add(n)
                elif not n and name.split(".")[0] in ("vt_offboard", "sitl_mock"):
                    deps.add(name)  # the other package: kept as written
        graph[mod] = deps
    return graph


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
    assert "vt_offboard.config" in graph["vt_offboard.cli"]  # the walk sees imports
    assert "vt_offboard.fly_config" in graph["vt_offboard.config"]  # also the ones in functions
    assert _cycle(graph) is None, " → ".join(_cycle(graph) or [])


def test_only_the_command_line_imports_the_command_line() -> None:
    graph = import_graph("vt_offboard")
    users = sorted(m for m, deps in graph.items() if "vt_offboard.cli" in deps)
    # the console script's entry: it installs the stop handlers, then imports the CLI
    assert users == ["vt_offboard.entry"], users


def test_the_console_entry_installs_its_handlers_before_anything_slow() -> None:
    """A Ctrl-C in the first seconds must meet our handler, not Python's KeyboardInterrupt:
    the entry and what it imports before the handlers are the standard library alone."""
    graph = import_graph("vt_offboard")
    assert graph["vt_offboard.stop"] == set(), graph["vt_offboard.stop"]
    assert graph["vt_offboard.entry"] == {"vt_offboard.stop", "vt_offboard.cli"}
    tree = ast.parse((ROOT / "vt_offboard" / "stop.py").read_text(encoding="utf-8"))
    top = {
        (a.name if isinstance(n, ast.Import) else n.module or "").split(".")[0]
        for n in ast.walk(tree)
        if isinstance(n, ast.Import | ast.ImportFrom)
        for a in n.names
    }
    assert top - {"__future__"} <= set(sys.stdlib_module_names), top


def test_sitl_mock_never_imports_vt_offboard() -> None:
    graph = import_graph("sitl_mock")
    assert "sitl_mock.autopilot" in graph["sitl_mock.endpoint"]
    bad = sorted((m, d) for m, deps in graph.items() for d in deps if d.startswith("vt_offboard"))
    assert bad == [], bad


def test_the_shared_declarations_are_the_standard_library_alone() -> None:
    """``sitl_mock.declare`` serves both command lines: it imports neither package (so it can
    leave ``sitl_mock`` for a package of its own) and only the standard library."""
    graph = import_graph("sitl_mock")
    assert graph["sitl_mock.declare"] == set(), graph["sitl_mock.declare"]
    assert "sitl_mock.declare" in import_graph("vt_offboard")["vt_offboard.config"]
    tree = ast.parse((ROOT / "sitl_mock" / "declare.py").read_text(encoding="utf-8"))
    top = {
        (a.name if isinstance(n, ast.Import) else n.module or "").split(".")[0]
        for n in ast.walk(tree)
        if isinstance(n, ast.Import | ast.ImportFrom)
        for a in n.names
    }
    assert top - {"__future__"} <= set(sys.stdlib_module_names), top
