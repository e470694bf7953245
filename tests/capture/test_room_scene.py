"""`structuregs render --scene room --marker`: phone-like photos of an object in a room."""

import json

import numpy as np
import pytest
from PIL import Image

from structuregs.capture.io import read_capture
from structuregs.capture.markers import MarkerSpec
from structuregs.capture.render import RenderConfig, render_capture
from structuregs.errors import CaptureError
from structuregs.sfm.frame import detect_marker
from structuregs.sfm.photos import scan_photos

MARKER = "DICT_4X4_50:3:0.2"


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    out = tmp_path_factory.mktemp("room") / "cap"
    render_capture(
        "builtin:two_door",
        out,
        RenderConfig(views=6, width=480, height=360, scene="room", marker=MARKER, progress=False),
    )
    return out


def test_photo_folder_holds_jpegs_only_and_truth_beside_it(room):
    for s in ("start", "end"):
        files = sorted((room / "photos" / s).iterdir())
        assert len(files) == 6 and all(f.suffix == ".jpg" for f in files)
    assert (room / "gt.json").is_file() and not (room / "photos" / "gt.json").exists()
    photos = scan_photos(room / "photos")
    cap = read_capture(room)
    K = cap.start.views[0].camera.K
    # EXIF 35 mm equivalent (rounded to whole mm) read back as a focal length in pixels
    assert photos["start"][0].focal_px == pytest.approx(K[0, 0], rel=0.03)


def test_marker_is_at_the_world_origin_with_x_along_its_first_edge(room):
    cap = read_capture(room)
    mk = MarkerSpec.parse(MARKER)
    images = {}
    cams = {}
    for st in cap.states:
        for v in st.views:
            n = f"{st.name}/{v.name}"
            images[n] = np.asarray(Image.open(room / "photos" / st.name / f"{v.name}.jpg"))
            cams[n] = v.camera
    found = detect_marker(images, mk)
    assert len(found) >= 3
    for n, corners in found.items():
        pix, _ = cams[n].project(mk.corners())
        assert np.abs(corners - pix).max() < 2.0, n  # the same corners, in OpenCV's order


def test_object_stands_on_the_floor_and_masks_exclude_the_room(room):
    import trimesh

    cap = read_capture(room)
    gt_meshes = [trimesh.load(p.mesh, force="mesh") for p in cap.gt.parts if p.mesh]
    zmin = min(m.vertices[:, 2].min() for m in gt_meshes)
    assert abs(zmin) < 1e-3
    lo = np.min([m.bounds[0] for m in gt_meshes], axis=0)
    mk = MarkerSpec.parse(MARKER)
    assert lo[1] > mk.size / 2  # the marker beside the object, not under it
    for v in cap.start.views:
        share = v.mask.mean()
        assert 0.03 < share < 0.7  # the object, not the floor or walls
        rgb = v.rgb[~v.mask].astype(float)
        assert rgb.mean() > 30  # the background is the room, not black
    meta = json.loads((room / "capture.json").read_text())
    assert meta["scene"]["marker"] == str(mk)


def test_marker_spec_errors():
    assert str(MarkerSpec.parse("4x4_50:1:0.1")) == "DICT_4X4_50:1:0.1"
    for bad in (
        "DICT_4X4_50:1",
        "DICT_9X9_50:1:0.1",
        "DICT_4X4_50:x:0.1",
        "DICT_4X4_50:60:0.1",
        "DICT_4X4_50:1:-2",
    ):
        with pytest.raises(CaptureError, match="--marker"):
            MarkerSpec.parse(bad)


def test_marker_needs_the_room(tmp_path):
    with pytest.raises(CaptureError, match="--scene room"):
        render_capture(
            "builtin:drawer",
            tmp_path / "c",
            RenderConfig(views=2, width=64, height=64, marker=MARKER, progress=False),
        )
