"""Fixtures of the batch tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.batch._corpus import write_corpus


@pytest.fixture
def corpus(tmp_path) -> Path:
    """A fresh corpus of good and broken assets (a few files; writing it takes milliseconds)."""
    return write_corpus(tmp_path / "assets")
