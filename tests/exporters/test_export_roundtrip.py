"""asset_from_parts -> write_asset -> parse back with yourdfpy and MuJoCo; determinism; bad input."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import trimesh
from _export_helpers import TEST_COLLISION, colored_box

from exporters.build import BuildConfig, JointSpec, PartMeshes, asset_from_parts
from exporters.writer import write_asset
from structuregs.errors import ExportError
from structuregs.geometry import axis_angle_matrix

os.environ.setdefault("MUJOCO_GL", "egl")

TOL = 1e-6
DOOR_PIVOT = np.array([0.31, -0.2, 0.4])


def _two_tone_body() -> trimesh.Trimesh:
    """A subdivided box, red below z = 0.4 and blue above (like a TSDF mesh's vertex colors)."""
    m = colored_box((0.6, 0.4, 0.8), (0.0, 0.0, 0.4)).subdivide().subdivide()
    rgb = np.where(m.vertices[:, 2:3] < 0.4, [[220, 30, 30]], [[30, 30, 220]])
    m.visual = trimesh.visual.ColorVisuals(
        m, vertex_colors=np.hstack([rgb, np.full((len(rgb), 1), 255)]).astype(np.uint8)
    )
    return m


def _parts():
    base = PartMeshes("body", _two_tone_body())
    door = PartMeshes(
        "door", colored_box((0.02, 0.4, 0.8), (0.31, 0.0, 0.4), (200, 200, 200)), mass=2.0
    )
    # The lid rests on the body and its front edge touches the door's top: the body is carved
    # around both children's sweeps, and the lid (larger) around the door at rest.
    lid = PartMeshes("lid", colored_box((0.62, 0.4, 0.05), (0.01, 0.0, 0.825), (50, 50, 200)))
    door_joint = JointSpec(
        "revolute",
        np.array([0.0, 0.0, 1.0]),
        DOOR_PIVOT,
        0.0,
        1.5,
        effort=5.0,
        velocity=2.0,
        damping=0.3,
        armature=0.02,
    )
    lid_joint = JointSpec(
        "prismatic", np.array([1.0, 1.0, 0.0]) / np.sqrt(2), np.zeros(3), -0.1, 0.25
    )
    return base, [(door, door_joint), (lid, lid_joint)]


@pytest.fixture(scope="module")
def built():
    base, movable = _parts()
    return asset_from_parts(base, movable, BuildConfig(name="cabinet", collision=TEST_COLLISION))


@pytest.fixture(scope="module")
def written(built, tmp_path_factory):
    out = tmp_path_factory.mktemp("rt") / "asset"
    return built, write_asset(built, out)


def test_builder_frames(built):
    door = built.joint("joint_door")
    np.testing.assert_allclose(door.origin[:3, 3], DOOR_PIVOT, atol=0)
    np.testing.assert_allclose(door.origin[:3, :3], np.eye(3), atol=0)
    lid = built.joint("joint_lid")
    np.testing.assert_allclose(lid.origin[:3, 3], [0.01, 0.0, 0.825], atol=1e-12)  # centroid
    np.testing.assert_allclose(lid.axis, [2**-0.5, 2**-0.5, 0.0], atol=1e-12)
    # meshes are in link frames: the door's visual centroid sits at (0, 0.2, 0) from its pivot
    np.testing.assert_allclose(
        built.link("door").visuals[0].vertices.mean(0), [0.0, 0.2, 0.0], atol=1e-12
    )
    assert built.link("door").mass == pytest.approx(2.0)
    report = built.metadata["collision"]
    assert set(report.links) == {"body", "door", "lid"}
    assert all(r.hull_count >= 1 for r in report.links.values())


def test_files_and_expected_limits(written):
    asset, res = written
    out = res.out_dir
    for name in ("model.urdf", "model.xml", "scene.xml", "expected_limits.json", "asset.json"):
        assert (out / name).is_file(), name
    meshes = sorted(p.name for p in (out / "meshes").iterdir())
    assert all(n.endswith((".obj", ".mtl")) for n in meshes)
    # every OBJ a URDF visual references names its MTL, whose Kd is the color (SAPIEN reads it)
    urdf = res.urdf.read_text()
    for ref in (p.split('"')[0] for p in urdf.split('<mesh filename="meshes/')[1:]):
        if "_visual_" in ref:
            assert f"mtllib {ref[:-4]}.mtl" in (out / "meshes" / ref).read_text(), ref
    assert len(meshes) == len(set(meshes))
    n_hulls = sum(len(link.collisions) for link in asset.links)
    assert sum("_collision_" in n for n in meshes) == n_hulls
    exp = json.loads((out / "expected_limits.json").read_text())
    assert exp["version"] == 1 and exp["tolerance"] == {"limit": 1e-4, "axis_deg": 0.1}
    assert exp["joints"]["joint_door"] == {
        "type": "revolute",
        "lower": 0.0,
        "upper": 1.5,
        "axis": [0.0, 0.0, 1.0],
    }
    np.testing.assert_allclose(exp["joints"]["joint_lid"]["axis"], [2**-0.5, 2**-0.5, 0], atol=1e-9)
    assert ("body", "lid") in res.excluded_pairs and ("body", "door") in res.excluded_pairs
    # the lid touched the door's top edge, but the larger lid was carved to clear it
    assert res.touching_pairs == []
    assert asset.metadata["clearance"].carved.keys() == {"body", "lid"}


def test_urdf_round_trip_yourdfpy(written):
    import yourdfpy

    asset, res = written
    robot = yourdfpy.URDF.load(str(res.urdf), load_meshes=False, build_scene_graph=False).robot
    assert {lk.name for lk in robot.links} == set(asset.link_names)
    for j in asset.joints:
        rj = next(x for x in robot.joints if x.name == j.name)
        assert (rj.type, rj.parent, rj.child) == (j.type, j.parent, j.child)
        np.testing.assert_allclose(rj.origin, j.origin, atol=TOL)
        np.testing.assert_allclose(rj.axis, j.axis, atol=TOL)
        assert rj.limit.lower == pytest.approx(j.limits.lower, abs=TOL)
        assert rj.limit.upper == pytest.approx(j.limits.upper, abs=TOL)
        assert rj.limit.effort == pytest.approx(j.limits.effort)
        assert rj.limit.velocity == pytest.approx(j.limits.velocity)
        assert float(rj.dynamics.damping) == pytest.approx(j.dynamics.damping)  # yourdfpy: str
    for link in asset.links:
        rl = next(x for x in robot.links if x.name == link.name)
        assert rl.inertial.mass == pytest.approx(link.mass, rel=TOL)
        np.testing.assert_allclose(rl.inertial.origin[:3, 3], link.com, atol=TOL)
        np.testing.assert_allclose(rl.inertial.inertia, link.inertia, rtol=1e-5, atol=1e-9)
        assert len(rl.collisions) == len(link.collisions)


@pytest.mark.parametrize("fname", ["model.xml", "model.urdf", "scene.xml"])
def test_mujoco_round_trip_and_kinematics(written, fname):
    import mujoco

    asset, res = written
    model = mujoco.MjModel.from_xml_path(str(res.out_dir / fname))
    data = mujoco.MjData(model)
    for j in asset.movable_joints:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j.name)
        assert jid >= 0
        assert model.jnt_limited[jid] == 1
        np.testing.assert_allclose(model.jnt_range[jid], [j.limits.lower, j.limits.upper], atol=TOL)
        np.testing.assert_allclose(model.jnt_axis[jid], j.axis, atol=TOL)
        if fname != "model.urdf":
            assert model.dof_armature[model.jnt_dofadr[jid]] == pytest.approx(j.dynamics.armature)
        assert model.dof_damping[model.jnt_dofadr[jid]] == pytest.approx(j.dynamics.damping)
    for link in asset.links:
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, link.name)
        assert model.body_mass[bid] == pytest.approx(link.mass, rel=TOL)
        np.testing.assert_allclose(
            np.sort(model.body_inertia[bid]), np.linalg.eigvalsh(link.inertia), rtol=1e-5
        )
    # Open the door by 0.7 rad: a corner of the door must move like a rotation about the world
    # axis through the pivot (the reconstruction's convention), not about its own frame.
    door_jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "joint_door")
    data.qpos[model.jnt_qposadr[door_jid]] = 0.7
    mujoco.mj_forward(model, data)
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "door")
    corner_world0 = np.array([0.32, 0.2, 0.8])
    corner_local = corner_world0 - DOOR_PIVOT
    got = data.xmat[bid].reshape(3, 3) @ corner_local + data.xpos[bid]
    want = axis_angle_matrix(np.array([0, 0, 1.0]), 0.7) @ (corner_world0 - DOOR_PIVOT) + DOOR_PIVOT
    np.testing.assert_allclose(got, want, atol=1e-9)
    for _ in range(200):
        mujoco.mj_step(model, data)
    assert not any(data.warning[i].number for i in range(len(data.warning)))
    assert np.all(np.isfinite(data.qpos))


def test_mjcf_structure(written):
    text = (written[1].out_dir / "model.xml").read_text()
    assert 'angle="radian"' in text
    assert '<default class="visual">' in text and 'contype="0" conaffinity="0" group="2"' in text
    assert '<default class="collision">' in text and 'group="3"' in text
    assert text.count('limited="true"') == 2
    assert '<exclude body1="body" body2="lid"/>' in text
    urdf = (written[1].out_dir / "model.urdf").read_text()
    assert 'discardvisual="false" fusestatic="false"' in urdf


def test_write_twice_byte_identical(built, tmp_path):
    a = write_asset(built, tmp_path / "a").out_dir
    b = write_asset(built, tmp_path / "b").out_dir
    files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert files_a == files_b and len(files_a) > 5
    for rel in files_a:
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel
    # ... and building again from the same parts (CoACD cache or seed) gives the same files
    base, movable = _parts()
    again = asset_from_parts(base, movable, BuildConfig(name="cabinet", collision=TEST_COLLISION))
    c = write_asset(again, tmp_path / "c").out_dir
    for rel in files_a:
        assert (a / rel).read_bytes() == (c / rel).read_bytes(), rel


def test_overwrite_flag(built, tmp_path):
    write_asset(built, tmp_path / "a")
    with pytest.raises(Exception, match="exists"):
        write_asset(built, tmp_path / "a")
    write_asset(built, tmp_path / "a", overwrite=True)


def _flat_mesh():
    return trimesh.Trimesh(
        [[0, 0, 0], [0.3, 0, 0], [0, 0.3, 0], [0.3, 0.3, 0]], [[0, 1, 2], [1, 3, 2]], process=False
    )


def _case(case):
    base, movable = _parts()
    (door, dj), lid = movable[0], movable[1]
    if case == "nan_axis":
        dj.axis = np.array([np.nan, 0, 1])
    elif case == "zero_axis":
        dj.axis = np.zeros(3)
    elif case == "lower_ge_upper":
        dj.lower, dj.upper = 1.0, 1.0
    elif case == "empty_mesh":
        door.mesh = trimesh.Trimesh()
    elif case == "coplanar_mesh":
        door.mesh = _flat_mesh()
    elif case == "zero_volume":
        m = trimesh.creation.box(extents=(0.3, 0.3, 1e-12))
        door.mesh = m
    elif case == "absurd_scale":
        door.mesh = colored_box((0.02, 400.0, 0.8))
    return base, [(door, dj), lid]


@pytest.mark.parametrize(
    "case,pattern",
    [
        ("nan_axis", r"joint 'joint_door'.*axis"),
        ("zero_axis", r"joint 'joint_door'.*axis.*zero"),
        ("lower_ge_upper", r"joint 'joint_door'.*lower limit 1.0 must be below upper limit 1.0"),
        ("empty_mesh", r"part 'door': mesh is empty"),
        ("coplanar_mesh", r"part 'door': mesh is flat"),
        ("zero_volume", r"part 'door': mesh is flat|part 'door': zero-volume"),
        ("absurd_scale", r"part 'door': absurd scale"),
    ],
)
def test_bad_parts_raise_and_leave_nothing(case, pattern, tmp_path):
    out = tmp_path / "asset"
    with pytest.raises(ExportError, match=pattern):
        base, movable = _case(case)
        asset = asset_from_parts(base, movable, BuildConfig(collision=TEST_COLLISION))
        write_asset(asset, out)
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_two_roots_via_joint_to_unknown_parent():
    base, movable = _parts()
    from exporters.asset import ArticulatedAsset

    asset = asset_from_parts(base, movable, BuildConfig(collision=TEST_COLLISION))
    asset.joints[1].parent = "lid"
    asset.joints[1].child = "door"
    with pytest.raises(ExportError, match="child of two joints|root"):
        ArticulatedAsset(asset.name, asset.links, asset.joints)
    with pytest.raises(ExportError, match=r"one root link, found roots \['body', 'lid'\]"):
        ArticulatedAsset(asset.name, asset.links, asset.joints[:1])


def test_failed_write_leaves_nothing(built, tmp_path):
    out = tmp_path / "asset"
    with pytest.raises(TypeError):
        write_asset(built, out, extra_files={"config.json": {"bad": object()}})
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_vertex_colors_kept_in_obj_and_split_for_mujoco(written):
    import mujoco

    out = written[1].out_dir
    obj = (out / "meshes" / "body_visual_0.obj").read_text().splitlines()
    v_lines = [ln.split() for ln in obj if ln.startswith("v ")]
    assert all(len(v) == 7 for v in v_lines)  # x y z r g b
    colors = {tuple(v[4:]) for v in v_lines}
    assert colors == {("0.8627", "0.1176", "0.1176"), ("0.1176", "0.1176", "0.8627")}
    model = mujoco.MjModel.from_xml_path(str(out / "model.xml"))
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "body")
    vis = [
        g for g in range(model.ngeom) if model.geom_bodyid[g] == body and model.geom_group[g] == 2
    ]
    rgbas = np.array([model.geom_rgba[g] for g in vis], float)
    assert 2 <= len(vis) <= 8
    # faces straddling z = 0.4 average to purple; pure red and pure blue pieces must exist
    for want in ([0.8627, 0.1176, 0.1176, 1.0], [0.1176, 0.1176, 0.8627, 1.0]):
        assert np.abs(rgbas - want).max(1).min() < 1e-4
    loaded = trimesh.load(out / "meshes" / "body_visual_0.obj", process=False)
    assert loaded.visual.kind == "vertex"
    # the URDF shows the single-color pieces, each with its color in an MTL
    urdf = written[1].urdf.read_text()
    assert "body_visual_0.obj" not in urdf and "body_visual_0_c0.obj" in urdf
    kd = [
        (out / "meshes" / f"body_visual_0_c{k}.mtl").read_text().split("\n")[1]
        for k in range(len(vis))
    ]
    assert "Kd 0.8627 0.1176 0.1176" in kd and "Kd 0.1176 0.1176 0.8627" in kd


def test_parent_hulls_clear_children_over_their_range(written):
    """In model.urdf (no excludes) the body must not touch the door or the lid anywhere in
    their ranges: its hulls were carved (exporters.clearance)."""
    import mujoco

    asset, res = written
    assert "body" in asset.metadata["clearance"].carved
    model = mujoco.MjModel.from_xml_path(str(res.urdf))
    data = mujoco.MjData(model)
    door = model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "joint_door")]
    lid = model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "joint_lid")]
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "body")
    for qd, ql in [(0, 0), (0.75, 0), (1.5, 0), (0, -0.1), (0, 0.25), (1.5, 0.25)]:
        data.qpos[door], data.qpos[lid] = qd, ql
        mujoco.mj_forward(model, data)
        touching = [
            c
            for c in data.contact[: data.ncon]
            if body in (model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2])
        ]
        assert touching == [], (qd, ql, [c.dist for c in touching])


def test_touching_siblings_are_excluded(tmp_path):
    """Bodies touching at q = 0 that are not parent/child get an <exclude> (found by MuJoCo)."""
    import mujoco
    from _export_helpers import box_link

    from exporters.asset import ArticulatedAsset, Joint, JointLimits

    base = box_link("base", (0.4, 0.4, 0.1))
    left = box_link("left", (0.2, 0.4, 0.1), center=(-0.1, 0.0, 0.0))
    right = box_link("right", (0.2, 0.4, 0.1), center=(0.1, 0.0, 0.0))  # touches left at x = 0
    up = np.eye(4)
    up[:3, 3] = [0.0, 0.0, 0.1]
    joints = [
        Joint("jl", "prismatic", "base", "left", up, np.array([0, 0, 1.0]), JointLimits(0, 0.2)),
        Joint("jr", "prismatic", "base", "right", up, np.array([0, 0, 1.0]), JointLimits(0, 0.2)),
    ]
    res = write_asset(ArticulatedAsset("pair", [base, left, right], joints), tmp_path / "a")
    assert res.touching_pairs == [("left", "right")]
    assert res.excluded_pairs == [("base", "left"), ("base", "right"), ("left", "right")]
    model = mujoco.MjModel.from_xml_path(str(res.mjcf))
    assert model.nexclude == 3
