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


# ---------------------------------------------------------------------------------------------
# what a phone does to the photos (structuregs.capture.phone)


def test_effects_parse_levels_and_errors():
    from structuregs.capture.phone import EFFECTS, PhoneEffects

    assert dict(PhoneEffects.parse("phone").levels) == {e: 1.0 for e in EFFECTS}
    assert dict(PhoneEffects.parse("phone=0.5,lens=0").levels) == {
        e: 0.5 for e in EFFECTS if e != "lens"
    }
    assert str(PhoneEffects.parse("noise=2, exposure")) == "exposure=1,noise=2"
    assert not PhoneEffects.parse("none") and not PhoneEffects.parse("")
    with pytest.raises(CaptureError, match="unknown effect 'fog'"):
        PhoneEffects.parse("exposure,fog")
    with pytest.raises(CaptureError, match="level of 'noise'"):
        PhoneEffects.parse("noise=-1")
    with pytest.raises(CaptureError, match="--effects needs --scene room"):
        render_capture(
            "builtin:drawer",
            "unused",
            RenderConfig(views=2, width=64, height=64, effects="phone", progress=False),
        )


def test_draws_are_seeded_and_at_a_phones_levels():
    from structuregs.capture.phone import PhoneEffects, draw_photo, lens_k1

    fx = PhoneEffects.parse("phone")
    draws = [draw_photo(fx, 0, s, i, 640) for s in range(2) for i in range(100)]
    assert draws[7] == draw_photo(fx, 0, 0, 7, 640) and draws[7] != draw_photo(fx, 1, 0, 7, 640)
    green = np.array([d.gain[1] for d in draws])
    assert 0.6 <= green.min() < 0.7 and 1.5 < green.max() <= 1.6
    wb = np.array([[d.gain[0] / d.gain[1], d.gain[2] / d.gain[1]] for d in draws])
    assert 0.02 < wb.std() < 0.06  # a few % per channel
    blurred = [d for d in draws if d.blur_px > 0]
    assert 0.15 < len(blurred) / len(draws) < 0.35
    assert all(3.8 <= d.blur_px <= 9.7 for d in blurred)  # 0.6-1.5 % of 640 px
    q = [d.jpeg_quality for d in draws]
    assert min(q) >= 75 and max(q) <= 90
    k1 = [lens_k1(fx, s) for s in range(50)]
    assert min(k1) >= -0.12 and max(k1) <= -0.05
    # exposure alone leaves the other effects neutral
    d = draw_photo(PhoneEffects.parse("exposure"), 0, 0, 7, 640)
    assert (d.vignette, d.shot_electrons, d.blur_px, d.jpeg_quality) == (0, 0, 0, None)
    assert d.gain == draws[7].gain


def test_photometric_effects_in_linear_light():
    from structuregs.capture.phone import GAMMA, PhotoDraw, apply_photometric

    grey = np.full((60, 80, 3), 128, np.uint8)
    lin = (128 / 255) ** GAMMA
    out = apply_photometric(grey, PhotoDraw(gain=(1.5, 1.0, 0.5)), 0).astype(float)
    want = 255 * np.clip(lin * np.array([1.5, 1.0, 0.5]), 0, 1) ** (1 / GAMMA)
    assert np.abs(out.mean((0, 1)) - want).max() < 1.0
    vig = apply_photometric(grey, PhotoDraw(vignette=0.3), 0).astype(float) / 255
    ratio = vig[0, 0, 0] ** GAMMA / vig[30, 40, 0] ** GAMMA
    assert abs(ratio - 0.7) < 0.03  # 30 % less light in the corners
    noisy = apply_photometric(grey, PhotoDraw(shot_electrons=1000.0, read_sd=0.003), 5)
    sd = (noisy.astype(float) / 255) ** GAMMA
    assert abs(sd.std() - np.sqrt(lin / 1000 + 0.003**2)) < 0.002  # shot + read
    assert np.array_equal(
        noisy, apply_photometric(grey, PhotoDraw(shot_electrons=1000.0, read_sd=0.003), 5)
    )
    edge = np.zeros((40, 40, 3), np.uint8)
    edge[:, 20:] = 255
    blur = apply_photometric(edge, PhotoDraw(blur_px=8.0, blur_angle_deg=0.0), 0)
    row = blur[20, :, 0].astype(float)
    ramp = np.flatnonzero((row > 5) & (row < 250))
    assert 6 <= len(ramp) <= 9  # a horizontal stroke of 8 px smears the edge over ~8 px
    assert np.array_equal(blur[:, :10], edge[:, :10]) and np.array_equal(blur[:, 30:], edge[:, 30:])


def test_barrel_lens_is_opencvs_radial_model():
    """A padded pinhole image, distorted, comes back to the pinhole through cv2.undistort
    (what the structure-from-motion does with the estimated k1)."""
    import cv2

    from structuregs.capture.phone import distort, lens_padding, undistorted_pixels

    W, H, k1 = 160, 120, -0.1
    K = np.array([[0.85 * W, 0, W / 2], [0, 0.85 * W, H / 2], [0, 0, 1.0]])
    px, py = lens_padding(K, W, H, k1)
    assert px > 0 and py > 0
    rng = np.random.default_rng(0)
    big = cv2.GaussianBlur(
        rng.integers(0, 255, (H + 2 * py, W + 2 * px, 3)).astype(np.uint8), (0, 0), 2
    )
    photo = distort(big, K, (px, py), k1)
    assert photo.shape == (H, W, 3)
    back = cv2.undistort(photo, K, np.array([k1, 0, 0, 0.0]))
    inner = (slice(10, H - 10), slice(10, W - 10))
    pinhole = big[py : py + H, px : px + W]
    err = np.abs(back[inner].astype(float) - pinhole[inner]).mean()
    assert err < 3.0, err  # interpolation only
    assert np.abs(photo[inner].astype(float) - pinhole[inner]).mean() > 5 * err  # it did bend
    # the corners come from outside the photo's frame, so the render was padded for them
    src = undistorted_pixels(np.array([[0.0, 0.0], [W, H]]), K, k1)
    assert src[0, 0] < 0 and src[1, 0] > W
    xd = (src - K[:2, 2]) / K[0, 0]
    r2 = (xd**2).sum(1, keepdims=True)
    assert np.allclose(xd * (1 + k1 * r2) * K[0, 0] + K[:2, 2], [[0, 0], [W, H]], atol=1e-6)


def test_a_phone_capture_keeps_pinhole_cameras_and_records_the_lens(tmp_path):
    import cv2

    out = render_capture(
        "builtin:drawer",
        tmp_path / "cap",
        RenderConfig(
            views=2,
            width=240,
            height=180,
            scene="room",
            marker=MARKER,
            effects="phone,noise=0",
            progress=False,
        ),
    )
    meta = json.loads((out / "capture.json").read_text())["scene"]
    k1 = meta["lens"]["k1"]
    assert -0.12 <= k1 <= -0.05 and meta["effects"].startswith("exposure=1")
    draws = json.loads((out / "photos_effects.json").read_text())
    assert sorted(draws["photos"]) == ["end/0000", "end/0001", "start/0000", "start/0001"]
    cap = read_capture(out)
    v = cap.start.views[0]
    assert (v.camera.width, v.camera.height) == (240, 180)
    photo = np.asarray(Image.open(out / "photos" / "start" / "0000.jpg"))
    inner = (slice(15, 165), slice(15, 225))

    def mismatch(k: float) -> float:  # the photo undistorted with k against the capture's view
        back = cv2.undistort(photo, v.camera.K, np.array([k, 0, 0, 0.0]))
        return float(np.abs(back[inner].astype(float) - v.rgb[inner]).mean())

    # the photo is the capture's pinhole view bent by k1, no more and no less
    assert mismatch(k1) < 0.8 * min(mismatch(0.0), mismatch(2 * k1))
    q = draws["photos"]["start/0000"]["jpeg_quality"]
    assert 75 <= q <= 90
