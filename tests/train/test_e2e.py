"""End to end: render a capture of a known asset, fit it with the quick preset, check the joints.

Slow (minutes each on 2 CPU cores): run with ``pytest -m slow tests/train/test_e2e.py``.
"""

import time
from pathlib import Path

import pytest

from helpers.joint_eval import joint_errors, joints_ok

VIEWS = 40
SIZE = 160  # rendered size; the quick preset crops around the object and trains at 80 px


def _fit(asset: str, tmp_path: Path, num_parts=None, depth=False):
    from dataclasses import replace

    from structuregs.capture.io import read_capture
    from structuregs.capture.render import RenderConfig, render_capture
    from structuregs.train.config import preset
    from structuregs.train.trainer import fit_capture

    cap_dir = render_capture(
        asset,
        tmp_path / "cap",
        RenderConfig(views=VIEWS, width=SIZE, height=SIZE, progress=False, depth=depth),
    )
    cap = read_capture(cap_dir)
    cfg = replace(preset("quick"), device="cpu", num_parts=num_parts)
    t = time.time()
    fit = fit_capture(cap, cfg, tmp_path / "fit")
    seconds = time.time() - t
    rows = joint_errors(fit, cap.gt)
    print(f"{asset}: {seconds:.0f} s", *rows, sep="\n  ")
    return rows


@pytest.mark.slow
@pytest.mark.parametrize("asset", ["builtin:drawer", "builtin:lid_box"])
def test_quick_preset_recovers_builtin_joints(asset, tmp_path):
    rows = _fit(asset, tmp_path, num_parts=2)
    assert len(rows) == 1
    assert joints_ok(rows), rows


@pytest.fixture(scope="module")
def storage_40147_rows(tmp_path_factory, partnet_dir):
    """Door + drawer, rendered with depth: the init separates the parts and measures both
    motions on the depth points (structuregs.model.motion_init)."""
    return _fit(
        str(partnet_dir / "sapien_storage_40147"),
        tmp_path_factory.mktemp("pn40147"),
        num_parts=3,
        depth=True,
    )


@pytest.mark.slow
def test_quick_preset_on_partnet_storage_40147(storage_40147_rows):
    """Acceptance bounds: types, axis < 2 deg, pivot < 2 cm, travel/angle < 5 % (at 80 px,
    about 1.7 cm per pixel on this cabinet; the depth-point motions start within 3 mm)."""
    rows = storage_40147_rows
    assert len(rows) == 2 and all(r["type_ok"] for r in rows), rows
    assert joints_ok(rows), rows
