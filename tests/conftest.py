import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
ASSETS = SHARED / "assets"
PARTNET = ASSETS / "partnet"
PARTNET_OBJECTS = (
    sorted(p.name for p in PARTNET.iterdir() if (p / "mobility.urdf").is_file())
    if PARTNET.is_dir()
    else []
)
KITCHEN = ASSETS / "mjcf" / "gymrob_kitchen"


def _has_cuda() -> bool:
    try:
        import torch

        return torch.cuda.is_available()
    except Exception:
        return False


def pytest_collection_modifyitems(config, items):
    if _has_cuda():
        return
    skip = pytest.mark.skip(reason="needs CUDA")
    for item in items:
        if "gpu" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def partnet_dir() -> Path:
    if not PARTNET.is_dir():
        pytest.skip(f"shared assets not found at {PARTNET}")
    return PARTNET
