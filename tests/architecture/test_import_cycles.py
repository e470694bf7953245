"""No import cycles between the modules of ``structuregs``, ``exporters`` and ``sim_checks``.

The graph is built from the source (AST), not by importing anything. An edge A -> B means that
module A names module B in an ``import`` or ``from ... import`` statement anywhere in its file:
at module level **and** inside functions. Function-level imports count because a lazy import
only hides a cycle from the interpreter; the two modules still depend on each other, and the
first refactor that moves the import to the top turns it into an ImportError. ``from pkg import
name`` is an edge to ``pkg.name`` when that is a module, else to ``pkg``. Importing a module does
not add edges to its parent packages' ``__init__`` (they are nodes with their own imports).
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import networkx as nx

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("structuregs", "exporters", "sim_checks")


def _module_name(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((REPO / pkg).rglob("*.py"))}


@functools.cache
def import_graph() -> nx.DiGraph:
    """The import graph (cached: copy it before changing it)."""
    mods = _modules()
    g = nx.DiGraph()
    g.add_nodes_from(mods)
    for name, path in mods.items():
        is_pkg = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:  # relative: resolve against this module's package
                    base = name.split(".") if is_pkg else name.split(".")[:-1]
                    base = base[: len(base) - (node.level - 1)]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                targets = [
                    f"{mod}.{a.name}" if f"{mod}.{a.name}" in mods else mod for a in node.names
                ]
            for t in targets:
                while t and t not in mods:  # `import a.b.c` of a non-module attribute path
                    t = t.rpartition(".")[0]
                if t and t != name:
                    g.add_edge(name, t)
    return g


def import_cycles(g: nx.DiGraph) -> set[tuple[str, ...]]:
    return {tuple(sorted(c)) for c in nx.strongly_connected_components(g) if len(c) > 1}


def test_graph_sees_imports_of_every_kind():
    g = import_graph()
    assert len(g) > 100
    # module level, function level and relative imports all give edges
    assert g.has_edge("exporters.mjcf", "structuregs.geometry")
    assert g.has_edge("structuregs.model.rotations", "structuregs.geometry")  # inside a function
    assert g.has_edge("structuregs.render", "structuregs.render.api")  # `from .api import`


def test_no_import_cycles():
    cycles = sorted(import_cycles(import_graph()))
    assert not cycles, "import cycles (cut them by moving the shared code down):\n" + "\n".join(
        " <-> ".join(c) for c in cycles
    )


def test_sim_checks_rule_modules_do_not_import_the_runner():
    """Shared rule helpers live in sim_checks.rules and sim_checks.mujoco_model, below the runner."""
    g = import_graph()
    assert {"sim_checks.runner", "sim_checks.rules", "sim_checks.mujoco_model"} <= set(g)
    for mod in g:
        if mod.startswith("sim_checks.") and mod not in ("sim_checks.runner", "sim_checks.cli"):
            assert not g.has_edge(mod, "sim_checks.runner"), mod


def test_a_new_cycle_is_found():
    g = import_graph().copy()
    g.add_edge("structuregs.geometry", "exporters.mjcf")  # mjcf imports geometry: now a cycle
    assert any({"exporters.mjcf", "structuregs.geometry"} <= set(c) for c in import_cycles(g))
