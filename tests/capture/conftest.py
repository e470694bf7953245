import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="session", autouse=True)
def capture_cache(tmp_path_factory):
    """A private asset cache for this test run: conversions are tested from scratch, and the
    user's ~/.cache is left alone."""
    old = os.environ.get("STRUCTUREGS_CACHE")
    path = tmp_path_factory.mktemp("structuregs_cache")
    os.environ["STRUCTUREGS_CACHE"] = str(path)
    yield Path(path)
    if old is None:
        os.environ.pop("STRUCTUREGS_CACHE", None)
    else:
        os.environ["STRUCTUREGS_CACHE"] = old
