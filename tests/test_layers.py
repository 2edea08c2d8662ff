"""The floors of the code (docs/architecture.md): imports only go down, and no file imports itself round.

core (messages, keys, tables, bus, scenes)  <  runfolder  <  services  <  sim  <  apps

Read from the source with ``ast``, so a lazy import inside a function counts too.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

REPO = Path(__file__).resolve().parents[1]
# Where each installed package's source lives (pyproject.toml's package-dir).
SOURCE_ROOTS = {"fieldnav": REPO / "fieldnav", "fieldnav.services": REPO / "services"}
FLOORS = ["fieldnav.core", "fieldnav.runfolder", "fieldnav.records", "fieldnav.services", "fieldnav.sim", "fieldnav.apps"]


def floor_of(module: str) -> int | None:
    if module.startswith("fieldnav._") and not module.startswith("fieldnav.__"):   # compiled C: below everything
        return -1
    for i, prefix in reversed(list(enumerate(FLOORS))):
        if module == prefix or module.startswith(prefix + "."):
            return i
    return None


def modules() -> dict[str, Path]:
    found = {}
    for package, root in SOURCE_ROOTS.items():
        for path in root.rglob("*.py"):
            parts = path.relative_to(root).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            name = ".".join((package, *parts))
            if package == "fieldnav" and parts[:1] == ("services",):
                continue
            found[name] = path
    return found


def imports_of(name: str, path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):      # names imported for annotations only are not dependencies
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            node.body = []
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("fieldnav"))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("fieldnav"):
                out.add(target)
                out.update(f"{target}.{a.name}" for a in node.names)
    return out


MODULES = modules()
GRAPH = {name: {i for i in imports_of(name, path) if i in MODULES and i != name} for name, path in MODULES.items()}


def test_every_module_sits_on_a_floor():
    homeless = [n for n in MODULES if floor_of(n) is None and n not in ("fieldnav", "fieldnav.__main__")]
    assert not homeless, f"modules outside every floor: {homeless}"


def test_imports_only_go_down():
    upward = [f"{name} (floor {FLOORS[floor_of(name)]}) imports {target} (floor {FLOORS[floor_of(target)]})"
              for name, targets in GRAPH.items() if floor_of(name) is not None
              for target in targets if floor_of(target) is not None and floor_of(target) > floor_of(name)]
    assert not upward, "\n".join(upward)


def test_no_import_cycles():
    cycles = []
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(GRAPH[node]):
            # a package's __init__ is imported with any of its modules: not an edge of its own
            if node.startswith(nxt + "."):
                continue
            if state.get(nxt) == 1:
                cycles.append(" -> ".join(stack[stack.index(nxt):] + [nxt]))
            elif nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for name in sorted(GRAPH):
        if name not in state:
            visit(name)
    assert not cycles, "\n".join(cycles)


def test_the_check_sees_an_upward_import():
    """The test above would catch a service reaching up into the tools."""
    assert floor_of("fieldnav.services.planner.service") < floor_of("fieldnav.sim.lockstep")
    assert "fieldnav.core.messages" in GRAPH["fieldnav.services.planner.planning"]
