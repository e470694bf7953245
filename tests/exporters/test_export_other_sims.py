"""Our exports in SAPIEN 3 (physics only) and Drake, loaded as their users load them: joint types
and limits read back as written, and the demo drawer left at rest under gravity. Skipped when
the simulators are not installed (``pip install 'structuregs[sims]'``)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from _export_helpers import TEST_COLLISION

from exporters.demo_assets import builtin_asset
from exporters.writer import write_asset

PARTNET = Path(__file__).resolve().parents[2].parent / "shared" / "assets" / "partnet"
LIMIT_TOL = 1e-6  # SAPIEN keeps limits in float32


@pytest.fixture(scope="module")
def drawer(tmp_path_factory):
    return write_asset(
        builtin_asset("drawer", axis_tilt_deg=0.26), tmp_path_factory.mktemp("d") / "a"
    )


def _expected(asset_dir: Path) -> dict:
    return json.loads((asset_dir / "expected_limits.json").read_text())["joints"]


def _same_joints(got: dict, want: dict) -> None:
    assert set(got) == set(want)
    for name, w in want.items():
        g = got[name]
        assert g["type"] == w["type"], (name, g, w)
        assert abs(g["lower"] - w["lower"]) < LIMIT_TOL * max(1.0, abs(w["lower"])), (name, g)
        assert abs(g["upper"] - w["upper"]) < LIMIT_TOL * max(1.0, abs(w["upper"])), (name, g)


def test_sapien_loads_the_drawer_and_it_stays_shut(drawer):
    pytest.importorskip("sapien")
    from sim_checks.other_sims import load_sapien

    res = load_sapien(drawer.urdf)
    _same_joints(res["joints"], _expected(drawer.out_dir))
    assert res["drift"]["drawer_slide"] < 1e-3


def test_drake_loads_the_drawer(drawer):
    pytest.importorskip("pydrake")
    from sim_checks.other_sims import load_drake

    res = load_drake(drawer.urdf)
    _same_joints(res["joints"], _expected(drawer.out_dir))


@pytest.mark.xfail(
    strict=True,
    reason="Drake's MultibodyPlant ignores URDF joint friction (it warns so): the damping alone "
    "slows the drawer (50 mm in 2 s instead of 87 mm) but cannot hold it",
)
def test_drake_drawer_stays_shut(drawer):
    pytest.importorskip("pydrake")
    from sim_checks.other_sims import load_drake

    assert load_drake(drawer.urdf)["drift"]["drawer_slide"] < 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("obj", ["gensim2_microwave_7304", "sapien_storage_40147"])
def test_converted_partnet_loads_in_sapien_and_drake(obj, tmp_path):
    pytest.importorskip("sapien")
    pytest.importorskip("pydrake")
    from exporters.convert import ConvertConfig, convert
    from sim_checks.other_sims import load_drake, load_sapien

    src = PARTNET / obj / "mobility.urdf"
    if not src.is_file():
        pytest.skip(f"{src} not found")
    cfg = ConvertConfig(collision=dataclasses.replace(TEST_COLLISION, max_convex_hull=2))
    _, res, _ = convert(src, tmp_path / obj, cfg)
    assert "<material" not in res.urdf.read_text()
    want = _expected(res.out_dir)
    for load in (load_sapien, load_drake):
        _same_joints(load(res.urdf)["joints"], want)
