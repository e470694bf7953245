"""What other simulators trip on: colors only in URDF <material> (SAPIEN), an empty root link
(Isaac Sim 5.1), an <exclude> for a body without geometry (Newton), hulls over 64 vertices
(GPU PhysX)."""

from __future__ import annotations

import numpy as np
import trimesh
from _export_helpers import box_link

from exporters.asset import ArticulatedAsset, Joint, JointLimits, Link, drop_empty_root
from exporters.collision import cap_vertices
from exporters.poses import link_poses
from exporters.writer import write_asset
from structuregs.geometry import axis_angle_matrix


def _partnet_like() -> ArticulatedAsset:
    """PartNet's layout: an empty root ``base`` welded by a rotated fixed joint to the body."""
    base = Link("base")
    body = box_link("link_0", (0.4, 0.3, 0.5), (0.0, 0.25, 0.0))
    door = box_link("link_1", (0.02, 0.3, 0.5), (0.0, 0.0, 0.15))
    weld = np.eye(4)
    weld[:3, :3] = axis_angle_matrix(np.array([1.0, 0.0, 0.0]), np.pi / 2)
    weld[:3, 3] = (0.1, 0.0, 0.0)
    hinge_at = np.eye(4)
    hinge_at[:3, 3] = (0.22, 0.25, 0.0)
    joints = [
        Joint("weld", "fixed", "base", "link_0", weld),
        Joint("hinge", "revolute", "link_0", "link_1", hinge_at, np.array([0.0, 1.0, 0.0]),
              JointLimits(0.0, 1.2)),
    ]  # fmt: skip
    return ArticulatedAsset("cab", [base, body, door], joints)


def _world_points(asset: ArticulatedAsset, q: dict) -> dict[str, np.ndarray]:
    T = link_poses(asset, q)
    return {
        lk.name: np.concatenate([h.vertices for h in lk.collisions]) @ T[lk.name][:3, :3].T
        + T[lk.name][:3, 3]
        for lk in asset.links
        if lk.collisions
    }


def test_empty_root_is_dropped_and_nothing_moves():
    before = _partnet_like()
    after = drop_empty_root(before)
    assert after.root == "link_0" and "base" not in after.link_names
    assert after.joint_names == ["hinge"]
    assert after.metadata["info"]["dropped_root"] == {"link": "base", "joint": "weld"}
    for q in ({}, {"hinge": 1.0}):
        a, b = _world_points(before, q), _world_points(after, q)
        for name in a:
            np.testing.assert_allclose(a[name], b[name], atol=1e-12)
    body0, body1 = before.link("link_0"), after.link("link_0")
    R = before.joint("weld").origin[:3, :3]
    np.testing.assert_allclose(body1.inertia, R @ body0.inertia @ R.T, atol=1e-15)
    assert drop_empty_root(after) is after  # nothing left to drop
    # a root with geometry, or one holding a moving joint, stays
    moving = _partnet_like()
    moving.joints[0].type = "revolute"
    moving.joints[0].limits = JointLimits(0.0, 1.0)
    moving.links[0] = box_link("base", (0.1, 0.1, 0.1))
    assert drop_empty_root(moving) is moving


def test_colors_in_mtl_no_urdf_material_and_no_exclude_for_empty_bodies(tmp_path):
    res = write_asset(_partnet_like(), tmp_path / "cab")
    urdf = res.urdf.read_text()
    assert "<material" not in urdf  # SAPIEN's parser crashes on them without a render device
    mtl = sorted((res.out_dir / "meshes").glob("*_visual_*.mtl"))
    assert [p.stem for p in mtl] == ["link_0_visual_0", "link_1_visual_0"]
    assert "Kd 0.7843 0.1961 0.1961" in mtl[0].read_text()  # box_link's color (200, 50, 50)
    obj = (res.out_dir / "meshes" / "link_0_visual_0.obj").read_text()
    assert "mtllib link_0_visual_0.mtl" in obj and "usemtl link_0_visual_0" in obj
    loaded = trimesh.load(res.out_dir / "meshes" / "link_1_visual_0.obj", process=False)
    assert loaded.vertices.shape[0] == 8
    # base has no geometry: no <exclude> names it
    assert "base" not in res.mjcf.read_text().split("<contact>")[-1]
    assert res.excluded_pairs == [("link_0", "link_1")]

    kept = _partnet_like()
    kept.metadata["urdf_materials"] = True
    text = write_asset(kept, tmp_path / "cab2").urdf.read_text()
    assert '<material name="link_0_visual_0"><color rgba="0.7843 0.1961 0.1961 1"/>' in text


def test_hull_vertices_capped_inside_the_hull():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.1)
    assert len(sphere.vertices) > 600
    capped = cap_vertices(sphere, 64)
    assert len(capped.vertices) <= 64 and capped.is_volume
    assert capped.volume > 0.9 * sphere.volume
    # inside the original: every vertex within the sphere
    assert np.linalg.norm(capped.vertices, axis=1).max() <= 0.1 + 1e-9
    assert cap_vertices(sphere, 64).vertices.tolist() == capped.vertices.tolist()  # deterministic
    box = trimesh.creation.box(extents=(1, 2, 3))
    assert cap_vertices(box, 64) is box
