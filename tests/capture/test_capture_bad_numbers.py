"""Camera numbers of the wrong type or range and depth files that are not plain arrays: a
CaptureError naming the file and the key, never a traceback or a silently wrong camera."""

import json

import numpy as np
import pytest
from PIL import Image
from test_capture_io import EYES, _gl_c2w, _rgba, _tiny_capture

from structuregs.capture.io import read_capture, write_capture
from structuregs.errors import CaptureError


def _nerf(root, **extra):
    for si, state in enumerate(("start", "end")):
        (root / state / "train").mkdir(parents=True, exist_ok=True)
        frames = []
        for i, eye in enumerate(EYES):
            Image.fromarray(_rgba(5 + si + i), "RGBA").save(root / state / "train" / f"r_{i}.png")
            frames.append(
                {
                    "file_path": f"./train/r_{i}",
                    "transform_matrix": _gl_c2w(eye, (0, 0, 0)).tolist(),
                }
            )
        doc = {"camera_angle_x": 0.8, "frames": frames, **extra}
        (root / state / "transforms_train.json").write_text(json.dumps(doc))
    return root


@pytest.mark.parametrize(
    "extra, words",
    [
        (
            {"camera_angle_x": 0},
            "'camera_angle_x' (horizontal field of view, radians) must be a finite number in (0, 3.14159)",
        ),
        (
            {"camera_angle_x": "0.8"},
            "'camera_angle_x' (horizontal field of view, radians) must be a number, got '0.8'",
        ),
        ({"camera_angle_x": 4.0}, "'camera_angle_x'"),
        ({"w": "16"}, "'w' must be a number, got '16'"),
        ({"w": -16}, "'w' must be a finite number in (0, inf)"),
        ({"h": 12.5}, "'h' must be a whole number of pixels"),
        ({"fl_x": "20"}, "'fl_x' (pixels) must be a number"),
    ],
)
def test_bad_nerf_camera_numbers(tmp_path, extra, words):
    root = _nerf(tmp_path / "nerf", **extra)
    with pytest.raises(CaptureError) as e:
        read_capture(root)
    assert words in str(e.value) and "transforms_train.json: frames[0]" in str(e.value)


def test_good_nerf_numbers_still_read(tmp_path):
    cap = read_capture(_nerf(tmp_path / "nerf", w=16.0, h=12))
    assert cap.start.views[0].camera.width == 16


def test_string_width_and_object_depth_in_our_format(tmp_path):
    out = write_capture(_tiny_capture(tmp_path), tmp_path / "cap")
    cams = out / "start" / "cameras.json"
    doc = json.loads(cams.read_text())
    good = json.dumps(doc)
    doc["views"][0]["width"] = "16"
    cams.write_text(json.dumps(doc))
    with pytest.raises(CaptureError, match="camera width of 0000.png must be a number, got '16'"):
        read_capture(out)
    cams.write_text(good)
    depth_file = out / "start" / json.loads(good)["views"][0]["depth"]
    np.save(depth_file, np.array([{"depth": 1.0}], dtype=object), allow_pickle=True)
    with pytest.raises(
        CaptureError, match=r"depth map .*0000.npy is not a plain numeric .npy array"
    ):
        read_capture(out)
    np.save(depth_file, np.array([["a", "b"]]))
    with pytest.raises(CaptureError, match="holds <U1, not numbers"):
        read_capture(out)


@pytest.mark.parametrize(
    "option", [("--width", "-5"), ("--height", "0"), ("--fx", "-100"), ("--radius", "nan")]
)
def test_render_rejects_non_positive_sizes(tmp_path, option):
    from typer.testing import CliRunner

    from structuregs.cli import app

    r = CliRunner().invoke(
        app, ["render", "builtin:drawer", "--out", str(tmp_path / "cap"), "--views", "2", *option]
    )
    assert isinstance(
        r.exception, CaptureError
    ) and f"{option[0]} must be a positive number" in str(r.exception)
    assert not (tmp_path / "cap").exists()
