"""Photos in, asset out: a built-in object rendered as phone photos in a room, with a printed
marker on the floor, through ``structuregs run PHOTOS`` with no cameras and no masks given.

The photos are a phone's (``--effects``): exposure and white balance per photo, vignetting,
shot and read noise, motion blur on some, JPEG quality 75-90 and a barrel lens (k1 -0.059) that
the structure-from-motion estimates; not the plainer floor, on which photos of the drawer's
look-alike sides are matched to each other and the poses fold (the run stops with an error),
nor the clutter, the hand and the lamp (with the clutter and the hand one mask is flagged and
the drawer comes out revolute). The photo folder holds JPEGs only; the truth (cameras, masks,
joints) stays beside it in the rendered capture.
Acceptance bounds: every photo registered, joint types right, axis < 2 deg, pivot < 2 cm,
travel/angle < 5 %, scale within 1 %, the lens' k1 within 0.01.
"""

import json

import numpy as np
import pytest

from helpers.joint_eval import estimate_errors, joints_ok
from helpers.photo_bed import MARKER, render_photo_bed, run_photos

EFFECTS = "phone,floor=0,clutter=0,hand=0,light=0"


def _centres(cap) -> dict:
    return {f"{st.name}/{v.name}": v.camera.center for st in cap.states for v in st.views}


@pytest.fixture(scope="module")
def photo_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("photos_e2e")
    truth = render_photo_bed("builtin:drawer", root / "truth", views=30, effects=EFFECTS)
    output = run_photos(truth / "photos", root / "out", num_parts=2)
    return truth, root / "out", output


def test_every_photo_is_registered_in_metric_scale(photo_run):
    from structuregs.capture.io import read_capture
    from structuregs.sfm.frame import similarity

    truth, out, _ = photo_run
    rep = json.loads((out / "capture" / "sfm.json").read_text())
    assert rep["registered"] == {"start": [30, 30], "end": [30, 30]}
    assert rep["frame"]["source"] == "marker" and rep["frame"]["metric"]
    # the phone's barrel lens, estimated with the poses (the capture's cameras are pinhole)
    k1 = json.loads((truth / "capture.json").read_text())["scene"]["lens"]["k1"]
    assert abs(rep["camera"]["distortion"][0] - k1) < 0.01, (rep["camera"], k1)
    got, true = _centres(read_capture(out / "capture")), _centres(read_capture(truth))
    keys = sorted(true)
    assert sorted(got) == keys
    s, R, t = similarity(np.stack([got[k] for k in keys]), np.stack([true[k] for k in keys]))
    assert abs(s - 1) < 0.01  # metric scale from the marker
    # and the marker's frame is the truth's frame: no alignment needed
    err = np.linalg.norm(np.stack([got[k] - true[k] for k in keys]), axis=1)
    assert np.median(err) < 0.02


def test_masks_match_the_true_masks(photo_run):
    from structuregs.capture.io import read_capture
    from structuregs.sfm.masks import iou

    truth, out, _ = photo_run
    got, true = read_capture(out / "capture"), read_capture(truth)
    ious = [
        iou(a.mask, b.mask)
        for sa, sb in zip(got.states, true.states)
        for a, b in zip(sa.views, sb.views)
    ]
    print(f"mask IoU mean {np.mean(ious):.3f} min {np.min(ious):.3f}")
    assert np.mean(ious) > 0.9 and np.min(ious) > 0.7
    # and the run does not call right masks unreliable
    rep = json.loads((out / "capture" / "sfm.json").read_text())["masks"]
    assert rep["reliable"] and rep["unreliable_photos"] == [], rep["unreliable_photos"]
    assert (out / "capture" / "sfm" / "masks.jpg").is_file()
    assert "Capture from photos" in (out / "report.html").read_text()


def test_joints_within_bounds(photo_run):
    """The run's joints (refined against the photos' depth maps) against the truth."""
    from structuregs.articulate import read_joints
    from structuregs.capture.io import read_capture

    truth, out, _ = photo_run
    gt = read_capture(truth).gt
    joints = read_joints(out / "articulate" / "joints.json")
    rows = estimate_errors(joints, gt)
    print(*rows, *(j.refinement for j in joints), sep="\n")
    assert all(j.refinement is not None and j.refinement.used for j in joints), joints
    assert len(rows) == len(gt.joints) and joints_ok(rows), rows


def test_the_same_photos_and_seed_give_the_same_model(photo_run, tmp_path):
    """Two structure-from-motion runs of the same photos, bit for bit: the photo ids follow the
    names (not the extractor threads' timing), and the matcher's search is single-threaded.
    The second run's photos carry names with spaces (which COLMAP's pairs list cannot hold):
    they reach COLMAP as numbered links, in the same order, and come back under their names."""
    import shutil
    import sqlite3

    from structuregs.sfm.config import SfmConfig
    from structuregs.sfm.reconstruct import run_colmap

    truth, _, _ = photo_run
    names = [f"{s}/{i:04d}.jpg" for s in ("start", "end") for i in range(0, 30, 5)]
    spaced = {n: n.replace("/", "/IMG ") for n in names}
    for n, m in spaced.items():
        (tmp_path / "spaced" / m).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(truth / "photos" / n, tmp_path / "spaced" / m)
    cfg = SfmConfig(progress=False)
    runs = []
    for k, photos, given in (
        ("a", truth / "photos", names),
        ("b", tmp_path / "spaced", [spaced[n] for n in names]),
    ):
        (tmp_path / k).mkdir()
        runs.append(run_colmap(photos, given, tmp_path / k, cfg, None, {}, lambda _: None))
        con = sqlite3.connect(tmp_path / k / "database.db")
        ids = [n for (n,) in con.execute("SELECT name FROM images ORDER BY image_id")]
        con.close()
        assert len(ids) == len(names) and ids == sorted(ids)  # ids in name order
        assert (ids == sorted(names)) == (k == "a")  # the spaced names went in as links
    a, b = runs
    assert sorted(b.cams) == sorted(spaced[n] for n in a.cams) and len(a.cams) >= 10
    for n in a.cams:
        assert np.array_equal(a.cams[n][2], b.cams[spaced[n]][2]), n
    assert np.array_equal(a.points, b.points)
    assert b.observers == [sorted(spaced[n] for n in obs) for obs in a.observers]


def test_eval_compares_in_the_marker_frame(photo_run):
    from typer.testing import CliRunner

    from structuregs.cli import app

    truth, out, _ = photo_run
    res = CliRunner().invoke(
        app,
        ["eval", str(out), "--gt", str(truth / "gt.json"), "--json", str(out / "eval_cli.json")],
    )
    assert res.exit_code == 0, res.output
    assert "marker's frame" in res.output
    d = json.loads((out / "eval_cli.json").read_text())
    assert d["config"]["alignment"]["mode"] == "marker"
    assert d["summary"]["type_accuracy"] == 1.0


def test_a_rerun_reuses_the_capture_and_wrong_marker_is_an_error(photo_run):
    from PIL import Image
    from typer.testing import CliRunner

    from structuregs.capture.io import read_capture
    from structuregs.capture.markers import MarkerSpec
    from structuregs.cli import app
    from structuregs.errors import CaptureError
    from structuregs.sfm.frame import detect_marker, marker_frame

    truth, out, _ = photo_run
    before = (out / "capture" / "sfm.json").stat().st_mtime_ns
    res = CliRunner().invoke(
        app,
        ["run", str(truth / "photos"), "--out", str(out), "--from", "report", "--marker", MARKER],
    )
    assert res.exit_code == 0, res.output
    assert "reusing" in res.output
    assert (out / "capture" / "sfm.json").stat().st_mtime_ns == before
    # a marker id that is not in the photos: a clear error naming the marker
    cap = read_capture(out / "capture")
    images = {
        f"{st.name}/{v.name}": np.asarray(Image.open(truth / "photos" / st.name / f"{v.name}.jpg"))
        for st in cap.states
        for v in st.views
    }
    cams = {
        f"{st.name}/{v.name}": (v.camera.K, v.camera.viewmat) for st in cap.states for v in st.views
    }
    wrong = MarkerSpec.parse("DICT_4X4_50:7:0.2")
    with pytest.raises(CaptureError, match="DICT_4X4_50:7:0.2 was found in 0 of 60"):
        marker_frame(detect_marker(images, wrong), cams, wrong, len(cams))


@pytest.mark.slow
def test_partnet_cabinet_from_photos(tmp_path, partnet_dir):
    """PartNet cabinet 40147 (a door and a drawer) as 30 + 30 phone-like photos: the same
    acceptance bounds as the built-in. The run is the same for the same seed (the default, 0).
    Over seeds 0-5, five met the bounds and one fitted the door 6 deg off, which its joints'
    confidence then flags (BENCHMARKS.md)."""
    from typer.testing import CliRunner

    from structuregs.articulate import read_joints
    from structuregs.capture.io import read_capture
    from structuregs.capture.render import RenderConfig, render_capture
    from structuregs.cli import app

    marker = "DICT_4X4_50:0:0.3"
    truth = render_capture(
        partnet_dir / "sapien_storage_40147",
        tmp_path / "truth",
        RenderConfig(views=30, width=480, height=360, scene="room", marker=marker, progress=False),
    )
    res = CliRunner().invoke(
        app,
        [
            "run",
            str(truth / "photos"),
            "--out",
            str(tmp_path / "out"),
            "--preset",
            "quick",
            "--marker",
            marker,
            "--num-parts",
            "3",
        ],
    )
    assert res.exit_code == 0, res.output
    rep = json.loads((tmp_path / "out" / "capture" / "sfm.json").read_text())
    assert rep["registered"] == {"start": [30, 30], "end": [30, 30]}
    # the open door's wedge keeps the voted hull loose; the right masks are not flagged for it
    assert rep["masks"]["reliable"], rep["masks"]["unreliable_photos"]
    gt = read_capture(truth).gt
    rows = estimate_errors(read_joints(tmp_path / "out" / "articulate" / "joints.json"), gt)
    print(*rows, sep="\n")
    assert len(rows) == 2 and joints_ok(rows), rows
