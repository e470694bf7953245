"""Fixtures of the fault tests: the real CLI entry point (exit codes included), a tiny capture,
a tiny fit and a two-link asset. Every case asserts a one-line error, the exit code, and that no
file changed (hashes before and after)."""

from __future__ import annotations

from pathlib import Path

import pytest

from helpers.safety import capture_dir, cli  # noqa: F401 - fixtures shared with tests/security


@pytest.fixture
def urdf(tmp_path) -> Path:
    """A two-link URDF file in its own folder."""
    from helpers.safety import CUBE_URDF

    (tmp_path / "asset").mkdir()
    p = tmp_path / "asset" / "box.urdf"
    p.write_text(CUBE_URDF)
    return p
