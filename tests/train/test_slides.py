"""A motion that reads as a slide stays one under the gradient (``TrainConfig.slide_max_deg``):
rotation held at the identity, translation refined along a fixed axis; turns stay free."""

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from helpers.stage_inputs import tiny_train_config
from helpers.synth import drawer_capture
from structuregs.geometry import axis_angle_matrix, rotation_angle
from structuregs.model.types import RigidMotion
from structuregs.train.config import Schedule
from structuregs.train.setup import new_trainer, resolve_device
from structuregs.train.step import Trainer
from structuregs.train.trainer import fit_capture


@pytest.fixture(scope="module")
def tiny():
    return drawer_capture(n_views=4, size=20, n_gauss=400)


def _cfg(**kw):
    """Five steps refining the given motions from step 0 (no search)."""
    cfg = tiny_train_config(
        steps=5, views_per_step=2, gaussians_per_part=40, structure_points=128, checkpoint_every=5
    )
    return replace(cfg, **{"reference_state": 0, "keep_measured_motions": False, **kw})


def _tilted_slide() -> RigidMotion:
    """A slide along the drawer box's x axis by 0.2 m, 3 deg off it, with a 1.5 deg turn."""
    off = axis_angle_matrix(np.array([0.0, 0.0, 1.0]), np.radians(3.0))
    return RigidMotion(
        R=axis_angle_matrix(np.array([0.3, 1.0, 0.2]), np.radians(1.5)),
        t=off @ np.array([0.2, 0.0, 0.0]),
    )


def _fit(tmp_path, cap, boxes, motion, **kw):
    out = tmp_path / "fit"
    fit = fit_capture(cap, _cfg(**kw), out, boxes=boxes, motions={1: motion})
    return fit.movable[0].motion, json.loads((out / "train_info.json").read_text())


def test_a_slide_keeps_no_turn_and_its_box_axis(tmp_path, tiny):
    cap, boxes = tiny
    m, info = _fit(tmp_path, cap, boxes, _tilted_slide())
    np.testing.assert_allclose(m.R, np.eye(3), atol=1e-6)
    t = np.asarray(m.t)
    assert abs(t[1]) < 1e-6 and abs(t[2]) < 1e-6  # along the box's x axis, the world's x
    (rec,) = info["slides"]
    assert rec["part"] == 1 and rec["step"] == 0 and rec["box_axis"] == 0
    assert rec["turn_removed_deg"] == pytest.approx(1.5, abs=1e-3)
    assert 2.0 < rec["axis_turned_deg"] < 4.0
    assert abs(t[0] - rec["travel"]) > 1e-5  # the travel is refined
    assert info["slide_max_deg"] == 5.0


def test_a_turn_stays_free_and_off_frees_a_slide(tmp_path, tiny):
    cap, boxes = tiny
    door = RigidMotion(
        R=axis_angle_matrix(np.array([0.0, 0.0, 1.0]), np.radians(30.0)), t=np.zeros(3)
    )
    m, info = _fit(tmp_path / "turn", cap, boxes, door)
    assert info["slides"] == [] and np.abs(np.asarray(m.R) - door.R).max() > 1e-6
    slide = _tilted_slide()
    m, info = _fit(tmp_path / "off", cap, boxes, slide, slide_max_deg=None)
    assert info["slides"] == [] and info["slide_max_deg"] is None
    assert abs(rotation_angle(np.asarray(m.R)) - 1.5 * np.pi / 180) > 1e-7  # rotation refined


def test_a_slide_without_snapping_keeps_its_own_direction(tmp_path, tiny):
    cap, boxes = tiny
    slide = _tilted_slide()
    m, info = _fit(tmp_path, cap, boxes, slide, slide_snap_deg=0.0)
    np.testing.assert_allclose(m.R, np.eye(3), atol=1e-6)
    # the direction of the box centre's displacement at the start, held
    c = np.asarray(boxes[1].center)
    d = slide.R @ c + slide.t - c
    t = np.asarray(m.t)
    np.testing.assert_allclose(t / np.linalg.norm(t), d / np.linalg.norm(d), atol=1e-5)
    assert info["slides"][0]["box_axis"] is None


def test_a_searched_slide_is_held_from_the_search_step(tmp_path, tiny, monkeypatch):
    """The search's pick (here a slide with a 1.5-deg turn its refinement left) becomes a pure
    slide at the search step; a part left at rest by the search stays free."""
    import structuregs.train.motion_search as ms

    cap, boxes = tiny
    slide = _tilted_slide()

    def fake_search(model, data, render_fn, parts=None, **kw):
        model.set_motion(1, slide.R, slide.t)
        return [{"part": 1, "candidate": 1}]

    monkeypatch.setattr(ms, "search_motions", fake_search)
    cfg = replace(
        _cfg(keep_measured_motions=True),
        steps=4,
        schedule=Schedule(image_start=0, contact_stop=4, extent_stop=4, motion_search_step=2),
    )
    tr = new_trainer(cap, cfg, boxes, None, 0, resolve_device("cpu"))
    for _ in range(4):
        tr.train_step()
    assert list(tr.slide_axes) == [1] and tr.slides[0]["step"] == 2
    R1, t1 = (x.detach().double().numpy() for x in tr.model.motion())
    np.testing.assert_allclose(R1[1], np.eye(3), atol=1e-6)
    axis = np.asarray(tr.slide_axes[1])  # the box's x axis at step 2 (T0 trains too)
    assert axis[0] > np.cos(np.radians(5.0))
    np.testing.assert_allclose(t1[1], axis * float(axis @ t1[1]), atol=1e-6)
    # the hold survives a checkpoint
    back = Trainer.from_checkpoint(tr.checkpoint(), tr.data, cfg, torch.device("cpu"))
    assert back.slide_axes == tr.slide_axes and back.slides == tr.slides
    # at rest: no slide
    tr2 = new_trainer(cap, cfg, boxes, None, 0, resolve_device("cpu"))
    assert tr2.hold_slides([1]) == [] and tr2.slide_axes == {}


def test_a_slide_the_search_replaces_by_a_turn_is_freed(tiny, monkeypatch):
    """A given slide held from step 0 that the search (``verify_measured_motions``) replaces by
    a turn is no longer held: the turn's rotation is refined."""
    import structuregs.train.motion_search as ms

    cap, boxes = tiny
    door = axis_angle_matrix(np.array([0.0, 0.0, 1.0]), np.radians(30.0))

    def fake_search(model, data, render_fn, parts=None, **kw):
        model.set_motion(1, door, np.zeros(3))
        return [{"part": 1, "candidate": 5}]

    monkeypatch.setattr(ms, "search_motions", fake_search)
    sch = Schedule(
        image_start=0,
        contact_stop=4,
        extent_stop=4,
        motion_search_step=2,
        verify_measured_motions=True,
    )
    cfg = replace(_cfg(), steps=4, schedule=sch)
    tr = new_trainer(cap, cfg, boxes, {1: _tilted_slide()}, 0, resolve_device("cpu"))
    assert list(tr.slide_axes) == [1]
    for _ in range(4):
        tr.train_step()
    assert tr.slide_axes == {} and [r["step"] for r in tr.slides] == [0]
    R1 = tr.model.motion()[0][1].detach().double().numpy()
    assert np.abs(R1 - door).max() > 1e-6
