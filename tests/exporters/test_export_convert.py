"""`convert` on every PartNet-Mobility object in ../shared/assets: the written URDF and MJCF load in
MuJoCo (no warnings), PyBullet (subprocess) and yourdfpy, and keep the input's kinematics.

Hull counts and CoACD seconds per link are printed (run with -s) and recorded as JUnit
properties. CoACD results are cached, so only the first run on a machine pays for CoACD.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from _export_helpers import TEST_COLLISION

from exporters.convert import ConvertConfig, convert

# Same as tests/conftest.py (not importable from here under pytest's conftest handling).
PARTNET = Path(__file__).resolve().parents[2].parent / "shared" / "assets" / "partnet"
PARTNET_OBJECTS = (
    sorted(p.name for p in PARTNET.iterdir() if (p / "mobility.urdf").is_file())
    if PARTNET.is_dir()
    else []
)

os.environ.setdefault("MUJOCO_GL", "egl")
TOL = 1e-6


@pytest.fixture(scope="module", params=PARTNET_OBJECTS)
def converted(request, tmp_path_factory):
    name = request.param
    src = PARTNET / name / "mobility.urdf"
    out = tmp_path_factory.mktemp(name) / "asset"
    asset, result, report = convert(src, out, ConvertConfig(collision=TEST_COLLISION))
    print(f"\n[{name}] " + report.summary().replace("\n", f"\n[{name}] "))
    return name, src, asset, result, report


def _urdf_joints(path):
    import yourdfpy

    robot = yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=False).robot
    return robot, {j.name: j for j in robot.joints}


def test_kinematics_equal_input(converted, record_property):
    name, src, asset, result, report = converted
    record_property(
        "hulls_per_link", json.dumps({k: r.hull_count for k, r in report.links.items()})
    )
    record_property(
        "coacd_seconds", json.dumps({k: round(r.seconds, 2) for k, r in report.links.items()})
    )
    src_robot, src_joints = _urdf_joints(src)
    out_robot, out_joints = _urdf_joints(result.urdf)
    # PartNet's empty root `base`, welded to the body, is dropped: the body is the root, in
    # base's frame, and the joints on it move by the weld
    dropped = asset.metadata["info"]["dropped_root"]
    weld = src_joints.pop(dropped["joint"])
    assert (weld.type, weld.parent) == ("fixed", dropped["link"])
    assert {lk.name for lk in out_robot.links} == {lk.name for lk in src_robot.links} - {
        dropped["link"]
    }
    assert set(out_joints) == set(src_joints)
    for jn, sj in src_joints.items():
        oj = out_joints[jn]
        assert (oj.type, oj.parent, oj.child) == (sj.type, sj.parent, sj.child), jn
        want = weld.origin @ sj.origin if sj.parent == weld.child else sj.origin
        np.testing.assert_allclose(oj.origin, want, atol=TOL, err_msg=jn)
        if sj.type == "fixed":
            continue
        np.testing.assert_allclose(oj.axis, sj.axis / np.linalg.norm(sj.axis), atol=TOL, err_msg=jn)
        assert oj.limit.lower == pytest.approx(sj.limit.lower, abs=TOL)
        assert oj.limit.upper == pytest.approx(sj.limit.upper, abs=TOL)
        assert oj.limit.effort > 0 and oj.limit.velocity > 0
    # every link with geometry got CoACD hulls (or a reported fallback) and a positive mass;
    # parents carved for clearance have more pieces, within the cap
    carved = asset.metadata["clearance"].carved
    for link in asset.links:
        if link.visuals:
            cap = TEST_COLLISION.max_convex_hull * (4 if link.name in carved else 1)
            assert 1 <= len(link.collisions) <= cap, link.name
            assert link.mass > 0
            assert report.links[link.name].method.startswith(("coacd", "convex hull"))
    exp = json.loads((result.out_dir / "expected_limits.json").read_text())
    movable = {jn for jn, sj in src_joints.items() if sj.type in ("revolute", "prismatic")}
    assert set(exp["joints"]) == movable
    for jn in movable:
        assert exp["joints"][jn]["lower"] == pytest.approx(src_joints[jn].limit.lower, abs=TOL)


@pytest.mark.parametrize("fname", ["model.xml", "model.urdf", "scene.xml"])
def test_mujoco_compiles_and_steps_without_warnings(converted, fname):
    import mujoco

    name, src, asset, result, _ = converted
    model = mujoco.MjModel.from_xml_path(str(result.out_dir / fname))
    data = mujoco.MjData(model)
    _, src_joints = _urdf_joints(src)
    movable = {jn: j for jn, j in src_joints.items() if j.type in ("revolute", "prismatic")}
    assert model.njnt == len(movable)
    for jn, sj in movable.items():
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, jn)
        assert model.jnt_limited[jid] == 1
        np.testing.assert_allclose(model.jnt_range[jid], [sj.limit.lower, sj.limit.upper], atol=TOL)
        np.testing.assert_allclose(model.jnt_axis[jid], sj.axis, atol=TOL)
        child = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, sj.child)
        parent = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, sj.parent)
        assert model.jnt_bodyid[jid] == child and model.body_parentid[child] == parent
    rng = np.random.default_rng(0)
    for _ in range(300):
        data.qfrc_applied[:] = rng.normal(0, 1.0, model.nv)
        mujoco.mj_step(model, data)
    warnings = {
        i: data.warning[i].number for i in range(len(data.warning)) if data.warning[i].number
    }
    assert warnings == {}
    assert np.all(np.isfinite(data.qpos))
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    span = hi - lo
    assert np.all(data.qpos >= lo - 0.05 * span) and np.all(data.qpos <= hi + 0.05 * span)


PYBULLET_SCRIPT = textwrap.dedent("""
    import json, sys
    import pybullet as p
    p.connect(p.DIRECT)
    body = p.loadURDF(sys.argv[1], useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE)
    joints = {}
    for i in range(p.getNumJoints(body)):
        info = p.getJointInfo(body, i)
        joints[info[1].decode()] = {"type": info[2], "lower": info[8], "upper": info[9],
                                    "axis": list(info[13]), "child": info[12].decode(),
                                    "mass": p.getDynamicsInfo(body, i)[0]}
    print()
    print("RESULT " + json.dumps(joints))
""")


def test_pybullet_loads(converted, tmp_path):
    import pybullet

    name, src, asset, result, _ = converted
    script = tmp_path / "pb.py"
    script.write_text(PYBULLET_SCRIPT)
    proc = subprocess.run(
        [sys.executable, str(script), str(result.urdf)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=str(result.out_dir),
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT "))
    joints = json.loads(line[len("RESULT ") :])
    _, src_joints = _urdf_joints(src)
    src_joints.pop(asset.metadata["info"]["dropped_root"]["joint"])  # the empty root's weld
    assert set(joints) == set(src_joints)
    for jn, sj in src_joints.items():
        pj = joints[jn]
        assert pj["child"] == sj.child
        kind = {
            "revolute": pybullet.JOINT_REVOLUTE,
            "prismatic": pybullet.JOINT_PRISMATIC,
            "fixed": pybullet.JOINT_FIXED,
        }[sj.type]
        assert pj["type"] == kind
        if sj.type != "fixed":
            assert pj["lower"] == pytest.approx(sj.limit.lower, abs=TOL)
            assert pj["upper"] == pytest.approx(sj.limit.upper, abs=TOL)
        assert pj["mass"] == pytest.approx(asset.link(sj.child).mass, rel=1e-6)


def test_convert_twice_byte_identical(converted, tmp_path):
    name, src, _, result, _ = converted
    _, again, report = convert(src, tmp_path / "again", ConvertConfig(collision=TEST_COLLISION))
    assert all(
        r.method == "coacd (cached)" or r.method.startswith("convex") for r in report.links.values()
    )
    a, b = result.out_dir, again.out_dir
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    for rel in files:
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_urdf_in_mujoco_has_no_rest_penetration(converted):
    """MuJoCo's URDF import cannot exclude contacts: the parent's hulls must clear its children."""
    import mujoco

    name, _, asset, result, _ = converted
    model = mujoco.MjModel.from_xml_path(str(result.urdf))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    worst = {}
    for c in data.contact[: data.ncon]:
        pair = tuple(
            sorted(
                (
                    model.body(model.geom_bodyid[c.geom1]).name,
                    model.body(model.geom_bodyid[c.geom2]).name,
                )
            )
        )
        worst[pair] = min(worst.get(pair, 0.0), float(c.dist))
    assert {p: d for p, d in worst.items() if d < -1e-4} == {}
    assert asset.metadata["clearance"].carved  # every PartNet object needed carving
