"""The package layout shows the architecture: the root of ``structuregs`` holds only the
entry point and the foundations every stage shares; each concern is a package.

Read from the file tree, nothing is imported.
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ROOT = REPO / "structuregs"

# the command line, the error classes and the foundations every stage (and exporters,
# sim_checks) imports: transforms, output folders, a run's layout, file safety, threads
ROOT_MODULES = {
    "__init__",
    "cli",
    "errors",
    "geometry",
    "io_utils",
    "asset_folder",
    "run_layout",
    "safety",
    "threads",
}
PACKAGES = {
    "articulate",
    "batch",
    "capture",
    "eval",
    "losses",
    "mesh",
    "model",
    "pipeline",
    "render",
    "report",
    "settings",
    "sfm",
    "train",
    "viewer",
}


def test_package_root_holds_only_the_foundations():
    modules = {p.stem for p in ROOT.glob("*.py")}
    assert modules == ROOT_MODULES, (
        f"structuregs/ root modules changed: new {sorted(modules - ROOT_MODULES)}, gone "
        f"{sorted(ROOT_MODULES - modules)}; put a stage's code in its package (settings/, "
        "pipeline/, capture/ ...) or update this list with docs/architecture.md"
    )
    packages = {p.parent.name for p in ROOT.glob("*/__init__.py")}
    assert packages == PACKAGES, (
        f"packages: new {sorted(packages - PACKAGES)}, gone {sorted(PACKAGES - packages)}"
    )


def test_settings_and_pipeline_packages_do_not_re_export():
    """One import path per name: the two packages' ``__init__`` only describe their modules."""
    for pkg in ("settings", "pipeline"):
        tree = ast.parse((ROOT / pkg / "__init__.py").read_text(encoding="utf-8"))
        stmts = [
            s
            for s in tree.body
            if not (isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant))
        ]
        assert not stmts, f"structuregs/{pkg}/__init__.py: import names from their modules instead"
