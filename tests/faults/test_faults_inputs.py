"""Silent or unclear: values outside a joint's range rendered as ground truth, malformed ground
truth and cameras, photos and masks the SfM cannot use, conflicting options, models with NaN
or a zero axis. Each is a one-line error before any work, and no file changes."""

from __future__ import annotations

import json
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from helpers.safety import CUBE_URDF, one_line_error, tree_hashes


# ---- render --------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("args", "words"),
    [
        (("--end-fraction", "5"), ("--end-fraction 5", "[0, 1]")),
        (("--end-fraction", "-1"), ("--end-fraction -1", "[0, 1]")),
        (("--end-fraction", "nan"), ("--end-fraction nan",)),
        (("--width", "100000"), ("--width 100000", "at most 8192")),
        (("--joint", "hinge=5"), ("joint 'hinge'", "outside its range")),
    ],
)
def test_render_stays_within_the_joint_range_and_sane_sizes(cli, urdf, tmp_path, args, words):
    before = tree_hashes(tmp_path)
    code, _, err = cli("render", urdf, "--out", tmp_path / "cap", "--views", "2",
                       "--width", "16", "--height", "16", "--quiet", *args)  # fmt: skip
    one_line_error(code, err, *words)
    assert tree_hashes(tmp_path) == before and not (tmp_path / "cap").exists()


def test_render_goes_beyond_a_joint_limit_only_when_asked(cli, urdf, tmp_path):
    code, out, err = cli("render", urdf, "--out", tmp_path / "cap", "--views", "2",
                         "--width", "16", "--height", "16", "--quiet",
                         "--joint", "hinge=5", "--beyond-limits")  # fmt: skip
    assert code == 0, err
    gt = json.loads((tmp_path / "cap" / "gt.json").read_text())
    assert gt["joint_values"]["end"]["hinge"] == 5.0


# ---- eval: malformed ground truth ------------------------------------------------------------
def _prediction(run: Path) -> None:
    import trimesh

    from structuregs.articulate.joint_types import JointEstimate
    from structuregs.articulate.joints import write_joints

    (run / "articulate").mkdir(parents=True)
    (run / "mesh").mkdir()
    j = JointEstimate(name="hinge", type="revolute", parent="base", child="lid",
                      axis=np.array([1.0, 0, 0]), pivot=np.zeros(3), amount=0.5, lower=0.0,
                      upper=0.5, screw_residual=0.0, rotation_deg=28.6, effort=1.0,
                      velocity=1.0, damping=0.0, armature=0.0)  # fmt: skip
    write_joints(run / "articulate" / "joints.json", [j])
    for n in ("base", "lid"):
        trimesh.creation.box((0.2, 0.2, 0.2)).export(run / "mesh" / f"{n}.obj")


GOOD_JOINT = {"name": "hinge", "type": "revolute", "axis": [1, 0, 0], "pivot": [0, 0, 0],
              "amount": 0.5, "child": "lid"}  # fmt: skip


@pytest.mark.parametrize(
    ("gt", "words"),
    [
        ([1, 2, 3], ("is a JSON object",)),
        ({"joints": [dict(GOOD_JOINT, axis=[0, 0, 0])]}, ("joints[0] axis", "non-zero")),
        ({"joints": ["hinge"]}, ("joints[0]", "expected an object")),
        (
            {"joints": [GOOD_JOINT], "parts": [{"name": "lid", "mesh": "lid.ply"}]},
            ("ground-truth mesh of part 'lid'", "cannot be read as a mesh"),
        ),  # fmt: skip
    ],
)
def test_eval_malformed_ground_truth_is_one_line(cli, tmp_path, gt, words):
    _prediction(tmp_path / "run")
    cap = tmp_path / "cap"
    cap.mkdir()
    (cap / "gt.json").write_text(json.dumps(gt))
    (cap / "lid.ply").write_text("this is not a mesh\n")
    before = tree_hashes(tmp_path)
    code, _, err = cli("eval", tmp_path / "run", "--gt", cap / "gt.json", "--n-points", "100")
    one_line_error(code, err, *words)
    assert tree_hashes(tmp_path) == before


# ---- captures and cameras ------------------------------------------------------------------------
def test_a_zero_focal_length_in_cameras_json_is_one_line(cli, tmp_path, capture_dir):
    import shutil

    cap = tmp_path / "cap"
    shutil.copytree(capture_dir, cap)
    cams = cap / "start" / "cameras.json"
    data = json.loads(cams.read_text())
    data["views"][0]["K"][0][0] = 0.0
    cams.write_text(json.dumps(data))
    before = tree_hashes(tmp_path)
    code, _, err = cli("fit", cap, "--out", tmp_path / "fit", "--steps", "2", "--device", "cpu")
    one_line_error(code, err, "views[0] K", "fx=0", "above 0")
    assert tree_hashes(tmp_path) == before and not (tmp_path / "fit").exists()


# ---- photos and masks -------------------------------------------------------------------------------
def _photos(root: Path, names=("a.png", "b.png", "c.png"), size=(24, 16)) -> Path:
    from PIL import Image

    rng = np.random.default_rng(0)
    for state in ("start", "end"):
        (root / state).mkdir(parents=True)
        for n in names:
            img = (rng.random((size[1], size[0], 3)) * 255).astype(np.uint8)
            Image.fromarray(img).save(root / state / n)
    return root


def _mask(path: Path, size) -> None:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.full((size[1], size[0]), 255, np.uint8)).save(path)


def _huge_png_header(path: Path, w: int, h: int) -> None:
    """A PNG whose header says w x h (no pixels): PIL refuses it at open, as a real one."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IEND", b""))


@pytest.mark.parametrize("case", ["orphan_mask", "mask_shape", "huge", "marker_and_height"])
def test_sfm_refuses_unusable_photos_and_masks_up_front(cli, tmp_path, case):
    photos = _photos(tmp_path / "photos", ("a.png", "b.png", "c.png"))
    extra: tuple[str, ...] = ()
    words: tuple[str, ...]
    if case == "orphan_mask":
        _mask(photos / "masks" / "start" / "zz.png", (24, 16))
        words = ("zz.png", "belongs to no photo")
    elif case == "mask_shape":
        _mask(photos / "masks" / "start" / "a.png", (16, 16))
        words = ("a.png", "is 16x16", "24x16")
    elif case == "huge":
        _huge_png_header(photos / "end" / "b.png", 20000, 10000)
        words = ("b.png", "too large")
    else:
        extra = ("--marker", "DICT_4X4_50:0:0.15", "--object-height", "0.3")
        words = ("--marker or --object-height, not both",)
    before = tree_hashes(tmp_path)
    code, _, err = cli("sfm", photos, "--out", tmp_path / "cap", *extra)
    one_line_error(code, err, *words)
    assert tree_hashes(tmp_path) == before and not (tmp_path / "cap").exists()


def test_16_bit_photos_keep_their_grey_levels(tmp_path):
    from PIL import Image

    from structuregs.capture.images import read_image

    grey = np.linspace(0, 65535, 64 * 8, dtype=np.uint16).reshape(8, 64)
    path = tmp_path / "g16.png"
    Image.fromarray(grey).save(path)
    with Image.open(path) as im:
        assert im.mode.startswith("I")  # a 16-bit PNG indeed
    rgb = read_image(path)
    assert rgb.dtype == np.uint8 and rgb.shape == (8, 64, 3)
    expect = np.rint(grey / 257.0)
    assert np.abs(rgb[..., 0].astype(float) - expect).max() <= 1  # not all white
    assert rgb.min() == 0 and rgb.max() == 255 and rgb.mean() == pytest.approx(127.5, abs=1)


# ---- convert: NaN and zero axes ----------------------------------------------------------------
NAN_MJCF = """<mujoco><worldbody><body name="base"><geom type="box" size="0.1 0.1 0.1"/>
<body name="lid" pos="0 0 nan"><joint name="hinge" type="hinge" axis="1 0 0" range="0 1"/>
<geom type="box" size="0.1 0.1 0.01"/></body></body></worldbody></mujoco>"""


@pytest.mark.parametrize(
    ("name", "text", "words"),
    [
        (
            "zero.urdf",
            CUBE_URDF.replace('xyz="1 0 0"', 'xyz="0 0 0"'),
            ("joint 'hinge' has axis [0.0, 0.0, 0.0]", "non-zero"),
        ),  # fmt: skip
        ("nan.xml", NAN_MJCF, ("joint 'hinge'", "non-finite origin")),
    ],
    ids=["zero_axis_urdf", "nan_mjcf"],
)
def test_convert_refuses_nan_and_zero_axes_before_coacd(cli, tmp_path, name, text, words):
    src = tmp_path / name
    src.write_text(text)
    before = tree_hashes(tmp_path)
    code, _, err = cli("convert", src, "--out", tmp_path / "out", "--preset", "quick")
    # the command prints its settings and what it reads first; the error is its last line
    assert code == 2, err
    line = err.strip().splitlines()[-1]
    assert line.startswith("error:") and all(w in line for w in words), err
    assert not (tmp_path / "out").exists()
    assert {k: v for k, v in tree_hashes(tmp_path).items() if "MUJOCO_LOG" not in k} == before
