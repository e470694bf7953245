"""Too few photos posed: ``structuregs sfm`` stops with what did not register and what to do,
instead of failing later on the marker, the masks or the stereo, and writes nothing."""

import pytest

from structuregs.errors import CaptureError
from structuregs.sfm.stage import check_registered


def _names(state: str, n: int) -> list[str]:
    return [f"{state}/{i:04d}.jpg" for i in range(n)]


def test_half_of_each_state_posed_is_enough():
    photos = {"start": _names("start", 10), "end": _names("end", 10)}
    check_registered({"start": photos["start"][:5], "end": photos["end"]}, photos)


def test_a_state_with_fewer_than_half_posed_names_its_photos_and_the_advice():
    photos = {"start": _names("start", 10), "end": _names("end", 10)}
    reg = {"start": photos["start"][:3], "end": photos["end"][:9]}
    with pytest.raises(CaptureError) as e:
        check_registered(reg, photos)
    msg = str(e.value)
    assert "3 of 10 'start' photos" in msg and "'end'" not in msg.split("(")[0]
    assert "start/0003.jpg, start/0004.jpg, start/0005.jpg, start/0006.jpg and 3 more" in msg
    assert "10-20 degrees" in msg


@pytest.mark.slow
def test_ten_photos_around_a_room_object_stop_at_the_sfm(tmp_path):
    """The room test bed's walk at 10 photos per state (36 deg apart, every phone effect):
    the run stops in the sfm stage with the registration error and leaves no capture."""
    from typer.testing import CliRunner

    from helpers.photo_bed import MARKER, render_photo_bed
    from structuregs.cli import app

    truth = render_photo_bed("builtin:drawer", tmp_path / "truth", views=10, effects="phone")
    out = tmp_path / "out"
    args = ["run", str(truth / "photos"), "--out", str(out), "--preset", "quick"]
    res = CliRunner().invoke(app, [*args, "--marker", MARKER, "--num-parts", "2"])
    assert isinstance(res.exception, CaptureError), (res.output, res.exception)
    msg = str(res.exception)  # ``structuregs`` prints it as one "error: ..." line
    assert msg.startswith("structure-from-motion posed only") and "10-20 degrees" in msg
    assert not (out / "capture" / "sfm.json").exists()
