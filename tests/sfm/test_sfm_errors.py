"""Bad photo sets through `structuregs sfm`: a clear one-line error (exit 2) that names the
files, and no output folder left behind."""

import shutil

import numpy as np
import pytest
from PIL import Image

from structuregs.capture.render import RenderConfig, render_capture


def _run(photos, out, *extra):
    import sys

    from structuregs.cli import main  # turns project errors into exit 2

    argv = ["structuregs", "sfm", str(photos), "--out", str(out), "--quiet", *extra]
    old = sys.argv
    sys.argv = argv
    try:
        with pytest.raises(SystemExit) as e:
            main()
    finally:
        sys.argv = old
    return e.value.code


@pytest.fixture(scope="module")
def small_room(tmp_path_factory):
    root = tmp_path_factory.mktemp("sfm_err")
    a = render_capture(
        "builtin:drawer",
        root / "a",
        RenderConfig(views=8, width=320, height=240, scene="room", seed=0, progress=False),
    )
    return root, a


def test_corrupt_photo_is_named_and_nothing_is_written(small_room, tmp_path, capsys):
    root, a = small_room
    photos = tmp_path / "photos"
    shutil.copytree(a / "photos", photos)
    bad = photos / "end" / "0003.jpg"
    bad.write_bytes(bad.read_bytes()[:2000])
    assert _run(photos, tmp_path / "cap") == 2
    err = capsys.readouterr().err
    assert "0003.jpg" in err and "cannot be read" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "cap").exists()
    assert not list(tmp_path.glob(".cap*"))


def test_a_state_that_does_not_register(small_room, tmp_path, capsys):
    """The open state's photos show a blank wall: nothing ties them to the closed state."""
    root, a = small_room
    photos = tmp_path / "photos"
    shutil.copytree(a / "photos" / "start", photos / "start")
    (photos / "end").mkdir()
    rng = np.random.default_rng(0)
    exif = Image.open(photos / "start" / "0000.jpg").getexif()  # the same phone
    for i in range(8):
        img = np.full((240, 320, 3), 128, np.uint8) + rng.integers(
            0, 3, (240, 320, 3), dtype=np.uint8
        )
        Image.fromarray(img).save(photos / "end" / f"{i:04d}.jpg", exif=exif)
    assert _run(photos, tmp_path / "cap") == 2
    err = capsys.readouterr().err
    assert "'end'" in err and "textured background" in err
    assert not (tmp_path / "cap").exists()


def test_photos_that_do_not_overlap(small_room, tmp_path, capsys):
    """Start and end photographed in two different rooms: two models, or one state unposed."""
    root, a = small_room
    b = render_capture(
        "builtin:laptop",
        root / "b",
        RenderConfig(views=8, width=320, height=240, scene="room", seed=7, progress=False),
    )
    photos = tmp_path / "photos"
    shutil.copytree(a / "photos" / "start", photos / "start")
    shutil.copytree(b / "photos" / "end", photos / "end")
    assert _run(photos, tmp_path / "cap") == 2
    err = capsys.readouterr().err
    assert ("separate models" in err) or ("could be posed together" in err), err
    assert not (tmp_path / "cap").exists()
