"""Readers and writer on tiny fixtures: our format, PARIS layout, NeRF-synthetic; bad input."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from structuregs.capture.io import (
    detect_format,
    gl_c2w_to_cv_w2c,
    read_capture,
    write_capture,
)
from structuregs.capture.types import (
    Camera,
    Capture,
    GroundTruth,
    GTJoint,
    GTPart,
    StateCapture,
    View,
)
from structuregs.errors import CaptureError

W, H = 16, 12


def _rgba(seed: int, empty: bool = False) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (H, W, 4), dtype=np.uint8)
    img[..., 3] = 0
    if not empty:
        img[3:9, 4:12, 3] = 255
    img[img[..., 3] == 0, :3] = 0
    return img


def _gl_c2w(eye, target) -> np.ndarray:
    """Blender camera-to-world looking from eye to target (camera -z forward, +y up)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross([0, 0, 1.0], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    M = np.eye(4)
    M[:3, 0], M[:3, 1], M[:3, 2], M[:3, 3] = right, up, back, eye
    return M


EYES = [(3.0, 0.0, 1.0), (0.0, -3.0, 2.0)]
K_PARIS = [[20.0, 0, W / 2], [0, 20.0, H / 2], [0, 0, 1]]


@pytest.fixture
def paris_dir(tmp_path) -> Path:
    root = tmp_path / "paris"
    for si, state in enumerate(("start", "end")):
        cams = {"K": K_PARIS}
        (root / state / "train").mkdir(parents=True)
        for i, eye in enumerate(EYES):
            cams[f"{i:04d}"] = _gl_c2w(eye, (0, 0, 0)).tolist()
            Image.fromarray(_rgba(10 * si + i), "RGBA").save(
                root / state / "train" / f"{i:04d}.png"
            )
        (root / state / "camera_train.json").write_text(json.dumps(cams))
    (root / "trans.json").write_text(
        json.dumps(
            {
                "input": {"motion": {"type": "rotate"}},
                "trans_info": {
                    "axis": {"o": [0.1, 0.2, 0.3], "d": [0, 0, 2.0]},
                    "rotate": {"l": 0.0, "r": 30.0},
                },
            }
        )
    )
    return root


def test_paris_reader_converts_cameras_and_gt(paris_dir):
    assert detect_format(paris_dir) == "paris"
    cap = read_capture(paris_dir)
    assert [len(s) for s in cap.states] == [2, 2]
    v = cap.start.views[0]
    assert v.name == "0000" and v.rgb.shape == (H, W, 3)
    np.testing.assert_allclose(v.camera.K, K_PARIS)
    np.testing.assert_allclose(v.camera.center, EYES[0], atol=1e-12)
    # the look-at target projects to the principal point in front of the camera
    pix, z = v.camera.project(np.zeros((1, 3)))
    np.testing.assert_allclose(pix[0], [W / 2, H / 2], atol=1e-9)
    assert z[0] > 0
    # world +z appears toward the top of the image (smaller row); a camera on +x looking at the
    # origin has world +y on its right (larger column)
    up_pix, _ = v.camera.project(np.array([[0, 0, 0.5]]))
    right_pix, _ = v.camera.project(np.array([[0, 0.5, 0]]))
    assert up_pix[0, 1] < H / 2 and abs(up_pix[0, 0] - W / 2) < 1e-9
    assert right_pix[0, 0] > W / 2
    # masks from alpha
    assert v.mask.sum() == 6 * 8 and v.mask[3:9, 4:12].all()
    # ground truth from trans.json
    j = cap.gt.joints[0]
    assert j.type == "revolute"
    np.testing.assert_allclose(j.axis, [0, 0, 1])
    np.testing.assert_allclose(j.pivot, [0.1, 0.2, 0.3])
    assert abs(j.amount - np.deg2rad(30.0)) < 1e-12


def test_gl_to_cv_conversion_is_its_own_check():
    c2w = _gl_c2w((1.0, 2.0, 3.0), (0, 0, 0.5))
    w2c = gl_c2w_to_cv_w2c(c2w)
    R = w2c[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) > 0
    # OpenCV +z (forward) is Blender -z
    np.testing.assert_allclose(R.T @ [0, 0, 1], -c2w[:3, 2], atol=1e-12)


def test_nerf_reader(tmp_path):
    root = tmp_path / "nerf"
    angle = 0.8
    for si, state in enumerate(("start", "end")):
        (root / state / "train").mkdir(parents=True)
        frames = []
        for i, eye in enumerate(EYES):
            Image.fromarray(_rgba(5 + si + i), "RGBA").save(root / state / "train" / f"r_{i}.png")
            frames.append(
                {
                    "file_path": f"./train/r_{i}",
                    "transform_matrix": _gl_c2w(eye, (0, 0, 0)).tolist(),
                }
            )
        (root / state / "transforms_train.json").write_text(
            json.dumps({"camera_angle_x": angle, "frames": frames})
        )
    assert detect_format(root) == "nerf"
    cap = read_capture(root)
    v = cap.end.views[1]
    f = 0.5 * W / np.tan(0.5 * angle)
    np.testing.assert_allclose(v.camera.K, [[f, 0, W / 2], [0, f, H / 2], [0, 0, 1]])
    np.testing.assert_allclose(v.camera.center, EYES[1], atol=1e-12)
    pix, _ = v.camera.project(np.zeros((1, 3)))
    np.testing.assert_allclose(pix[0], [W / 2, H / 2], atol=1e-9)
    assert cap.gt is None and v.mask.sum() == 48


def test_paris_translate_gt_and_nerf_focal_keys(tmp_path, paris_dir):
    (paris_dir / "trans.json").unlink()
    gt_dir = tmp_path / "data" / "textured_objs"
    gt_dir.mkdir(parents=True)
    (gt_dir / "trans.json").write_text(
        json.dumps(
            {
                "input": {"motion": {"type": "translate"}},
                "trans_info": {
                    "axis": {"o": [0, 0, 0], "d": [0, -3.0, 0]},
                    "translate": {"l": 0.1, "r": 0.5},
                },
            }
        )
    )
    assert read_capture(paris_dir).gt is None
    j = read_capture(paris_dir, trans=gt_dir / "trans.json").gt.joints[0]
    assert j.type == "prismatic" and abs(j.amount - 0.4) < 1e-12
    np.testing.assert_allclose(j.axis, [0, -1, 0])
    # NeRF files with explicit intrinsics (instant-ngp style keys)
    root = tmp_path / "ngp"
    for s in ("start", "end"):
        (root / s).mkdir(parents=True)
        Image.fromarray(_rgba(1), "RGBA").save(root / s / "a.png")
        (root / s / "transforms_train.json").write_text(
            json.dumps(
                {
                    "fl_x": 30.0,
                    "fl_y": 31.0,
                    "cx": 7.5,
                    "cy": 6.5,
                    "frames": [
                        {
                            "file_path": "a.png",
                            "transform_matrix": _gl_c2w(EYES[0], (0, 0, 0)).tolist(),
                        }
                    ],
                }
            )
        )
    v = read_capture(root).start.views[0]
    np.testing.assert_allclose(v.camera.K, [[30, 0, 7.5], [0, 31, 6.5], [0, 0, 1]])


def _tiny_capture(tmp_path) -> Capture:
    mesh = tmp_path / "part.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    K = np.array([[20.0, 0, W / 2], [0, 21.0, H / 2 + 0.5], [0, 0, 1]])
    states = []
    for si, s in enumerate(("start", "end")):
        views = []
        for i, eye in enumerate(EYES):
            img = _rgba(100 + 10 * si + i)
            depth = np.where(img[..., 3] > 0, 2.0 + i, 0.0).astype(np.float32)
            views.append(
                View(
                    f"{i:04d}",
                    img[..., :3].copy(),
                    img[..., 3] > 0,
                    Camera(K, gl_c2w_to_cv_w2c(_gl_c2w(eye, (0, 0, 0))), W, H),
                    depth,
                )
            )
        states.append(StateCapture(s, views))
    gt = GroundTruth(
        [
            GTJoint(
                "hinge",
                "prismatic",
                np.array([0, 1.0, 0]),
                np.array([0.5, 0, 0]),
                0.2,
                "door",
                0.0,
                0.4,
            )
        ],
        [GTPart("base", None, False), GTPart("door", mesh, True, "hinge")],
        source="test",
    )
    return Capture((states[0], states[1]), gt=gt, meta={"note": "tiny"})


def test_write_read_round_trip(tmp_path):
    cap = _tiny_capture(tmp_path)
    out = write_capture(cap, tmp_path / "cap")
    assert detect_format(out) == "structuregs"
    back = read_capture(out)
    for a, b in zip(cap.states, back.states):
        assert a.name == b.name and len(a) == len(b)
        for va, vb in zip(a.views, b.views):
            assert np.array_equal(va.rgb, vb.rgb) and np.array_equal(va.mask, vb.mask)
            assert np.array_equal(va.depth, vb.depth)
            assert np.array_equal(va.camera.K, vb.camera.K) and np.array_equal(
                va.camera.viewmat, vb.camera.viewmat
            )
    j = back.gt.joint("hinge")
    assert j.type == "prismatic" and j.amount == 0.2 and j.lower == 0.0 and j.upper == 0.4
    np.testing.assert_array_equal(j.axis, [0, 1, 0])
    door = back.gt.parts[1]
    assert door.mesh.is_file() and door.mesh.parent == (out / "gt_meshes").resolve()
    assert back.meta["note"] == "tiny"


def test_rgb_plus_masks_folder(tmp_path):
    out = write_capture(_tiny_capture(tmp_path), tmp_path / "cap")
    # turn start/0000 into RGB + masks/0000.png
    img = np.asarray(Image.open(out / "start/images/0000.png"))
    Image.fromarray(img[..., :3].copy(), "RGB").save(out / "start/images/0000.png")
    (out / "start/masks").mkdir()
    Image.fromarray(img[..., 3].copy(), "L").save(out / "start/masks/0000.png")
    v = read_capture(out).start.views[0]
    assert np.array_equal(v.mask, img[..., 3] > 127)


def test_empty_masks_are_allowed_at_read_time(tmp_path):
    out = write_capture(_tiny_capture(tmp_path), tmp_path / "cap")
    img = np.asarray(Image.open(out / "end/images/0001.png")).copy()
    img[..., 3] = 0
    Image.fromarray(img, "RGBA").save(out / "end/images/0001.png")
    assert read_capture(out).end.views[1].mask.sum() == 0


# ---- bad input: each a CaptureError naming the file ------------------------------------------


def test_missing_image(tmp_path):
    out = write_capture(_tiny_capture(tmp_path), tmp_path / "cap")
    (out / "end/images/0001.png").unlink()
    with pytest.raises(CaptureError, match=r"image not found: .*end/images/0001\.png"):
        read_capture(out)


def test_camera_matrix_of_wrong_shape(tmp_path):
    out = write_capture(_tiny_capture(tmp_path), tmp_path / "cap")
    cams = json.loads((out / "start/cameras.json").read_text())
    cams["views"][1]["K"] = [[1, 0], [0, 1]]
    (out / "start/cameras.json").write_text(json.dumps(cams))
    with pytest.raises(
        CaptureError,
        match=r"start/cameras\.json: views\[1\] K: expected a 3x3 matrix, got shape \(2, 2\)",
    ):
        read_capture(out)


def test_paris_camera_of_wrong_shape(paris_dir):
    cams = json.loads((paris_dir / "end/camera_train.json").read_text())
    cams["0001"] = [[1, 0, 0], [0, 1, 0]]
    (paris_dir / "end/camera_train.json").write_text(json.dumps(cams))
    with pytest.raises(CaptureError, match=r"end/camera_train\.json: frame '0001'"):
        read_capture(paris_dir)


def test_mask_size_mismatch(tmp_path):
    out = write_capture(_tiny_capture(tmp_path), tmp_path / "cap")
    (out / "start/masks").mkdir()
    Image.fromarray(np.zeros((H + 1, W), np.uint8), "L").save(out / "start/masks/0000.png")
    with pytest.raises(
        CaptureError,
        match=r"mask .*start/masks/0000\.png is 16x13 but its image .*0000\.png is 16x12",
    ):
        read_capture(out)


def test_one_state_missing(tmp_path, paris_dir):
    out = write_capture(_tiny_capture(tmp_path), tmp_path / "cap")
    shutil.rmtree(out / "end")
    with pytest.raises(CaptureError, match=r"no 'end' state folder"):
        read_capture(out)
    shutil.rmtree(paris_dir / "start")
    with pytest.raises(CaptureError, match=r"no 'start' folder"):
        read_capture(paris_dir)


def test_not_a_capture(tmp_path):
    with pytest.raises(CaptureError, match="is not a capture"):
        read_capture(tmp_path)
