"""Third-party assets: the gymrob kitchen MJCF items pass with no false alarm; raw PartNet URDFs
are reported (no inertials or effort limits: house rules, failed under --strict; their
collisions are concave visual meshes, so findings are expected)."""

from __future__ import annotations

from pathlib import Path

import pytest

from sim_checks import CheckConfig, run_checks

KITCHEN_ITEMS = ("microwave", "hingecabinet", "slidecabinet")  # wrappers made by kitchen_copy
PARTNET = Path(__file__).resolve().parents[3] / "shared" / "assets" / "partnet"
PARTNET_OBJECTS = (
    sorted(p.name for p in PARTNET.iterdir() if (p / "mobility.urdf").is_file())
    if PARTNET.is_dir()
    else []
)


@pytest.mark.parametrize("item", KITCHEN_ITEMS)
def test_kitchen_item_passes_without_false_alarm(kitchen_copy, item):
    report = run_checks(kitchen_copy / f"wrap_{item}.xml", CheckConfig(seed=3))
    assert report.exit_code == 0, [(r.name, r.subject, r.message) for r in report.failures()]
    assert [r for r in report.results if r.status == "warn"] == []
    ran = {r.name for r in report.results if r.status == "pass"}
    # every MuJoCo rule really ran on the item
    for rule in (
        "mujoco.compile",
        "mujoco.model_matches",
        "mujoco.rest_penetration",
        "mujoco.limit_penetration",
        "mujoco.reachability",
        "mujoco.stability",
    ):
        assert rule in ran, rule
    reach = report.by_name("mujoco.reachability")[0].details["pushes"]
    n_joints = {"microwave": 1, "hingecabinet": 2, "slidecabinet": 1}[item]
    assert len(reach) == 2 * n_joints
    for push in reach:
        assert abs(push["final"] - push["target"]) <= push["reach_tol"]


def test_kitchen_env_model_is_reported_as_not_loadable_here(kitchen_copy):
    # kitchen_env_model.xml includes ../franka_assets, which is not shipped: a clean exit 2
    # or a failed compile, never a crash
    report = run_checks(kitchen_copy / "kitchen_env_model.xml", CheckConfig(skip=("pybullet",)))
    assert report.exit_code == 2
    assert "franka_assets" in report.load_error


@pytest.mark.parametrize("obj", PARTNET_OBJECTS)
def test_raw_partnet_urdf_is_reported(obj):
    """Report, do not assert a pass: PartNet URDFs have no <inertial> and no effort/velocity,
    and their collisions are the concave visual meshes."""
    report = run_checks(PARTNET / obj / "mobility.urdf", CheckConfig(duration=1.0, fk_samples=3))
    print(f"\n{obj}: exit {report.exit_code}, counts {report.counts()}")
    for r in report.failures():
        print(f"  FAIL {r.name}[{r.subject}]: {r.message[:160]}")
    # by default the missing values are warnings; flat or concave collision meshes still fail
    # where they are (most objects)
    assert report.exit_code in (0, 1)
    strict = run_checks(
        PARTNET / obj / "mobility.urdf",
        CheckConfig(strict=True, skip=("mujoco", "pybullet", "yourdfpy")),
    )
    assert strict.exit_code == 1 and "static.effort_velocity" in {r.name for r in strict.failures()}
    # the known PartNet gaps are found and named: missing effort/velocity and <inertial> are
    # house rules (PyBullet and MuJoCo supply defaults), so they warn by default
    warns = {(r.name, r.subject) for r in report.results if r.status == "warn"}
    movable = [s for name, s in warns if name == "static.effort_velocity"]
    assert movable and all(s.startswith("joint_") for s in movable)
    assert any(name == "static.inertial" and subj.startswith("link_") for name, subj in warns)
    assert ("yourdfpy.validate", "") in warns
    # every group produced results
    assert {r.group for r in report.results} >= {"static", "mujoco", "pybullet", "yourdfpy"}
