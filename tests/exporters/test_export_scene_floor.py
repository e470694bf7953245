"""The scene floor lies under every pose of the joints' range (the oven case), and
``mujoco.scene_floor`` catches a floor under the rest pose only."""

from __future__ import annotations

import re

import mujoco
import numpy as np
from _export_helpers import box_link

from exporters.asset import ArticulatedAsset, Joint, JointLimits
from exporters.poses import lowest_point, range_poses
from exporters.writer import write_asset
from sim_checks.config import CheckConfig
from sim_checks.mujoco_scene import check_scene_floor

DOOR_T = 0.04  # door thickness: how far its outer face goes below the hinge when open
OPEN = 1.5708


def oven() -> ArticulatedAsset:
    """A cabinet on z = 0 with a door hinged at its inner bottom edge (like an oven's): opened
    to 90 deg, the door's outer face is DOOR_T below the cabinet's bottom."""
    body = box_link("body", (0.5, 0.5, 0.5), (0.0, 0.0, 0.25))
    # door frame at the hinge (inner bottom edge), door box in front of the cabinet face
    door = box_link("door", (DOOR_T, 0.48, 0.45), (DOOR_T / 2, 0.0, 0.225))
    origin = np.eye(4)
    origin[:3, 3] = (0.252, 0.0, 0.0)
    hinge = Joint(
        "door_hinge", "revolute", "body", "door", origin, np.array([0.0, 1.0, 0.0]),
        JointLimits(0.0, OPEN, effort=50.0, velocity=2.0),
    )  # fmt: skip
    return ArticulatedAsset("oven", [body, door], [hinge])


def _open_door(scene, seconds: float = 2.0) -> float:
    m = mujoco.MjModel.from_xml_path(str(scene))
    d = mujoco.MjData(m)
    dof = m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "door_hinge")]
    for _ in range(int(seconds / m.opt.timestep)):
        d.qfrc_applied[dof] = 30.0  # pushes the door open, gravity helps past upright
        mujoco.mj_step(m, d)
    return float(d.qpos[m.jnt_qposadr[0]])


def test_oven_door_opens_to_its_limit_in_the_scene(tmp_path):
    asset = oven()
    assert lowest_point(asset, range_poses(asset)[:1]) == np.float64(0.0)  # rest: cabinet bottom
    floor = lowest_point(asset)
    assert abs(floor + DOOR_T) < 1e-5  # open door's outer face
    res = write_asset(asset, tmp_path / "oven")
    q = _open_door(res.scene)
    assert abs(q - OPEN) < 0.02, f"door stopped at {q:.3f} of {OPEN} rad"
    assert check_scene_floor(res.scene, CheckConfig())[0].status == "pass"

    # the floor of old: under the rest pose only; the door stops short and the rule says so
    text = res.scene.read_text()
    rest_floor = re.sub(r'name="floor" pos="0 0 [^"]+"', 'name="floor" pos="0 0 0"', text)
    assert rest_floor != text
    bad = tmp_path / "oven" / "scene_rest_floor.xml"
    bad.write_text(rest_floor)
    q = _open_door(bad)
    assert q < OPEN - 0.1
    fails = [r for r in check_scene_floor(bad, CheckConfig()) if r.status == "fail"]
    assert fails and fails[0].subject == "door_hinge"
    assert "upper limit" in fails[0].message and "40.0 mm into" in fails[0].message


def test_check_of_a_folder_judges_its_scene(tmp_path):
    from sim_checks.runner import run_checks

    res = write_asset(oven(), tmp_path / "oven")
    text = res.scene.read_text()
    res.scene.write_text(re.sub(r'name="floor" pos="0 0 [^"]+"', 'name="floor" pos="0 0 0"', text))
    cfg = CheckConfig(skip=("pybullet", "yourdfpy", "consistency", "mujoco.stability"))
    report = run_checks(res.out_dir, cfg)
    floor = [r for r in report.results if r.name == "mujoco.scene_floor"]
    assert floor and floor[0].status == "fail" and floor[0].model == "scene.xml"
    assert report.exit_code == 1
