"""Helpers of the safety tests: the real ``structuregs`` entry point run in-process, exit code
included (project errors are exit 2 there, not in typer's test runner), and a user's file that
must survive."""

from __future__ import annotations

import contextlib
import io
import sys
from pathlib import Path

import pytest


def run_main(*args) -> tuple[int, str, str]:
    """``structuregs ARGS...`` through ``structuregs.cli.main``; returns (exit code, stdout, stderr)."""
    from structuregs.cli import main

    out, err, argv = io.StringIO(), io.StringIO(), sys.argv
    sys.argv = ["structuregs", *map(str, args)]
    code = 0
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            main()
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 1
    finally:
        sys.argv = argv
    return code, out.getvalue(), err.getvalue()


def thesis(folder: Path) -> Path:
    """A user's file that must survive every refused command."""
    folder.mkdir(parents=True, exist_ok=True)
    f = folder / "thesis.tex"
    f.write_text("\\chapter{Results} six months of work\n")
    return f


def tree_hashes(*roots: Path) -> dict[str, str]:
    """SHA-256 of every file under ``roots`` (or of each root that is a file), by path: equal
    before and after a refused command means nothing was changed, added or removed."""
    import hashlib

    out: dict[str, str] = {}
    for root in map(Path, roots):
        files = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file())
        for p in files:
            out[str(p)] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def one_line_error(code: int, err: str, *words: str) -> str:
    """Assert exit code 2 and a single ``error: ...`` line holding ``words``; returns the line."""
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), err
    for w in words:
        assert w in lines[0], (w, err)
    return lines[0]


CUBE_URDF = """<robot name="box"><link name="base"><visual><geometry><box size="0.2 0.2 0.2"/></geometry></visual></link>
<link name="lid"><visual><origin xyz="0 0 0.15"/><geometry><box size="0.2 0.2 0.02"/></geometry></visual></link>
<joint name="hinge" type="revolute"><parent link="base"/><child link="lid"/><origin xyz="0 0 0.01"/>
<axis xyz="1 0 0"/><limit lower="0" upper="1" effort="1" velocity="1"/></joint></robot>"""
"""A two-link URDF (a box and its lid on a hinge) that every reader and checker accepts."""


def tiny_capture(folder: Path) -> Path:
    """A tiny drawer capture (4 views per state, 20 px) written in our format at ``folder``."""
    from helpers.synth import drawer_capture
    from structuregs.capture.io import write_capture

    cap, _ = drawer_capture(n_views=4, size=20, n_gauss=400)
    cap.meta = {}
    return write_capture(cap, folder)


def tiny_fit(folder: Path, capture: Path | None = None) -> Path:
    """A two-part fit folder (a base and a lid lifted 0.2 m), no Gaussians: enough for every
    command that refuses before it reads a fit's Gaussians."""
    import numpy as np

    from structuregs.io_utils import mark_output_dir
    from structuregs.model.io import save_fit
    from structuregs.model.types import FitResult, FittedPart, OrientedBox, RigidMotion

    box = OrientedBox(np.zeros(3), np.eye(3), np.ones(3) * 0.1)
    lid = FittedPart(1, "lid", False, box, RigidMotion(np.eye(3), np.array([0.0, 0.0, 0.2])))
    parts = [FittedPart(0, "base", True, box, RigidMotion.identity()), lid]
    save_fit(folder, FitResult(parts, capture_path=None if capture is None else str(capture)))
    mark_output_dir(folder, "fit")  # as `structuregs fit` marks its folder
    return folder


# ---- fixtures shared by tests/security and tests/faults (their conftests import them) ----------
@pytest.fixture
def cli():
    """``cli(*args) -> (exit code, stdout, stderr)`` of ``structuregs ARGS...``."""
    return run_main


@pytest.fixture(scope="session")
def capture_dir(tmp_path_factory) -> Path:
    """A tiny drawer capture (4 views per state, 20 px) written in our format."""
    return tiny_capture(tmp_path_factory.mktemp("capture") / "cap")
