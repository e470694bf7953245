"""Fixtures for the safety tests: the real CLI entry point (exit codes included) and a tiny
two-state capture on disk."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture
def cli():
    """``cli(*args) -> (exit code, stdout, stderr)`` of ``structuregs ARGS...`` (see _safety_helpers.py)."""
    from helpers.safety import run_main

    return run_main


@pytest.fixture(scope="session")
def capture_dir(tmp_path_factory) -> Path:
    """A tiny drawer capture (4 views per state, 20 px) written in our format."""
    from helpers.safety import tiny_capture

    return tiny_capture(tmp_path_factory.mktemp("capture") / "cap")
