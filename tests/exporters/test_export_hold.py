"""Passive joints get the friction that holds their part: the demo drawer, whose fitted axis
tilts 0.26 deg, stays shut for 2 s under gravity in MuJoCo and PyBullet; without it, it slides."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from _export_helpers import box_link

from exporters.asset import ArticulatedAsset, Joint, JointLimits
from exporters.demo_assets import builtin_asset
from exporters.dynamics import GRAVITY, HoldConfig, apply_hold_dynamics
from exporters.writer import write_asset
from sim_checks.config import CheckConfig
from sim_checks.mujoco_drift import check_rest_drift, rest_drift

TILT = 0.26  # deg, the demo drawer's fitted axis


@pytest.fixture(scope="module")
def drawers(tmp_path_factory):
    root = tmp_path_factory.mktemp("hold")
    held = write_asset(builtin_asset("drawer", TILT), root / "held")
    loose = write_asset(
        builtin_asset("drawer", TILT, hold=HoldConfig(enabled=False)), root / "loose"
    )
    return held, loose


def _drift(path) -> float:
    m = mujoco.MjModel.from_xml_path(str(path))
    return max(rest_drift(m)[0].values())


def test_demo_drawer_holds_still_in_mujoco(drawers):
    held, loose = drawers
    urdf = held.urdf.read_text()
    assert 'friction="0"' not in urdf and "<dynamics damping=" in urdf
    assert 'frictionloss="0"' not in held.mjcf.read_text()
    for path in (held.mjcf, held.urdf):
        assert _drift(path) < 1e-3
    assert _drift(loose.mjcf) > 0.02  # about 87 mm without friction
    m = mujoco.MjModel.from_xml_path(str(loose.mjcf))
    res = check_rest_drift(m, CheckConfig(strict=True))
    assert res[0].status == "fail" and res[0].subject == "drawer_slide" and "mm" in res[0].message
    assert check_rest_drift(m, CheckConfig())[0].status == "warn"  # a house rule by default


def test_demo_drawer_holds_still_in_pybullet(drawers):
    from sim_checks.runner import run_checks

    held, loose = drawers
    skip = ("static", "mujoco", "yourdfpy", "expect", "consistency")
    cfg = CheckConfig(skip=skip, strict=True, duration=0.5)
    ok = run_checks(held.urdf, cfg).by_name("pybullet.rest_drift")
    assert ok and ok[0].status == "pass"
    bad = run_checks(loose.urdf, cfg).by_name("pybullet.rest_drift")
    assert bad and bad[0].status == "fail" and bad[0].details["drift"] > 1e-3


def _door(axis, kind: str = "revolute") -> ArticulatedAsset:
    """A 0.02 x 0.4 x 0.6 m door whose frame is its hinge line at x = y = 0 (com 0.2 m off)."""
    base = box_link("base", (0.3, 0.3, 0.3), (0.0, 0.0, 0.15))
    door = box_link("door", (0.02, 0.4, 0.6), (0.0, 0.2, 0.3))
    j = Joint("j", kind, "base", "door", np.eye(4), np.asarray(axis, float), JointLimits(0, 1))
    return ArticulatedAsset("a", [base, door], [j])


def test_friction_is_sized_from_mass_and_tilt():
    # a vertical slide carries the whole weight
    lift = _door([0, 0, 1], "prismatic")
    info = apply_hold_dynamics(lift, HoldConfig(safety=2.0))["j"]
    m = lift.link("door").mass
    assert lift.joints[0].dynamics.friction == pytest.approx(2.0 * m * GRAVITY)
    assert info["mass"] == pytest.approx(m)
    # a level door on a vertical hinge: only the tilt margin, m g d sin(1 deg)
    door = _door([0, 0, 1])
    apply_hold_dynamics(door, HoldConfig(safety=2.0, min_tilt_deg=1.0))
    d = 0.2  # com 0.2 m from the hinge line
    want = 2.0 * m * GRAVITY * d * np.sin(np.radians(1.0))
    assert door.joints[0].dynamics.friction == pytest.approx(want, rel=1e-6)
    # an axis that tilts more than the margin needs more
    tilted = _door([np.sin(np.radians(3.0)), 0, np.cos(np.radians(3.0))])
    apply_hold_dynamics(tilted, HoldConfig(safety=2.0, min_tilt_deg=1.0))
    assert tilted.joints[0].dynamics.friction > 2.5 * want
    off = _door([0, 0, 1])
    assert apply_hold_dynamics(off, HoldConfig(enabled=False)) == {}
    assert off.joints[0].dynamics.friction == 0.0
