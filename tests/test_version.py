"""The version has one source, ``structuregs.__version__``, which pyproject reads (dynamic)."""

import re
from pathlib import Path

import pytest

import structuregs

tomllib = pytest.importorskip("tomllib")  # Python 3.11+

REPO = Path(__file__).resolve().parents[1]


def test_pyproject_takes_the_version_from_the_package():
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert "version" not in cfg["project"] and "version" in cfg["project"]["dynamic"]
    assert cfg["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "structuregs.__version__"}
    from setuptools.config.pyprojecttoml import read_configuration

    assert (
        read_configuration(REPO / "pyproject.toml", expand=True)["project"]["version"]
        == structuregs.__version__
    )
    assert re.fullmatch(r"\d+\.\d+\.\d+", structuregs.__version__)


def test_changelog_has_the_current_version():
    assert f"## [{structuregs.__version__}]" in (REPO / "CHANGELOG.md").read_text()
