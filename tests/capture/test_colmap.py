"""COLMAP captures: a rendered capture written as a COLMAP model (text and binary), read back."""

import json
import logging
import shutil

import numpy as np
import pytest

from helpers.colmap_model import capture_to_colmap, look_at_rig, similarity, write_model
from structuregs.capture.colmap import read_colmap
from structuregs.capture.io import detect_format, read_capture, write_capture
from structuregs.capture.ply import read_points_ply, write_points_ply
from structuregs.errors import CaptureError
from structuregs.geometry import matrix_to_quat

IDENTITY = {"up": None, "recenter": False, "scale": 1.0}


@pytest.fixture(scope="module")
def drawer(tmp_path_factory):
    render = pytest.importorskip("structuregs.capture.render")
    out = tmp_path_factory.mktemp("colmap_drawer") / "capture"
    render.render_capture(
        "builtin:drawer",
        out,
        render.RenderConfig(
            views=8, width=48, height=48, progress=False, depth=True, part_labels=False
        ),
    )
    return read_capture(out)


def _views(cap):
    return [v for st in cap.states for v in st.views]


@pytest.mark.parametrize("binary", [False, True], ids=["text", "binary"])
def test_read_back_cameras_masks_points(drawer, tmp_path, binary):
    info = capture_to_colmap(
        drawer, tmp_path / "c", binary=binary, n_points=1500, masks_as_files=binary
    )
    assert detect_format(tmp_path / "c") == "colmap"
    cap = read_capture(tmp_path / "c", colmap=IDENTITY)
    assert cap.meta["model_format"] == ("binary" if binary else "text")
    assert [len(s.views) for s in cap.states] == [8, 8]
    for a, b in zip(_views(drawer), _views(cap)):
        assert np.abs(a.camera.K - b.camera.K).max() < 1e-6
        assert np.abs(a.camera.viewmat - b.camera.viewmat).max() < 1e-6
        assert (a.mask == b.mask).all() and a.mask.sum() > 50
        assert (a.rgb == b.rgb).all()
    # state split: a point belongs to every state that has an image in its track
    ps = info["point_states"]
    assert ps.any(1).all() and (ps[:, 0] & ~ps[:, 1]).sum() > 0 and (ps[:, 1] & ~ps[:, 0]).sum() > 0
    for s in (0, 1):
        assert np.abs(cap.states[s].points - info["points"][ps[:, s]]).max() < 1e-9
        assert (cap.states[s].point_colors == info["colors"][ps[:, s]]).all()
    assert cap.meta["n_points"]["both"] == int(ps.all(1).sum())
    # the drawer at state 1 sticks 0.14 m out of the cabinet (front at y = -0.175, its handle
    # 2 cm further at state 0): seen by end images only
    out = info["points"][:, 1] < -0.175 - 0.05
    assert out.sum() > 10 and not ps[out, 0].any() and ps[out, 1].all()


def test_world_transform_is_recorded(drawer, tmp_path):
    """COLMAP's world = a tilted, shifted, scaled copy of ours; with up="auto", recentering and
    the scale given, the cameras and points come back up to a turn about z and a shift, and the
    recorded transform maps COLMAP to the capture's world exactly."""
    from scipy.spatial.transform import Rotation

    Q = Rotation.from_rotvec([0.4, -0.3, 0.2]).as_matrix()  # about 31 deg
    T = similarity(2.5, Q, [1.0, -2.0, 0.5])
    info = capture_to_colmap(drawer, tmp_path / "c", binary=True, n_points=500, to_colmap=T)
    (tmp_path / "c" / "colmap.json").write_text(json.dumps({"scale": 1 / 2.5, "up": "auto"}))
    cap = read_capture(tmp_path / "c")
    M = np.asarray(cap.meta["colmap_to_world"])
    G = M @ T  # our original world -> the new one
    g = np.cbrt(np.linalg.det(G[:3, :3]))
    assert abs(g - 1.0) < 1e-9  # the scale was given
    assert (
        np.abs(G[:3, :3] @ [0, 0, 1] - [0, 0, 1]).max() < 1e-6
    )  # z is up again (cameras without roll)
    S = np.diag([g, g, g, 1.0])
    for a, b in zip(_views(drawer), _views(cap)):
        assert np.abs(np.linalg.inv(S) @ b.camera.viewmat @ G - a.camera.viewmat).max() < 1e-6
        assert np.abs(a.camera.K - b.camera.K).max() < 1e-6
    p0 = info["points"][info["point_states"][:, 0]]
    assert np.abs(cap.states[0].points - (p0 @ G[:3, :3].T + G[:3, 3])).max() < 1e-6
    # recentred on the cameras' look-at point: the renderer aimed every camera at the object's centre
    c = np.asarray(drawer.meta["object_center"])
    assert np.abs(G[:3, :3] @ c + G[:3, 3]).max() < 1e-6
    assert cap.meta["world_transform"]["scale_given"] and cap.meta["warnings"] == []


def test_up_auto_on_a_tilted_ring(tmp_path):
    """A ring of 12 cameras at 60 deg from the zenith, the rig tilted by 25 deg in COLMAP's frame:
    up="auto" (the right vectors' normal) and the mean of the up vectors both find z."""
    from scipy.spatial.transform import Rotation

    tilt = Rotation.from_rotvec(np.radians(25) * np.array([1.0, 1.0, 0.0]) / np.sqrt(2)).as_matrix()
    cams = look_at_rig(12, polar_deg=60.0, radius=2.0)
    root = tmp_path / "ring"
    images = {}
    for k, V in enumerate(cams, start=1):
        Vc = V.copy()
        Vc[:3, :3] = V[:3, :3] @ tilt.T  # the world rotated by `tilt`
        name = f"{'start' if k % 2 else 'end'}/{k:02d}.png"
        images[k] = (matrix_to_quat(Vc[:3, :3]), Vc[:3, 3], 1, name, [])
        _write_rgba(root / "images" / name, 16, 16)
    write_model(
        root / "sparse" / "0",
        {1: ("SIMPLE_PINHOLE", 16, 16, [20.0, 8.0, 8.0])},
        images,
        {},
        binary=False,
    )
    cap = read_colmap(root, scale=1.0)
    R = np.asarray(cap.meta["world_transform"]["rotation"])
    assert np.abs(R @ tilt @ [0, 0, 1] - [0, 0, 1]).max() < 1e-9
    mean_up = np.mean([-v.camera.viewmat[1, :3] for st in cap.states for v in st.views], 0)
    assert np.abs(mean_up / np.linalg.norm(mean_up) - [0, 0, 1]).max() < 1e-9
    # the look-at point of the ring is its centre: recentred to the origin
    assert np.abs(cap.meta["world_transform"]["center_colmap"]).max() < 1e-9
    # an explicit up direction gives the same rotation
    cap2 = read_colmap(root, scale=1.0, up=(tilt @ [0, 0, 1]).tolist())
    assert np.abs(np.asarray(cap2.meta["world_transform"]["rotation"]) - R).max() < 1e-9
    assert cap.states[0].points.shape == (0, 3)


def test_auto_up_falls_back_to_the_mean_up_vector():
    """Cameras on one vertical arc have parallel right vectors (no plane to take the normal of):
    the mean of their up vectors is used; a ring uses the normal and is exact."""
    from structuregs.capture.colmap import auto_up

    arc = []
    for pol in np.radians([20.0, 40.0, 60.0, 80.0]):
        V = look_at_rig(1, polar_deg=float(np.degrees(pol)), radius=2.0)[0]
        arc.append(V)
    up, method = auto_up(arc)
    assert method == "mean of the cameras' up vectors"
    assert 0.5 < up[2] < 0.99 and abs(up[1]) < 1e-9  # tilted within the arc's plane: not exactly z
    up, method = auto_up(look_at_rig(5, polar_deg=70.0, radius=1.0))
    assert method == "normal of the cameras' right vectors" and abs(up[2] - 1.0) < 1e-12


def test_scale_warning_and_config(drawer, tmp_path, caplog):
    capture_to_colmap(drawer, tmp_path / "c", n_points=200)
    with caplog.at_level(logging.WARNING, logger="structuregs.capture.colmap"):
        cap = read_capture(tmp_path / "c")
    assert any("metric scale unknown" in r.message for r in caplog.records)
    assert (
        cap.meta["world_transform"]["scale"] == 1.0
        and not cap.meta["world_transform"]["scale_given"]
    )
    (tmp_path / "c" / "colmap.json").write_text(
        json.dumps({"scale": 0.5, "up": None, "recenter": False})
    )
    cap = read_capture(tmp_path / "c")
    a, b = drawer.states[1].views[3].camera.viewmat, cap.states[1].views[3].camera.viewmat
    assert (
        np.abs(b[:3, :3] - a[:3, :3]).max() < 1e-9
        and np.abs(b[:3, 3] - 0.5 * a[:3, 3]).max() < 1e-9
    )
    (tmp_path / "c" / "colmap.json").write_text(json.dumps({"scale": -1}))
    with pytest.raises(CaptureError, match=r"colmap\.json: scale must be a positive number"):
        read_capture(tmp_path / "c")
    (tmp_path / "c" / "colmap.json").write_text(json.dumps({"sclae": 1}))
    with pytest.raises(CaptureError, match=r"unknown key\(s\) \['sclae'\]"):
        read_capture(tmp_path / "c")


def _write_rgba(path, w, h):
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.full((h, w, 4), 255, np.uint8), "RGBA").save(path)


def _tiny_model(
    root,
    model="PINHOLE",
    params=(20.0, 20.0, 8.0, 8.0),
    names=("start/a.png", "end/b.png"),
    binary=False,
    rgba=True,
):
    images = {}
    for k, name in enumerate(names, start=1):
        images[k] = (np.array([1.0, 0, 0, 0]), np.array([0.0, 0.0, 2.0 + k]), 1, name, [])
        if rgba:
            _write_rgba(root / "images" / name, 16, 16)
        else:
            from PIL import Image

            (root / "images" / name).parent.mkdir(parents=True, exist_ok=True)
            Image.fromarray(np.zeros((16, 16, 3), np.uint8)).save(root / "images" / name)
    write_model(
        root / "sparse",
        {1: (model, 16, 16, list(params))},
        images,
        {1: (np.zeros(3), np.array([10, 20, 30]), 0.1, [(1, 0), (2, 0)])},
        binary=binary,
    )
    return root


def test_camera_models(tmp_path):
    root = _tiny_model(tmp_path / "a", "OPENCV", (20.0, 21.0, 8.0, 7.5, 0, 0, 0, 0), binary=True)
    cap = read_colmap(root, **IDENTITY)
    assert np.allclose(cap.states[0].views[0].camera.K, [[20, 0, 8], [0, 21, 7.5], [0, 0, 1]])
    cap = read_colmap(
        _tiny_model(tmp_path / "b", "SIMPLE_RADIAL", (20.0, 8.0, 8.0, 0.0)), **IDENTITY
    )
    assert np.allclose(cap.states[1].views[0].camera.K, [[20, 0, 8], [0, 20, 8], [0, 0, 1]])
    assert cap.states[0].points.shape == (1, 3) and cap.states[1].points.shape == (
        1,
        3,
    )  # seen in both
    assert (cap.states[1].point_colors == [[10, 20, 30]]).all()
    with pytest.raises(
        CaptureError,
        match=r"cameras\.bin: camera 1: camera model OPENCV has nonzero distortion.*"
        r"colmap image_undistorter",
    ):
        read_colmap(
            _tiny_model(
                tmp_path / "c", "OPENCV", (20.0, 20.0, 8.0, 8.0, 0.01, 0, 0, 0), binary=True
            )
        )
    with pytest.raises(
        CaptureError, match=r"cameras\.txt: camera 1: camera model OPENCV_FISHEYE is not supported"
    ):
        read_colmap(
            _tiny_model(tmp_path / "d", "OPENCV_FISHEYE", (20.0, 20.0, 8.0, 8.0, 0, 0, 0, 0))
        )


def test_errors_name_the_file(tmp_path):
    with pytest.raises(
        CaptureError, match=r"images\.txt: image 'other/b\.png' is not under start/ or end/"
    ):
        read_colmap(_tiny_model(tmp_path / "a", names=("start/a.png", "other/b.png")))
    with pytest.raises(CaptureError, match=r"no registered image of state 'end'"):
        read_colmap(_tiny_model(tmp_path / "b", names=("start/a.png", "start/b.png")))
    root = _tiny_model(tmp_path / "c", rgba=False)
    with pytest.raises(
        CaptureError,
        match=r"images/start/a\.png has no alpha channel and no mask; "
        r"add .*masks/start/a\.png",
    ):
        read_colmap(root)
    _write_rgba(root / "masks" / "start" / "a.png", 16, 16)
    _write_rgba(root / "masks" / "end" / "b.png.png", 16, 16)  # COLMAP's own mask naming works too
    assert read_colmap(root, **IDENTITY).states[1].views[0].mask.all()
    shutil.rmtree(root / "sparse")
    assert detect_format(root) == "colmap"  # images/start is there
    with pytest.raises(CaptureError, match=r"no sparse model found .*sparse/0"):
        read_capture(root)
    root = _tiny_model(tmp_path / "d")
    (root / "images" / "end" / "b.png").unlink()
    with pytest.raises(CaptureError, match=r"image not found: .*images/end/b\.png"):
        read_colmap(root)
    _write_rgba(root / "images" / "end" / "b.png", 32, 16)  # resized after COLMAP ran
    with pytest.raises(
        CaptureError,
        match=r"images/end/b\.png is 32x16 but COLMAP camera 1 .*cameras\.txt\) is 16x16",
    ):
        read_colmap(root)
    with pytest.raises(CaptureError, match=r"not a COLMAP one"):
        read_capture(_ours(tmp_path), colmap={"scale": 1.0})


def _ours(tmp_path):
    root = tmp_path / "ours"
    cap = read_colmap(_tiny_model(tmp_path / "e"), **IDENTITY)
    write_capture(cap, root)
    return root


def test_points_in_our_format(drawer, tmp_path):
    """write_capture writes points.ply per state; read_capture reads it back exactly."""
    capture_to_colmap(drawer, tmp_path / "c", n_points=300)
    cap = read_capture(tmp_path / "c", colmap=IDENTITY)
    write_capture(cap, tmp_path / "ours")
    assert (tmp_path / "ours" / "end" / "points.ply").is_file()
    back = read_capture(tmp_path / "ours")
    for s in (0, 1):
        assert len(back.states[s].points) == len(cap.states[s].points) > 100
        assert (back.states[s].points == cap.states[s].points).all()
        assert (back.states[s].point_colors == cap.states[s].point_colors).all()
    # the pipeline's hold-out split keeps them
    from structuregs.pipeline.stages import split_holdout

    train, held = split_holdout(back, 4)
    assert len(held) == 4 and (train.states[1].points == back.states[1].points).all()
    # ASCII PLY with float colours (e.g. from another tool) reads too
    (tmp_path / "a.ply").write_text(
        "ply\nformat ascii 1.0\ncomment x\nelement vertex 2\nproperty float x\n"
        "property float y\nproperty float z\nproperty float red\nproperty float green\n"
        "property float blue\nelement face 0\nproperty list uchar int vertex_indices\n"
        "end_header\n0 0 1 1 0.5 0\n1 2 3 0 0 1\n"
    )
    p, c = read_points_ply(tmp_path / "a.ply")
    assert np.allclose(p, [[0, 0, 1], [1, 2, 3]]) and (c == [[255, 128, 0], [0, 0, 255]]).all()
    write_points_ply(tmp_path / "b.ply", p)
    p2, c2 = read_points_ply(tmp_path / "b.ply")
    assert (p2 == p).all() and c2 is None
    (tmp_path / "bad.ply").write_text("not a ply\n")
    with pytest.raises(CaptureError, match=r"bad\.ply is not a PLY file"):
        read_points_ply(tmp_path / "bad.ply")


def test_cli_init_on_a_colmap_capture(drawer, tmp_path):
    """`structuregs init` on a COLMAP folder (no depth, SfM points): auto = hull+sfm, and the
    drawer's box is where the drawer sticks out at state 1."""
    from typer.testing import CliRunner

    from structuregs.cli import app
    from structuregs.model.init_io import load_init

    capture_to_colmap(drawer, tmp_path / "c", binary=True, n_points=3000, noise=0.002)
    (tmp_path / "c" / "colmap.json").write_text(
        json.dumps(IDENTITY)
    )  # keep the world: compare with GT
    res = CliRunner().invoke(
        app, ["init", str(tmp_path / "c"), "--out", str(tmp_path / "init.json"), "--num-parts", "2"]
    )
    assert res.exit_code == 0, res.output
    assert "points: hull+sfm" in res.output
    f = load_init(tmp_path / "init.json")
    assert len(f.boxes) == 2 and f.moving_state == 1
    box = f.boxes[1]
    # the drawer (0.36 m wide) pulled 0.14 m out along -y: its box is in front of the cabinet (y < -0.175)
    assert box.center[1] < -0.2 and abs(box.center[0]) < 0.05
    assert 0.12 < 2 * box.half_extents[0] < 0.5
    res = CliRunner().invoke(
        app,
        ["init", str(tmp_path / "c"), "--out", str(tmp_path / "x.json"), "--point-source", "nope"],
    )
    assert res.exit_code != 0 and "hull+sfm" in str(res.exception)
