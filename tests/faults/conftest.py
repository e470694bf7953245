"""Fixtures of the fault tests: the real CLI entry point (exit codes included), a tiny capture,
a tiny fit and a two-link asset. Every case asserts a one-line error, the exit code, and that no
file changed (hashes before and after)."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture
def cli():
    """``cli(*args) -> (exit code, stdout, stderr)`` of ``structuregs ARGS...``."""
    from helpers.safety import run_main

    return run_main


@pytest.fixture(scope="session")
def capture_dir(tmp_path_factory) -> Path:
    from helpers.safety import tiny_capture

    return tiny_capture(tmp_path_factory.mktemp("capture") / "cap")


@pytest.fixture
def urdf(tmp_path) -> Path:
    """A two-link URDF file in its own folder."""
    from helpers.safety import CUBE_URDF

    (tmp_path / "asset").mkdir()
    p = tmp_path / "asset" / "box.urdf"
    p.write_text(CUBE_URDF)
    return p
