"""An MJCF body welded to the world against its own child: MuJoCo collides the pair only because
its parent filter skips bodies welded to the world; PyBullet reads such a root as a floating
base and never collides a parent with its child. The overlap is a house rule (warn; fail under
--strict); two moving children of the welded body in each other, or a model that disables the
parent filter, still fail by default."""

from __future__ import annotations

from pathlib import Path

import pytest

from sim_checks import CheckConfig, run_checks

CFG = {"duration": 0.5, "fk_samples": 2}


def _humanoid() -> Path:
    pybullet_data = pytest.importorskip("pybullet_data")
    return Path(pybullet_data.getDataPath()) / "mjcf" / "humanoid_symmetric_no_ground.xml"


def test_pybullet_floats_the_jointless_torso_and_never_collides_it_with_its_arm():
    """What PyBullet does with pybullet_data's humanoid (torso without a free joint)."""
    p = pytest.importorskip("pybullet")
    cid = p.connect(p.DIRECT)
    try:
        (body,) = p.loadMJCF(str(_humanoid()), physicsClientId=cid)
        info = [
            p.getJointInfo(body, j, physicsClientId=cid)
            for j in range(p.getNumJoints(body, physicsClientId=cid))
        ]
        joints = {ji[1].decode(): ji[0] for ji in info}
        links = {ji[12].decode(): ji[0] for ji in info}  # the geoms' link of each MJCF body
        # at right_shoulder1's upper limit MuJoCo finds the torso 31.7 mm into the upper arm
        p.resetJointState(body, joints["right_shoulder1"], 1.0472, physicsClientId=cid)
        p.performCollisionDetection(physicsClientId=cid)
        assert p.getContactPoints(body, body, physicsClientId=cid) == ()
        closest = p.getClosestPoints(
            body, body, 0.0, -1, links["right_upper_arm"], physicsClientId=cid
        )
        assert min(c[8] for c in closest) < -0.01  # the geometry does overlap
        z0 = p.getBasePositionAndOrientation(body, physicsClientId=cid)[0][2]
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        for _ in range(120):
            p.stepSimulation(physicsClientId=cid)
        z1 = p.getBasePositionAndOrientation(body, physicsClientId=cid)[0][2]
        assert z0 - z1 > 0.2  # a floating base: the torso falls
    finally:
        p.disconnect(cid)


def test_pybullet_data_humanoid_passes_with_the_weld_as_a_house_rule():
    rep = run_checks(_humanoid(), CheckConfig(**CFG))
    assert rep.exit_code == 0, [(r.name, r.subject, r.message) for r in rep.failures()]
    warned = {(r.name, r.subject): r.message for r in rep.results if r.status == "warn"}
    msg = warned[("mujoco.limit_penetration", "right_shoulder1")]
    assert "welded to the world" in msg and '<exclude body1="torso"' in msg, msg
    assert ("mujoco.reachability", "abdomen_y") in warned

    strict = run_checks(_humanoid(), CheckConfig(**CFG, strict=True, skip=("mujoco.stability",)))
    failed = {(r.name, r.subject) for r in strict.failures()}
    assert {
        ("mujoco.limit_penetration", "right_shoulder1"),
        ("mujoco.reachability", "abdomen_y"),
    } <= failed, failed


# base welded to the world; an arm hinged on it and a hand hinged on the arm. At the arm's
# upper limit the arm's capsule enters the base box. {extra}: more bodies on the base.
WELDED = """<mujoco model="welded">
  <compiler angle="radian"/>
  {flag}
  <worldbody>
    <body name="base">
      <geom name="base_box" type="box" size="0.1 0.1 0.1"/>
      <body name="arm" pos="0.15 0 0">
        <joint name="shoulder" type="hinge" axis="0 1 0" range="{arm_range}"/>
        <geom name="arm_geom" type="capsule" fromto="0 0 0 0.3 0 0" size="0.02"/>
        <body name="hand" pos="0.3 0 0">
          <joint name="wrist" type="hinge" axis="0 1 0" range="{hand_range}"/>
          <geom name="hand_geom" type="capsule" fromto="0 0 0 0.4 0 0" size="0.02"/>
        </body>
      </body>
      {extra}
    </body>
  </worldbody>
</mujoco>
"""


def _welded(
    tmp_path: Path,
    flag: str = "",
    arm_range: str = "-0.3 0.3",
    hand_range: str = "-0.3 0.3",
    extra: str = "",
) -> Path:
    path = tmp_path / "welded.xml"
    path.write_text(
        WELDED.format(flag=flag, arm_range=arm_range, hand_range=hand_range, extra=extra)
    )
    return path


def _limit_statuses(rep) -> dict[str, str]:
    return {
        r.subject: r.status
        for r in rep.by_name("mujoco.limit_penetration")
        if not r.subject.startswith("all@")
    }


def test_welded_body_against_its_child_warns(tmp_path):
    rep = run_checks(_welded(tmp_path, arm_range="-0.3 2.6"), CheckConfig(**CFG))
    assert _limit_statuses(rep) == {"shoulder": "warn"}, rep.by_name("mujoco.limit_penetration")
    assert rep.exit_code == 0, [(r.name, r.subject, r.message) for r in rep.failures()]


def test_two_children_of_the_welded_body_in_each_other_fail(tmp_path):
    # a second arm on the base whose capsule crosses the first arm's at rest
    extra = (
        '<body name="arm2" pos="0.25 0 -0.1"><joint name="shoulder2" type="hinge" '
        'axis="0 1 0" range="-0.3 0.3"/><geom name="arm2_geom" type="capsule" '
        'fromto="0 0 0 0 0 0.2" size="0.02"/></body>'
    )
    rep = run_checks(_welded(tmp_path, extra=extra), CheckConfig(**CFG))
    rest = rep.by_name("mujoco.rest_penetration")
    assert [r.status for r in rest] == ["fail"], rest
    assert "arm2" in rest[0].message and "welded" not in rest[0].message, rest[0].message
    assert rep.exit_code == 1


def test_parent_filter_disabled_makes_the_child_overlap_a_defect(tmp_path):
    path = _welded(
        tmp_path, flag='<option><flag filterparent="disable"/></option>', arm_range="-0.3 2.6"
    )
    rep = run_checks(path, CheckConfig(**CFG))
    assert _limit_statuses(rep).get("shoulder") == "fail", rep.by_name("mujoco.limit_penetration")
