"""Photo folder checks: clear errors naming the file before any costly work."""

import numpy as np
import pytest
from PIL import Image

from structuregs.errors import CaptureError
from structuregs.sfm.photos import prepare_images, scan_photos
from structuregs.sfm.stage import is_photo_folder


def _photo(path, size=(64, 48), f35=None, make="Phone", seed=0, orientation=None):
    rgb = np.random.default_rng(seed).integers(0, 255, (size[1], size[0], 3), dtype=np.uint8)
    exif = Image.Exif()
    exif[0x010F], exif[0x0110] = make, "X1"
    if orientation:
        exif[0x0112] = orientation
    if f35:
        exif[0x8769] = {0xA405: f35}
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(rgb).save(path, exif=exif, quality=90)


def _folder(root, n=4, **kw):
    for s in ("start", "end"):
        for i in range(n):
            _photo(root / s / f"IMG_{i:04d}.jpg", seed=i, **kw)
    return root


def test_a_good_folder(tmp_path):
    root = _folder(tmp_path / "p", f35=28)
    (root / "start" / "notes.txt").write_text("not a photo")
    photos = scan_photos(root)
    assert [len(photos[s]) for s in ("start", "end")] == [4, 4]
    p = photos["start"][0]
    assert p.name == "start/IMG_0000.jpg" and p.camera == "Phone X1"
    assert p.focal_px == pytest.approx(28 / np.hypot(36, 24) * np.hypot(64, 48))
    assert is_photo_folder(root)


def test_rotated_photos_are_read_upright(tmp_path):
    root = _folder(tmp_path / "p", orientation=6)
    photos = scan_photos(root)
    assert (photos["start"][0].width, photos["start"][0].height) == (48, 64)
    scale = prepare_images(photos, tmp_path / "w", max_size=32)
    assert scale == pytest.approx(0.5)
    assert Image.open(tmp_path / "w" / "start" / "IMG_0000.jpg").size == (24, 32)


@pytest.mark.parametrize(
    "case, message",
    [
        ("no_end", "has no 'end/' folder"),
        ("empty_state", "holds no JPEG/PNG photos"),
        ("too_few", "at least 3 are needed"),
        ("corrupt", "cannot be read"),
        ("mixed_size", "photos of different cameras are mixed"),
        ("mixed_camera", "photos of different cameras are mixed"),
    ],
)
def test_bad_folders(tmp_path, case, message):
    root = _folder(tmp_path / "p")
    if case == "no_end":
        for f in (root / "end").iterdir():
            f.unlink()
        (root / "end").rmdir()
    elif case == "empty_state":
        for f in (root / "end").iterdir():
            f.unlink()
    elif case == "too_few":
        for f in sorted((root / "end").iterdir())[1:]:
            f.unlink()
    elif case == "corrupt":
        f = root / "end" / "IMG_0002.jpg"
        f.write_bytes(f.read_bytes()[: len(f.read_bytes()) // 3])
    elif case == "mixed_size":
        _photo(root / "end" / "IMG_0009.jpg", size=(80, 48))
    elif case == "mixed_camera":
        _photo(root / "end" / "IMG_0009.jpg", make="Other")
    with pytest.raises(CaptureError, match=message) as e:
        scan_photos(root)
    if case in ("corrupt",):
        assert "IMG_0002.jpg" in str(e.value)
    if case.startswith("mixed"):
        assert "IMG_0009.jpg" in str(e.value)
    assert "\n" not in str(e.value)


def test_capture_folders_are_not_photo_folders(tmp_path):
    root = _folder(tmp_path / "p")
    (root / "capture.json").write_text("{}")
    assert not is_photo_folder(root)
    assert not is_photo_folder(tmp_path / "missing")


def test_user_masks_are_found_resized_and_checked(tmp_path):
    from structuregs.errors import CaptureError
    from structuregs.sfm.masks import user_mask

    masks = tmp_path / "masks"
    (masks / "start").mkdir(parents=True)
    m = np.zeros((48, 64), np.uint8)
    m[10:30, 20:50] = 255
    Image.fromarray(m).save(masks / "start" / "IMG_0001.png")
    got = user_mask(masks, "start", "IMG_0001.jpg", (32, 24))  # the working size (W, H)
    assert got.shape == (24, 32) and got.dtype == bool
    assert abs(got.mean() - m.astype(bool).mean()) < 0.02
    assert user_mask(masks, "start", "IMG_0002.jpg", (32, 24)) is None  # automatic for this one
    Image.fromarray(np.zeros((48, 64), np.uint8)).save(masks / "start" / "IMG_0003.png")
    with pytest.raises(CaptureError, match="IMG_0003.png is empty"):
        user_mask(masks, "start", "IMG_0003.jpg", (32, 24))
