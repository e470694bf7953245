"""A long serial chain is a legal model: a good one passes every group, PyBullet included, and a
broken one fails with the rule that names its defect.

PyBullet drives a long chain's joints in spaced groups (at most 8 in series at once: 50 joints
at their velocity limits together spin the tip 50 times as fast, and no motor holds that), and
its explicit joint damping is judged by the eigenvalues of dt M^-1 B (a chain whose damping
is stiff for its inertia diverges as soon as it moves). Beyond 127 joints PyBullet loads the
body but cannot report its state: a warning, not a failure."""

from __future__ import annotations

import pytest

from sim_checks import CheckConfig, run_checks
from sim_checks.fixture_asset import chain_urdf_text, edit_xml, find

pytest.importorskip("pybullet")
CFG = {"duration": 0.5, "fk_samples": 2}


def _fails(rep):
    return [(r.name, r.subject, r.message) for r in rep.failures()]


def test_good_50_link_chain_passes_in_pybullet(tmp_path):
    urdf = tmp_path / "chain.urdf"
    urdf.write_text(chain_urdf_text(50))
    rep = run_checks(urdf, CheckConfig(**CFG))
    assert rep.exit_code == 0, _fails(rep)
    pos = rep.by_name("pybullet.position_control")
    assert [r.status for r in pos] == ["pass"] and "49 joints" in pos[0].message
    damping = rep.by_name("pybullet.damping")[0]
    assert damping.status == "pass" and damping.details["max_rate"] < 2.0
    fk = rep.by_name("yourdfpy.fk_agreement")[0]
    assert fk.status == "pass" and "pybullet" in fk.message


def test_chain_with_damping_too_stiff_for_pybullet_fails_the_damping_rule(tmp_path):
    """2e-3 N m s / rad on 4 cm links: the fastest damped motion's rate is 3.98 > 2 (seen in
    PyBullet: small random joint speeds grow to its 100 rad/s clamp within 40 steps). A house
    rule: it shows only with the motors off at PyBullet's default step."""
    urdf = tmp_path / "stiff.urdf"
    urdf.write_text(chain_urdf_text(50, damping=2e-3))
    rep = run_checks(urdf, CheckConfig(**CFG, skip=("mujoco", "yourdfpy"), strict=True))
    bad = [r for r in rep.failures() if r.name == "pybullet.damping"]
    assert bad, _fails(rep)
    assert max(r.details["rate"] for r in bad) == pytest.approx(3.98, abs=0.05)
    assert "explicit damping" in bad[0].message and "step PyBullet faster" in bad[0].message
    assert rep.by_name("pybullet.joint_info")[0].status == "pass"
    loose = run_checks(urdf, CheckConfig(**CFG, skip=("mujoco", "yourdfpy")))
    assert {r.status for r in loose.by_name("pybullet.damping")} == {"warn"}


def _weak_and_inverted(root):
    # joint_30's motor can barely move it (1e-5 N m against damping 5e-4: 0.02 rad/s at most)
    weak = find(root, "joint[@name='joint_30']/limit")
    assert weak.get("effort") == "5"
    weak.set("effort", "1e-5")
    # joint_41's limits swapped
    swapped = find(root, "joint[@name='joint_41']/limit")
    assert (swapped.get("lower"), swapped.get("upper")) == ("-0.5", "0.5")
    swapped.set("lower", "0.5")
    swapped.set("upper", "-0.5")


def test_chain_with_a_weak_and_an_inverted_joint_fails_on_those_joints(tmp_path):
    urdf = tmp_path / "broken.urdf"
    urdf.write_text(chain_urdf_text(50))
    edit_xml(urdf, _weak_and_inverted)
    rep = run_checks(urdf, CheckConfig(**CFG, skip=("mujoco.stability", "mujoco.reachability")))
    assert rep.exit_code == 1
    failed = {(r.name, r.subject) for r in rep.failures()}
    assert ("pybullet.position_control", "joint_30") in failed, _fails(rep)
    assert {r.subject for r in rep.failures() if r.name == "pybullet.position_control"} == {
        "joint_30"
    }, _fails(rep)
    assert ("static.joint_limits", "joint_41") in failed
    assert ("mujoco.model_matches", "joint_41") in failed


def _negative_masses_up_to_link_6(root):
    for i in range(7):
        find(root, f"link[@name='link_{i}']/inertial/mass").set("value", "-1")


def test_chain_beyond_pybullets_state_limit_warns(tmp_path):
    urdf = tmp_path / "chain130.urdf"
    urdf.write_text(chain_urdf_text(130))
    rep = run_checks(urdf, CheckConfig(**CFG, skip=("mujoco",)))
    assert rep.exit_code == 0, _fails(rep)
    load = rep.by_name("pybullet.load")[0]
    assert load.status == "warn" and "129-joint body" in load.message, load.message
    assert {r.status for r in rep.by_name("pybullet.position_control")} == {"skip"}
    # a broken copy still fails: the PyBullet limit does not hide the other groups
    edit_xml(urdf, _negative_masses_up_to_link_6)
    rep = run_checks(urdf, CheckConfig(**CFG, skip=("mujoco",)))
    assert ("static.inertial", "link_6") in {(r.name, r.subject) for r in rep.failures()}


def test_drive_groups_bound_the_joints_in_series():
    from sim_checks._pybullet_worker import MAX_DRIVEN_IN_SERIES, drive_groups

    # a 20-joint serial chain (joint i on link i - 1), then two 5-joint legs on link 19
    joints = [{"index": i, "parent_index": i - 1} for i in range(20)]
    joints += [{"index": 20 + k, "parent_index": 19 if k in (0, 5) else 19 + k} for k in range(10)]
    groups = drive_groups(joints, joints)
    assert sorted(j["index"] for g in groups for j in g) == list(range(30))
    assert len(groups) == 4  # depth 25 -> ceil(25 / 8) groups
    parent = {j["index"]: j["parent_index"] for j in joints}
    for g in groups:
        members = {j["index"] for j in g}
        for j in members:  # count the group's joints on the path from the root to j
            n, k = 1, parent[j]
            while k >= 0:
                n += k in members
                k = parent[k]
            assert n <= MAX_DRIVEN_IN_SERIES
    # an arm of 7 joints and a 2-finger gripper: one group, everything at once
    arm = [{"index": i, "parent_index": i - 1} for i in range(7)]
    arm += [{"index": 7, "parent_index": 6}, {"index": 8, "parent_index": 6}]
    assert len(drive_groups(arm, arm)) == 1
