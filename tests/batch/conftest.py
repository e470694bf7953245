"""Fixtures of the batch tests."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.batch._corpus import write_corpus


@pytest.fixture(scope="session")
def corpus_template(tmp_path_factory) -> Path:
    return write_corpus(tmp_path_factory.mktemp("corpus") / "assets")


@pytest.fixture
def corpus(corpus_template, tmp_path) -> Path:
    out = tmp_path / "assets"
    shutil.copytree(corpus_template, out)
    return out
