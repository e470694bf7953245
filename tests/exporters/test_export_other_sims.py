"""Our exports in SAPIEN 3 (physics only) and Drake, loaded as their users load them: joint types
and limits read back as written, and passive parts left at rest under gravity stay there once the
URDF joint friction is applied the way each simulator can (``sim_checks.other_sims``). Skipped
when the simulators are not installed (``pip install 'structuregs[sims]'``)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from _export_helpers import TEST_COLLISION

from exporters.demo_assets import builtin_asset
from exporters.writer import write_asset
from sim_checks.other_sims import urdf_joint_friction

PARTNET = Path(__file__).resolve().parents[2].parent / "shared" / "assets" / "partnet"
LIMIT_TOL = 1e-6  # SAPIEN keeps limits in float32
HELD_M = 1e-3  # a drawer left shut moves less than 1 mm in 2 s
HELD_RAD = 0.5 * 3.141592653589793 / 180  # a lever or door less than 0.5 deg


@pytest.fixture(scope="module")
def drawer(tmp_path_factory):
    return write_asset(
        builtin_asset("drawer", axis_tilt_deg=0.26), tmp_path_factory.mktemp("d") / "a"
    )


@pytest.fixture(scope="module")
def stapler(tmp_path_factory):
    """PartNet's stapler converted: a 35 kg arm held open by its joint friction alone (the hull
    settings of test_export_cli's stapler, so the two share CoACD's cache)."""
    from exporters.collision import PRESETS
    from exporters.convert import ConvertConfig, convert

    src = PARTNET / "gensim2_stapler_press_103099" / "mobility.urdf"
    if not src.is_file():
        pytest.skip(f"{src} not found")
    cfg = ConvertConfig(collision=dataclasses.replace(PRESETS["quick"], max_convex_hull=4))
    _, res, _ = convert(src, tmp_path_factory.mktemp("s") / "stapler", cfg)
    return res


def _expected(asset_dir: Path) -> dict:
    return json.loads((asset_dir / "expected_limits.json").read_text())["joints"]


def _same_joints(got: dict, want: dict) -> None:
    assert set(got) == set(want)
    for name, w in want.items():
        g = got[name]
        assert g["type"] == w["type"], (name, g, w)
        assert abs(g["lower"] - w["lower"]) < LIMIT_TOL * max(1.0, abs(w["lower"])), (name, g)
        assert abs(g["upper"] - w["upper"]) < LIMIT_TOL * max(1.0, abs(w["upper"])), (name, g)


def test_urdf_joint_friction_reads_what_the_export_wrote(drawer, tmp_path):
    got = urdf_joint_friction(drawer.urdf)
    want = builtin_asset("drawer", axis_tilt_deg=0.26).joint("drawer_slide").dynamics.friction
    assert set(got) == {"drawer_slide"}
    assert got["drawer_slide"] == pytest.approx(want, rel=1e-8)
    bad = tmp_path / "bad.urdf"
    bad.write_text(
        '<robot name="r"><joint name="hinge" type="revolute">'
        '<dynamics friction="lots"/></joint></robot>'
    )
    with pytest.raises(ValueError, match=r"bad.urdf: joint 'hinge' .*not a number"):
        urdf_joint_friction(bad)


def test_sapien_loads_the_drawer_and_it_stays_shut(drawer):
    pytest.importorskip("sapien")
    from sim_checks.other_sims import load_sapien

    res = load_sapien(drawer.urdf)
    _same_joints(res["joints"], _expected(drawer.out_dir))
    assert res["joint_friction"] == "drive"
    assert res["drift"]["drawer_slide"] < HELD_M


def test_drake_loads_the_drawer_and_it_stays_shut(drawer):
    pytest.importorskip("pydrake")
    from sim_checks.other_sims import load_drake

    res = load_drake(drawer.urdf)
    _same_joints(res["joints"], _expected(drawer.out_dir))
    assert res["drift"]["drawer_slide"] < HELD_M


def test_drake_alone_ignores_the_urdf_joint_friction(drawer):
    """Why load_drake adds the friction actuators: MultibodyPlant has no joint friction, and
    the damping alone lets the drawer slide open."""
    pytest.importorskip("pydrake")
    from sim_checks.other_sims import load_drake

    assert load_drake(drawer.urdf, joint_friction=False)["drift"]["drawer_slide"] > 10 * HELD_M


def _loads_and_holds(res) -> None:
    """``res`` (an export) in SAPIEN and Drake: joints as written, every passive joint held."""
    pytest.importorskip("sapien")
    pytest.importorskip("pydrake")
    from sim_checks.other_sims import load_drake, load_sapien

    assert "<material" not in res.urdf.read_text()
    want = _expected(res.out_dir)
    for load in (load_sapien, load_drake):
        got = load(res.urdf)
        _same_joints(got["joints"], want)
        for name, drift in got["drift"].items():
            held = HELD_M if want[name]["type"] == "prismatic" else HELD_RAD
            assert drift < held, (got["simulator"], name, drift)


def test_converted_partnet_stapler_holds_in_sapien_and_drake(stapler):
    """Joint types and limits read back, and the arm, which falls 18 deg to its limit when the
    file is loaded as is (SAPIEN and Drake drop URDF joint friction), stays open."""
    _loads_and_holds(stapler)
    from sim_checks.other_sims import load_sapien

    assert max(load_sapien(stapler.urdf, joint_friction=False)["drift"].values()) > 10 * HELD_RAD


@pytest.mark.slow
@pytest.mark.parametrize("obj", ["gensim2_microwave_7304", "sapien_storage_40147"])
def test_converted_partnet_loads_in_sapien_and_drake(obj, tmp_path):
    from exporters.convert import ConvertConfig, convert

    src = PARTNET / obj / "mobility.urdf"
    if not src.is_file():
        pytest.skip(f"{src} not found")
    cfg = ConvertConfig(collision=dataclasses.replace(TEST_COLLISION, max_convex_hull=2))
    _, res, _ = convert(src, tmp_path / obj, cfg)
    _loads_and_holds(res)


def _sim_loaders():
    import importlib.util

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "sim_loaders.py"
    spec = importlib.util.spec_from_file_location("sim_loaders", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_sim_loaders_reports_a_missing_simulator_in_one_line(drawer):
    import sys

    bench = _sim_loaders()
    script = bench._HEAD % "no_such_simulator_module" + "\nraise SystemExit(3)\n"
    with pytest.raises(bench.NotInstalled, match=r"no_such_simulator_module"):
        bench.script_run(script, drawer.urdf, [sys.executable], timeout=60)


def test_check_urdf_parses_the_drawer(drawer):
    import shutil

    if shutil.which("check_urdf") is None:
        pytest.skip("check_urdf (urdfdom) not installed")
    res = _sim_loaders().check_urdf_run(drawer.urdf)
    assert res["parsed"] == "parsed, 2 links in the tree"
