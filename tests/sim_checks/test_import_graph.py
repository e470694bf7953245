"""The modules of sim_checks import each other without a cycle: shared helpers live in modules
that import no rule module (``rules``, ``mujoco_model``), so a rule module never needs the
runner or a sibling that imports it back.

The graph is read from the source (every ``import`` statement, including those inside
functions, which are cycles all the same when the function runs)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import sim_checks

PACKAGE = Path(sim_checks.__file__).parent


def _module_name(path: Path, package: Path) -> str:
    rel = path.relative_to(package.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def import_graph(package: Path) -> dict[str, set[str]]:
    """{module: modules of the same package it imports}, from the AST of every file."""
    top = package.name
    modules = {_module_name(p, package): p for p in package.rglob("*.py")}
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        is_pkg = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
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
                # `from pkg import sub` imports the submodule when there is one
                targets = [
                    f"{mod}.{a.name}" if f"{mod}.{a.name}" in modules else mod for a in node.names
                ]
            for t in targets:
                if t.split(".")[0] == top and t in modules and t != name:
                    graph[name].add(t)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle as a list of modules (first == last), or None."""
    state: dict[str, int] = {}  # 1 on the stack, 2 finished
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                return stack[stack.index(m) :] + [m]
            if m not in state and (c := visit(m)):
                return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (c := visit(n)):
            return c
    return None


def test_sim_checks_has_no_import_cycle():
    graph = import_graph(PACKAGE)
    assert {"sim_checks.runner", "sim_checks.mujoco_checks", "sim_checks.rules"} <= set(graph)
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_rule_modules_do_not_import_the_runner():
    graph = import_graph(PACKAGE)
    for mod, deps in graph.items():
        if mod not in ("sim_checks", "sim_checks.runner", "sim_checks.cli"):
            assert "sim_checks.runner" not in deps, mod


@pytest.mark.parametrize(
    "files,cycle",
    [
        # a function-level import back into the importer is a cycle too
        ({"a.py": "import pkg.b\n", "b.py": "def f():\n    from pkg.a import x\n"}, True),
        (
            {
                "a.py": "from pkg import b\n",
                "b.py": "from . import c\n",
                "c.py": "from .a import y\n",
            },
            True,
        ),
        ({"a.py": "from pkg.b import f\n", "b.py": "import os\n"}, False),
    ],
)
def test_cycle_finder_sees_lazy_and_relative_imports(tmp_path, files, cycle):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    for fn, text in files.items():
        (pkg / fn).write_text(text)
    assert (find_cycle(import_graph(pkg)) is not None) == cycle
