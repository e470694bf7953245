"""The checker on the community's own models: well-known models that ship in PyPI packages
(pybullet_data, installed with pybullet; gymnasium's and dm_control's MJCF files, copied into
tests/sim_checks/data/community with their licenses) pass, the known defects among them are
caught by the right rule, and a broken copy of a good model fails with the right rule.

A representative subset; benchmarks/check_corpus.py runs the whole corpus."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from sim_checks import CheckConfig, run_checks

DATA = Path(__file__).parent / "data" / "community"
CFG = {"duration": 1.0, "fk_samples": 3}


def _pybullet_data() -> Path:
    pybullet_data = pytest.importorskip("pybullet_data")
    return Path(pybullet_data.getDataPath())


GOOD_MJCF = [
    "gymnasium/hopper.xml",  # slide + hinge root, unlimited, actuated
    "gymnasium/ant.xml",  # free root, floor contact at the limits
    "gymnasium/humanoid.xml",  # several joints per body, feet meeting at hip limits
    "dm_control/cartpole.xml",  # sliding root, unactuated hinge, includes
    "dm_control/finger.xml",  # soft limits, a free-spinning hinge
    "dm_control/humanoid_CMU.xml",  # 56 hinges, unnamed bodies
]
GOOD_URDF = [
    "r2d2.urdf",  # a head welded on a world-welded base overlapping it (MuJoCo-only contact)
    "kuka_iiwa/model.urdf",
    "duck_vhacd.urdf",  # <?xml version="0.0" ?>
    "humanoid/humanoid.urdf",  # a trailing NUL byte, PyBullet's <capsule>
]
# (model, rule that must fail): real defects shipped in pybullet_data
DEFECTS = [
    ("xarm/xarm6_robot.urdf", "static.inertial"),  # triangle inequality; package:// meshes
    ("husky/husky.urdf", "static.number_syntax"),  # unexpanded xacro $(optenv ...)
    ("racecar/racecar_differential.urdf", "static.number_syntax"),  # 4-number mesh scale
    ("pr2_gripper.urdf", "mujoco.rest_penetration"),  # fingertips 10 mm into each other
]


def _failures(rep):
    return [(r.name, r.subject, r.message) for r in rep.failures()]


@pytest.mark.parametrize("model", GOOD_MJCF)
def test_good_community_mjcf_passes(model):
    rep = run_checks(DATA / model, CheckConfig(**CFG))
    assert rep.exit_code == 0, _failures(rep)
    ran = {r.name for r in rep.results if r.status == "pass"}
    assert {"mujoco.compile", "mujoco.model_matches", "mujoco.stability"} <= ran
    assert rep.seconds < 60  # acceptance bound is 20 s on 2 idle cores; CI machines are busy


@pytest.mark.parametrize("model", GOOD_URDF)
def test_good_pybullet_data_urdf_passes(model):
    rep = run_checks(_pybullet_data() / model, CheckConfig(**CFG))
    assert rep.exit_code == 0, _failures(rep)
    assert rep.by_name("pybullet.load")[0].status in ("pass", "warn")
    assert rep.by_name("mujoco.compile")[0].status == "pass"


@pytest.mark.parametrize("model,rule", DEFECTS, ids=[d[0] for d in DEFECTS])
def test_real_defect_is_caught_by_its_rule(model, rule):
    rep = run_checks(_pybullet_data() / model, CheckConfig(**CFG, skip=("pybullet",)))
    assert rep.exit_code == 1
    assert rule in {r.name for r in rep.failures()}, _failures(rep)


def _copy(src: Path, dst_dir: Path) -> Path:
    dst = dst_dir / src.name
    shutil.copytree(src.parent, dst_dir, dirs_exist_ok=True)
    return dst


def test_broken_copies_of_good_models_fail_with_the_right_rule(tmp_path):
    # NaN in an MJCF joint axis: rejected before any simulator sees it
    hopper = _copy(DATA / "gymnasium" / "hopper.xml", tmp_path / "nan")
    text = hopper.read_text()
    hopper.write_text(text.replace('axis="0 -1 0"', 'axis="nan -1 0"', 1))
    rep = run_checks(hopper, CheckConfig(**CFG))
    failed = {r.name for r in rep.failures()}
    assert "static.finite_numbers" in failed, _failures(rep)
    assert failed <= {"static.finite_numbers", "static.joint_axes"}, _failures(rep)
    assert rep.by_name("mujoco.compile")[0].status == "skip"

    # an inertia that breaks the triangle inequality, and an unexpanded xacro expression
    cartpole = (_pybullet_data() / "cartpole.urdf").read_text()
    cart = list(re.finditer(r'<inertia ixx="[^"]*"', cartpole))[-1]  # the pole's: it moves
    bad = tmp_path / "cartpole_inertia.urdf"
    bad.write_text(cartpole[: cart.start()] + '<inertia ixx="10"' + cartpole[cart.end() :])
    rep = run_checks(bad, CheckConfig(**CFG, skip=("pybullet",)))
    assert "static.inertial" in {r.name for r in rep.failures()}, _failures(rep)
    assert any("triangle inequality" in r.message for r in rep.failures())

    bad = tmp_path / "cartpole_xacro.urdf"
    bad.write_text(cartpole.replace('velocity="5"', 'velocity="$(arg max_speed)"', 1))
    rep = run_checks(bad, CheckConfig(**CFG))
    fails = [r for r in rep.failures() if r.name == "static.number_syntax"]
    assert fails and "xacro" in fails[0].message, _failures(rep)


# Small models of the three false-alarm kinds robot packages showed, each beside a true defect
# of the same shape that must still fail (tests/sim_checks/data/false_alarms).
FALSE_ALARMS = DATA.parent / "false_alarms"
GOOD_LOOKALIKES = [
    "massless_frames.xml",  # massless bodies without a joint, welded to a moving link
    "coupled_fingers.xml",  # joints coupled by a limited, sprung tendon and a joint equality
    "arm_servos.xml",  # stiff position servos on an arm without its gripper
    "arm_no_gripper.xml",  # the arm unactuated: it falls and swings (rest_drift warns)
]
TRUE_DEFECTS = [
    ("massless_jointed.xml", "mujoco.compile", "wrist_frame"),  # MuJoCo refuses it
    ("coupled_unreachable.xml", "mujoco.reachability", "a_j1"),
    ("coupled_unreachable.xml", "mujoco.reachability", "b_j1"),
    ("arm_servos_euler.xml", "mujoco.stability", ""),  # diverges under its own servos
]


@pytest.mark.parametrize("model", GOOD_LOOKALIKES)
def test_false_alarm_kinds_pass(model):
    rep = run_checks(FALSE_ALARMS / model, CheckConfig(**CFG))
    assert rep.exit_code == 0, _failures(rep)
    assert {"mujoco.model_matches", "mujoco.reachability", "mujoco.stability"} <= {
        r.name for r in rep.results if r.status == "pass"
    }
    if model == "arm_no_gripper.xml":  # it swings: a house rule warns on each joint that does
        drift = rep.by_name("mujoco.rest_drift")
        assert {r.subject for r in drift} == {"shoulder", "elbow", "wrist_pitch"}
        assert all(r.status == "warn" for r in drift)


@pytest.mark.parametrize("model", sorted({m for m, _, _ in TRUE_DEFECTS}))
def test_true_defects_of_the_same_shape_fail(model):
    rep = run_checks(FALSE_ALARMS / model, CheckConfig(**CFG))
    assert rep.exit_code == 1
    failed = [(r.name, r.subject, r.message) for r in rep.failures()]
    for m_, rule, subject in TRUE_DEFECTS:
        if m_ == model:  # the rule names the joint or body
            assert any(n == rule and subject in s + msg for n, s, msg in failed), failed
    # the coupled joints that can reach their limits are not blamed
    assert not any(s in ("a_j2", "b_j2") for _, s, _ in failed)
