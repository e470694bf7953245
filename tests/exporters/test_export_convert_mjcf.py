"""`convert` on MJCF input: the gymnasium-robotics kitchen items (hinge and slide joints, STL
meshes, primitive collision geoms). World-frame joint anchors, axes and ranges must match."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from _export_helpers import TEST_COLLISION

from exporters.convert import ConvertConfig, convert, read_mjcf
from structuregs.errors import AssetError

os.environ.setdefault("MUJOCO_GL", "egl")
KITCHEN = (
    Path(__file__).resolve().parents[2].parent / "shared" / "assets" / "mjcf" / "gymrob_kitchen"
)
ITEMS = ["microwave", "hingecabinet", "slidecabinet"]


def _wrapper(tmp: Path, item: str) -> Path:
    """A compilable model around the item's *_asset/*_chain includes. Their mesh paths are
    written relative to a meshdir two levels below a 'kitchen_assets' folder."""
    (tmp / "a" / "b").mkdir(parents=True)
    (tmp / "kitchen_assets").mkdir()
    (tmp / "kitchen_assets" / "meshes").symlink_to(KITCHEN / "meshes")
    (tmp / "textures").symlink_to(KITCHEN / "textures")
    xml = tmp / f"{item}.xml"
    xml.write_text(
        f'<mujoco model="{item}">\n  <compiler meshdir="a/b" texturedir="textures"/>\n'
        f'  <include file="{KITCHEN}/item_assets/{item}_asset.xml"/>\n'
        f'  <worldbody><include file="{KITCHEN}/item_assets/{item}_chain.xml"/></worldbody>\n'
        "</mujoco>\n"
    )
    return xml


@pytest.mark.skipif(not KITCHEN.is_dir(), reason="kitchen assets not found")
@pytest.mark.parametrize("item", ITEMS)
def test_convert_kitchen_item(item, tmp_path):
    import mujoco

    src = _wrapper(tmp_path / "src", item)
    asset, result, report = convert(src, tmp_path / "out", ConvertConfig(collision=TEST_COLLISION))
    print(f"\n[{item}] " + report.summary().replace("\n", f"\n[{item}] "))
    ref = mujoco.MjModel.from_xml_path(str(src))
    ref_data = mujoco.MjData(ref)
    mujoco.mj_forward(ref, ref_data)
    for fname in ("model.xml", "model.urdf", "scene.xml"):
        out = mujoco.MjModel.from_xml_path(str(result.out_dir / fname))
        data = mujoco.MjData(out)
        mujoco.mj_forward(out, data)
        assert out.njnt == ref.njnt
        for jid in range(ref.njnt):
            name = ref.joint(jid).name
            oid = mujoco.mj_name2id(out, mujoco.mjtObj.mjOBJ_JOINT, name)
            assert oid >= 0, name
            assert out.jnt_type[oid] == ref.jnt_type[jid]
            np.testing.assert_allclose(out.jnt_range[oid], ref.jnt_range[jid], atol=1e-6)
            # world pose of the joint at q = 0 (the root body is at the world origin in both)
            np.testing.assert_allclose(data.xanchor[oid], ref_data.xanchor[jid], atol=1e-6)
            np.testing.assert_allclose(data.xaxis[oid], ref_data.xaxis[jid], atol=1e-6)
            child = ref.body(ref.jnt_bodyid[jid]).name
            parent = ref.body(ref.body_parentid[ref.jnt_bodyid[jid]]).name
            assert out.body(out.body_parentid[out.jnt_bodyid[oid]]).name == parent
            assert out.body(out.jnt_bodyid[oid]).name == child
        for _ in range(200):
            mujoco.mj_step(out, data)
        assert not any(data.warning[i].number for i in range(len(data.warning)))
    assert all(1 <= r.hull_count <= TEST_COLLISION.max_convex_hull for r in report.links.values())


def test_mjcf_ball_joint_rejected(tmp_path):
    xml = tmp_path / "ball.xml"
    xml.write_text(
        '<mujoco><worldbody><body name="a"><geom type="box" size=".1 .1 .1"/>'
        '<body name="b" pos="0 0 .3"><joint name="j" type="ball"/><geom type="sphere" size=".05"/>'
        "</body></body></worldbody></mujoco>"
    )
    with pytest.raises(AssetError, match="body 'b': ball joints are not supported"):
        read_mjcf(xml)


def test_mjcf_joint_offset_moves_link_frame(tmp_path):
    """A <joint pos> away from the body origin: the link frame moves onto the joint."""
    xml = tmp_path / "offset.xml"
    xml.write_text(
        '<mujoco><compiler angle="radian"/><worldbody><body name="a"><geom type="box" size=".1 .1 .1"/>'
        '<body name="b" pos="0.3 0 0" euler="0 0 0.5"><joint name="j" type="hinge" axis="0 1 0" '
        'pos="0.05 0.02 0" range="-1 1"/><geom type="box" size=".05 .05 .05"/>'
        "</body></body></worldbody></mujoco>"
    )
    src = read_mjcf(xml)
    j = next(j for j in src.joints if j.name == "j")
    c, s = np.cos(0.5), np.sin(0.5)
    np.testing.assert_allclose(
        j.origin[:3, 3], [0.3 + c * 0.05 - s * 0.02, s * 0.05 + c * 0.02, 0], atol=1e-9
    )
    b = next(lk for lk in src.links if lk.name == "b")
    np.testing.assert_allclose(b.collisions[0].vertices.mean(0), [-0.05, -0.02, 0.0], atol=1e-9)


def test_mjcf_unlimited_hinge_becomes_continuous(tmp_path):
    import json

    import mujoco
    import yourdfpy

    xml = tmp_path / "knob.xml"
    xml.write_text(
        '<mujoco model="knob"><compiler angle="radian"/><worldbody><body name="plate">'
        '<geom type="box" size=".1 .1 .01"/><body name="knob" pos="0 0 .03">'
        '<joint name="spin" type="hinge" axis="0 0 1" damping="0.05"/>'
        '<geom type="cylinder" size=".03 .02"/></body></body></worldbody></mujoco>'
    )
    asset, result, _ = convert(xml, tmp_path / "out", ConvertConfig(collision=TEST_COLLISION))
    assert asset.joint("spin").type == "continuous"
    assert asset.joint("spin").dynamics.damping == pytest.approx(0.05)
    model = mujoco.MjModel.from_xml_path(str(result.mjcf))
    assert model.jnt_limited[0] == 0
    robot = yourdfpy.URDF.load(str(result.urdf), load_meshes=False, build_scene_graph=False).robot
    assert robot.joints[0].type == "continuous"
    assert json.loads((result.out_dir / "expected_limits.json").read_text())["joints"] == {}
    # a cylinder knob: one hull; its mass is density * volume, a little under the cylinder's
    # because the hull is decimated to max_ch_vertex (32) vertices
    knob = asset.link("knob")
    assert len(knob.collisions) == 1
    full = 500.0 * np.pi * 0.03**2 * 0.04
    assert 0.9 * full <= knob.mass <= 1.01 * full
