"""`structuregs init` writes init.json; `structuregs fit --init` starts from its boxes."""

import json

import numpy as np
import pytest

from helpers.synth import drawer_capture
from structuregs.errors import FitError
from structuregs.model.init import InitConfig, initialize_parts
from structuregs.model.init_io import load_init, save_init
from structuregs.model.types import OrientedBox, RigidMotion


def _box(c, h=(0.1, 0.2, 0.3), angle=0.3):
    ca, sa = np.cos(angle), np.sin(angle)
    R = np.array([[ca, -sa, 0], [sa, ca, 0], [0, 0, 1.0]])
    return OrientedBox(center=np.asarray(c, float), rotation=R, half_extents=np.asarray(h, float))


def test_round_trip_keeps_boxes_and_state(tmp_path):
    boxes = [_box([0, 0, 0]), _box([0.5, -0.2, 0.1], angle=-1.0)]
    R = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    p = save_init(
        tmp_path / "init.json",
        boxes,
        1,
        diagnostics={"note": np.float32(1.5)},
        motions={1: RigidMotion(R=R, t=np.array([0.1, 0.2, 0.3]))},
    )
    f = load_init(p)
    back, state = f.boxes, f.moving_state
    assert state == 1 and len(back) == 2 and set(f.motions) == {1}
    np.testing.assert_allclose(f.motions[1].R, R, atol=1e-9)
    np.testing.assert_allclose(f.motions[1].t, [0.1, 0.2, 0.3], atol=1e-9)
    for a, b in zip(boxes, back):
        np.testing.assert_allclose(a.center, b.center, atol=1e-8)
        np.testing.assert_allclose(a.rotation, b.rotation, atol=1e-8)
        np.testing.assert_allclose(a.half_extents, b.half_extents, atol=1e-8)
    assert [f.name for f in tmp_path.iterdir()] == ["init.json"]  # no temporary file left


@pytest.mark.parametrize(
    "edit,match",
    [
        (lambda d: d.update(format="other"), "not a structuregs init file"),
        (lambda d: d.update(moving_state=2), "moving_state"),
        (lambda d: d["parts"].pop(), "at least one movable box"),
        (lambda d: d["parts"][1].update(half_extents=[0.1, 0.0, 0.1]), "'part_1' has half_extents"),
        (
            lambda d: d["parts"][0].update(rotation=[[2, 0, 0], [0, 1, 0], [0, 0, 1]]),
            "'base' rotation",
        ),
        (lambda d: d["parts"][1].pop("center"), "'part_1' needs center"),
        (
            lambda d: d["parts"][1].update(
                motion={"R": [[1, 0, 0], [0, 1, 0], [0, 0, -1]], "t": [0, 0, 0]}
            ),
            "'part_1' motion R",
        ),
    ],
)
def test_bad_init_files_name_the_file_and_part(tmp_path, edit, match):
    p = save_init(tmp_path / "init.json", [_box([0, 0, 0]), _box([1, 0, 0])], 0)
    d = json.loads(p.read_text())
    edit(d)
    p.write_text(json.dumps(d))
    with pytest.raises(FitError, match=match) as e:
        load_init(p)
    assert str(p) in str(e.value)


def test_cli_init_then_fit_from_an_edited_init(tmp_path):
    from typer.testing import CliRunner

    from structuregs.capture.io import read_capture, write_capture
    from structuregs.cli import app

    cap, _ = drawer_capture(n_views=10, size=32, n_gauss=1000)
    cap.meta = {}
    cdir = write_capture(cap, tmp_path / "cap")
    init = tmp_path / "init.json"
    r = auto = CliRunner().invoke(app, ["init", str(cdir), "--out", str(init)])
    assert r.exit_code == 0, r.output + repr(r.exception)
    f = load_init(init)
    boxes, state = f.boxes, f.moving_state
    ref = initialize_parts(read_capture(cdir), InitConfig())
    assert len(boxes) == len(ref.boxes) == 2 and state == ref.diagnostics["moving_state"]
    np.testing.assert_allclose(boxes[1].center, ref.boxes[1].center, atol=1e-8)
    r = CliRunner().invoke(app, ["init", str(cdir), "--out", str(init)])
    assert r.exit_code != 0 and "exists" in str(r.exception)
    r = CliRunner().invoke(
        app, ["init", str(cdir), "--out", str(tmp_path / "x.json"), "--motion-estimate", "yes"]
    )
    assert r.exit_code != 0 and "--motion-estimate" in str(r.exception)
    assert not (tmp_path / "x.json").exists()
    # hull points only: "auto" measures no motion, "on" does (and reports its score)
    assert "motions from the points" not in auto.output
    r = CliRunner().invoke(
        app, ["init", str(cdir), "--out", str(tmp_path / "on.json"), "--motion-estimate", "on"]
    )
    assert r.exit_code == 0, r.output + repr(r.exception)
    assert "motions from the points: part 1" in r.output and "score" in r.output

    # move the drawer's box 0.3 m sideways: a 1-step fit must start (and stay) there
    d = json.loads(init.read_text())
    d["parts"][1]["center"][0] += 0.3
    d["moving_state"] = 0
    init.write_text(json.dumps(d))
    out = tmp_path / "fit"
    r = CliRunner().invoke(
        app,
        [
            "fit",
            str(cdir),
            "--out",
            str(out),
            "--init",
            str(init),
            "--steps",
            "1",
            "--device",
            "cpu",
            "--no-progress",
            "--image-size",
            "24",
        ],
    )
    assert r.exit_code == 0, r.output + repr(r.exception)
    parts = json.loads((out / "parts.json").read_text())["parts"]
    assert len(parts) == 2
    assert (
        np.linalg.norm(np.asarray(parts[1]["box"]["center"]) - np.asarray(d["parts"][1]["center"]))
        < 0.03
    )
    assert json.loads((out / "config.json").read_text())["reference_state"] == 0

    bad = tmp_path / "missing.json"
    out2 = tmp_path / "fit2"
    r = CliRunner().invoke(
        app, ["fit", str(cdir), "--out", str(out2), "--init", str(bad), "--device", "cpu"]
    )
    assert r.exit_code != 0 and "initialization file not found" in str(r.exception)
    assert not out2.exists()


def _tiny_config(**kw):
    """Four steps of a few Gaussians, a render search at step 2 (skipped for given motions)."""
    from dataclasses import replace

    from structuregs.train.config import QUICK, Schedule

    return replace(
        QUICK,
        steps=4,
        image_size=None,
        views_per_step=2,
        gaussians_per_part=40,
        structure_points=128,
        device="cpu",
        schedule=Schedule(image_start=0, contact_stop=4, extent_stop=4, motion_search_step=2),
        **kw,
    )


@pytest.mark.parametrize("keep", [True, False])
def test_given_motions_are_kept_or_refined(tmp_path, keep):

    from structuregs.train.trainer import fit_capture

    cap, boxes = drawer_capture(n_views=4, size=20, n_gauss=400)
    t = np.array([0.03, -0.02, 0.01])
    cfg = _tiny_config(reference_state=0, keep_measured_motions=keep)
    fit = fit_capture(
        cap, cfg, tmp_path / "fit", boxes=boxes, motions={1: RigidMotion(R=np.eye(3), t=t)}
    )
    moved = float(np.abs(np.asarray(fit.movable[0].motion.t) - t).max())
    if keep:
        assert moved < 1e-6  # and no render search replaced it (motion_search_step=2 is skipped)
    else:
        assert moved > 1e-4


@pytest.mark.parametrize(
    "steps,keep,refined", [(4, False, True), (2, False, False), (4, True, False)]
)
def test_stereo_motions_are_held_until_the_search_step(tmp_path, steps, keep, refined):
    """A motion measured on stereo points (``released``) is held through the warm-up and
    refined by the gradient from the search step on (step 2 of 4; a 2-step fit never gets
    there), not searched; ``keep_stereo_motions`` holds it for the whole fit."""
    from dataclasses import replace

    from structuregs.train.trainer import fit_capture

    cap, boxes = drawer_capture(n_views=4, size=20, n_gauss=400)
    t = np.array([0.03, -0.02, 0.01])
    cfg = replace(_tiny_config(reference_state=0, keep_stereo_motions=keep), steps=steps)
    out = tmp_path / "fit"
    fit = fit_capture(
        cap, cfg, out, boxes=boxes, motions={1: RigidMotion(R=np.eye(3), t=t)}, released=[1]
    )
    moved = float(np.abs(np.asarray(fit.movable[0].motion.t) - t).max())
    info = json.loads((out / "train_info.json").read_text())
    assert info["motion_search"] == []  # not searched
    assert info.get("released_motions", []) == ([1] if refined else [])
    assert (moved > 1e-4) if refined else (moved < 1e-6)


def test_released_motions_round_trip(tmp_path):
    boxes = [_box([0, 0, 0]), _box([0.5, -0.2, 0.1]), _box([-0.5, 0.2, 0.1])]
    m = RigidMotion(R=np.eye(3), t=np.array([0.1, 0.0, 0.0]))
    p = save_init(tmp_path / "init.json", boxes, 1, motions={1: m, 2: m}, released=[2])
    d = json.loads(p.read_text())
    assert "refine_after_search" not in d["parts"][1]["motion"]
    assert d["parts"][2]["motion"]["refine_after_search"] is True
    assert load_init(p).released == [2]
