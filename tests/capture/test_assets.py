"""Asset loading (URDF, MJCF, builtins), renderer options and the `render` command."""

import json

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from structuregs.capture import cli as capture_cli
from structuregs.capture.assets import load_asset, resolve_asset
from structuregs.capture.builtins import get_builtin, list_builtins, make_texture
from structuregs.capture.io import read_capture
from structuregs.capture.render import RenderConfig, render_capture
from structuregs.errors import AssetError

FIXED_ONLY_URDF = """<robot name="rigid">
  <link name="base"/>
  <link name="body"><visual><geometry><box size="0.2 0.2 0.2"/></geometry></visual></link>
  <joint name="weld" type="fixed"><parent link="base"/><child link="body"/></joint>
</robot>"""

HINGE_MJCF = """<mujoco model="flap">
  <compiler angle="radian"/>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="frame" pos="0 0 0.1">
      <geom type="box" size="0.15 0.1 0.1" rgba="0.8 0.3 0.2 1"/>
      <body name="flap" pos="0 0.1 0.1">
        <joint name="flap_hinge" type="hinge" axis="1 0 0" range="0 1.5" limited="true"/>
        <geom type="box" size="0.15 0.1 0.01" pos="0 -0.1 0.01" rgba="0.2 0.4 0.9 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>"""

TINY = dict(views=4, width=48, height=48, progress=False, same_cameras=True)


def test_list_builtins_and_resolve():
    assert list_builtins() == [
        "cabinet4",
        "drawer",
        "kitchen_unit",
        "laptop",
        "lid_box",
        "small_box",
        "two_door",
    ]
    p = resolve_asset("builtin:drawer")
    assert p.name == "model.urdf" and p.is_file()
    assert resolve_asset("builtin:drawer") == p  # cached
    with pytest.raises(
        AssetError,
        match=r"unknown built-in object 'fridge'; choose one of \['cabinet4', 'drawer', 'kitchen_unit', 'laptop', 'lid_box', 'small_box', 'two_door'\]",
    ):
        resolve_asset("builtin:fridge")
    with pytest.raises(AssetError, match="not found"):
        resolve_asset("/nonexistent/asset.urdf")


@pytest.mark.parametrize(
    "name", ["cabinet4", "drawer", "kitchen_unit", "laptop", "lid_box", "two_door"]
)
def test_builtin_parts_touch_the_base_without_overlap(name):
    obj = get_builtin(name)
    links = {link.name: link for link in obj.links}
    base = [p for part in obj.links[0].parts for p in part.panels]
    for j in obj.joints:
        moving = [p for part in links[j.child].parts for p in part.panels]
        gap = np.inf
        for mp in moving:
            lo, hi = np.add(mp.lo, j.origin), np.add(mp.hi, j.origin)
            for bp in base:
                sep = np.maximum(np.subtract(bp.lo, hi), np.subtract(lo, bp.hi))  # per-axis gap
                overlap = np.prod(np.clip(-sep, 0, None))
                assert overlap < 1e-12, f"{j.child} panel intersects the base"
                gap = min(gap, max(sep.max(), 0.0))
        assert gap < 1e-9, f"{j.child} does not touch the base at q = 0 (gap {gap})"
    sizes = np.ptp(np.array([c for p in base for c in (p.lo, p.hi)]), axis=0)
    assert 0.25 <= sizes.max() <= 0.8  # furniture-like, small


def test_builtin_textures_are_distinct_and_textured():
    a = make_texture((0.7, 0.5, 0.3), seed=1, stripes=0.5, size=128).astype(float)
    b = make_texture((0.3, 0.5, 0.7), seed=2, size=128).astype(float)
    assert a.std(axis=(0, 1)).min() > 8  # enough contrast for photometric gradients
    assert np.abs(a.mean((0, 1)) - b.mean((0, 1))).max() > 40  # parts differ in color
    # periodic: the wrap-around step is no larger than a typical neighbor step
    assert np.abs(a[0] - a[-1]).mean() < 2.0 * np.abs(np.diff(a, axis=0)).mean()


def test_asset_without_movable_joint(tmp_path):
    p = tmp_path / "rigid.urdf"
    p.write_text(FIXED_ONLY_URDF)
    with pytest.raises(AssetError, match=r"rigid\.urdf has no movable joint"):
        load_asset(p)


def test_unknown_joint_name_lists_valid_joints(tmp_path):
    cfg = RenderConfig(**TINY, joint_values=(("door", None, 0.3),))
    with pytest.raises(
        AssetError,
        match=r"unknown joint 'door'; movable joints: \['left_door_hinge', 'right_door_hinge'\]",
    ):
        render_capture("builtin:two_door", tmp_path / "out", cfg)
    assert not (tmp_path / "out").exists()
    cfg = RenderConfig(**TINY, joint_values=(("lid_hinge", None, 5.0),))
    with pytest.raises(
        AssetError, match=r"joint 'lid_hinge': end value 5.0 is outside its range \[0.0, 1.9\]"
    ):
        render_capture("builtin:lid_box", tmp_path / "out", cfg)


def test_mjcf_asset_with_primitives_and_joint_values(tmp_path):
    p = tmp_path / "flap.xml"
    p.write_text(HINGE_MJCF)
    cfg = RenderConfig(**TINY, joint_values=(("flap_hinge", 0.2, 1.2),), depth=True)
    out = render_capture(p, tmp_path / "cap", cfg)
    gt = json.loads((out / "gt.json").read_text())
    (j,) = gt["joints"]
    assert j["name"] == "flap_hinge" and j["type"] == "revolute" and j["child"] == "flap"
    np.testing.assert_allclose(j["axis"], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(j["pivot"], [0, 0.1, 0.2], atol=1e-12)
    assert (
        abs(j["amount"] - 1.0) < 1e-12
        and abs(j["lower"] + 0.2) < 1e-12
        and abs(j["upper"] - 1.3) < 1e-12
    )
    cap = read_capture(out)
    # the floor plane is not part of the object: background stays background
    for v in cap.start.views:
        assert 0 < v.mask.mean() < 0.9
    import trimesh

    flap = trimesh.load(out / "gt_meshes" / "flap.obj", process=False)
    # flap box rotated by 0.2 rad about the x axis through (0, 0.1, 0.2), state 0
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    corners = np.array([0, -0.1, 0.01]) + signs * [0.15, 0.1, 0.01]
    c, s = np.cos(0.2), np.sin(0.2)
    expected = corners @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]]).T + [0, 0.1, 0.2]
    got = np.unique(np.round(flap.vertices, 9), axis=0)
    np.testing.assert_allclose(got, np.unique(np.round(expected, 9), axis=0), atol=1e-8)


def test_principal_point_offset_and_cameras_file(tmp_path):
    """Cameras read from a file with cx, cy off center and fx != fy: GT vertices still land in
    the mask (this fixes the sign of MuJoCo's principal-point offset)."""
    from structuregs.capture.io import view_record
    from structuregs.capture.types import Camera
    from structuregs.geometry import look_at

    K = np.array([[70.0, 0, 30.0], [0, 60.0, 18.0], [0, 0, 1]])
    recs = [
        view_record(f"images/{i:04d}.png", Camera(K, look_at(eye, (0, 0, 0.08)), 64, 40))
        for i, eye in enumerate([(0.9, -0.5, 0.6), (-0.6, -0.7, 0.5), (0.1, 0.9, 0.8)])
    ]
    cams = tmp_path / "cameras.json"
    cams.write_text(json.dumps({"views": recs}))
    out = render_capture(
        "builtin:lid_box", tmp_path / "cap", RenderConfig(cameras_file=str(cams), progress=False)
    )
    cap = read_capture(out)
    import trimesh
    from scipy.ndimage import binary_dilation

    verts = np.vstack([trimesh.load(p.mesh, process=False).vertices for p in cap.gt.parts])
    for v in cap.start.views:
        assert v.rgb.shape == (40, 64, 3)
        np.testing.assert_array_equal(v.camera.K, K)
        pix, _ = v.camera.project(verts)
        ij = np.floor(pix).astype(int)
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < 64) & (ij[:, 1] >= 0) & (ij[:, 1] < 40)
        assert ok.mean() > 0.9
        m = binary_dilation(v.mask, structure=np.ones((3, 3)), iterations=2)
        assert m[ij[ok, 1], ij[ok, 0]].all()
        # and the mask is tight: its bounding box matches the projected vertices' one
        _, xs = np.nonzero(v.mask)
        assert abs(xs.min() - pix[ok, 0].min()) < 2.5 and abs(xs.max() + 1 - pix[ok, 0].max()) < 2.5


def _app() -> typer.Typer:
    app = typer.Typer()
    app.command("render")(capture_cli.render)
    app.command("noop")(lambda: None)
    return app


def test_cli_render_and_errors(tmp_path):
    runner = CliRunner()
    out = tmp_path / "cli"
    args = [
        "render",
        "builtin:drawer",
        "--out",
        str(out),
        "--sparse",
        "--width",
        "32",
        "--height",
        "32",
        "--joint",
        "drawer_slide=0.05:0.2",
        "--depth",
        "--quiet",
        "--seed",
        "3",
    ]
    r = runner.invoke(_app(), args)
    assert r.exit_code == 0, r.output
    cap = read_capture(out)
    assert len(cap.start) == len(cap.end) == 10 and cap.start.views[0].depth is not None
    gt = json.loads((out / "gt.json").read_text())
    assert gt["joint_values"] == {"start": {"drawer_slide": 0.05}, "end": {"drawer_slide": 0.2}}
    assert abs(gt["joints"][0]["amount"] - 0.15) < 1e-12
    r = runner.invoke(_app(), args)  # exists, no --overwrite
    assert r.exit_code != 0 and "exists" in str(r.exception)
    r = runner.invoke(
        _app(), ["render", "builtin:drawer", "--out", str(tmp_path / "x"), "--joint", "slide=0.1"]
    )
    assert isinstance(r.exception, AssetError) and "movable joints: ['drawer_slide']" in str(
        r.exception
    )
    assert not (tmp_path / "x").exists()


def test_obj_loader_keeps_uvs_of_mixed_files(tmp_path):
    """A material whose faces have vt next to one whose faces do not (as in PartNet); quads
    and negative indices."""
    from structuregs.capture.obj_files import load_obj_groups

    p = tmp_path / "mixed.obj"
    p.write_text(
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
        "usemtl wood\nf 1/1 2/2 3/3 4/4\nusemtl paint\nf 1 2 5\nusemtl wood\nf -5/-4 -1/-1 -2/-2\n"
    )
    groups = {g.material: g for g in load_obj_groups(p)}
    wood, paint = groups["wood"], groups["paint"]
    assert (
        len(wood.faces) == 3 and wood.uv is not None and paint.uv is None and len(paint.faces) == 1
    )
    # every wood corner keeps its own (vertex, uv) pair
    np.testing.assert_allclose(wood.uv[wood.faces[0]], [[0, 0], [1, 0], [1, 1]])
    np.testing.assert_allclose(wood.verts[wood.faces[2]], [[0, 0, 0], [0, 0, 1], [0, 1, 0]])
    np.testing.assert_allclose(wood.uv[wood.faces[2]], [[0, 0], [0, 1], [1, 1]])


def test_partnet_cabinet_keeps_all_textures(partnet_dir):
    """DESIGN.md: 40147 has 97 visual meshes after the per-material split, 55 textured."""
    a = load_asset(partnet_dir / "sapien_storage_40147")
    textured = sum(int(a.model.mat_texid[i].max() >= 0) for i in range(a.model.nmat))
    assert a.model.nmesh == 97 and textured == 55
    assert [j.name for j in a.joints] == ["joint_0", "joint_1"] and a.part_names == [
        "base",
        "link_0",
        "link_1",
    ]


def test_paris_camera_file_drives_the_renderer(tmp_path):
    """--cameras with a PARIS camera_train.json: Blender c2w poses, image size 2 cx x 2 cy."""
    from structuregs.capture.io import cv_w2c_to_gl_c2w
    from structuregs.geometry import look_at

    K = [[40.0, 0, 24.0], [0, 40.0, 20.0], [0, 0, 1]]
    eyes = [(0.8, -0.6, 0.5), (-0.7, 0.5, 0.6)]
    cams = {"K": K}
    for i, eye in enumerate(eyes):
        cams[f"{i:04d}"] = cv_w2c_to_gl_c2w(look_at(eye, (0, 0, 0.1))).tolist()
    f = tmp_path / "camera_train.json"
    f.write_text(json.dumps(cams))
    cap = read_capture(
        render_capture(
            "builtin:lid_box", tmp_path / "cap", RenderConfig(cameras_file=str(f), progress=False)
        )
    )
    assert len(cap.start) == len(cap.end) == 2
    for v, eye in zip(cap.start.views, eyes):
        assert v.rgb.shape == (40, 48, 3) and v.mask.sum() > 100
        np.testing.assert_allclose(v.camera.center, eye, atol=1e-9)
        np.testing.assert_allclose(v.camera.K, K)
