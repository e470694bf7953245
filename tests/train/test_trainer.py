import csv
import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from helpers.stage_inputs import tiny_train_config, two_step_fit_args
from helpers.synth import drawer_capture
from structuregs.capture.types import Capture, StateCapture, View  # noqa: E402
from structuregs.errors import FitError  # noqa: E402
from structuregs.model.io import load_fit  # noqa: E402
from structuregs.train.config import PAPER, QUICK, Schedule, TrainConfig, preset, with_steps  # noqa: E402
from structuregs.train.strategy import DensifyStrategy  # noqa: E402
from structuregs.train.trainer import Trainer, fit_capture, partial_dir  # noqa: E402


@pytest.fixture(scope="module")
def tiny():
    return drawer_capture(n_views=4, size=20, n_gauss=400)


def _tiny_cfg(**kw) -> TrainConfig:
    cfg = tiny_train_config(
        steps=6,
        views_per_step=2,
        gaussians_per_part=40,
        structure_points=128,
        checkpoint_every=2,
        densify=DensifyStrategy(
            refine_start_iter=1,
            refine_every=2,
            reset_every=4,
            refine_stop_iter=100,
            grow_grad2d=1e-6,
            max_gaussians=200,
        ),
    )
    return replace(cfg, **kw)


def test_presets_follow_the_paper_and_round_trip_through_json():
    p = preset("paper")
    assert p.steps == 10_000 and p.gaussians_per_part == 10_000 and p.image_size is None
    w = p.weights
    assert (w.image, w.ssim, w.coverage, w.margin, w.contact, w.extent) == (
        10.0,
        0.2,
        100.0,
        50.0,
        0.1,
        0.01,
    )
    assert (p.schedule.image_start, p.schedule.contact_stop, p.schedule.extent_stop) == (
        400,
        1500,
        1500,
    )
    assert (p.lr.means, p.lr.box, p.lr.motion) == (1.6e-2, 1e-2, 1e-2)
    assert p.densify.reset_every == 3000 and p.densify.refine_every == 100
    for cfg in (PAPER, QUICK):
        assert TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    short = with_steps(PAPER, 1000)
    assert (short.schedule.image_start, short.schedule.contact_stop, short.densify.reset_every) == (
        40,
        150,
        300,
    )
    with pytest.raises(Exception, match="unknown preset"):
        preset("fast")


def test_fit_writes_the_fit_folder_and_base_stays_fixed(tmp_path, tiny):
    cap, boxes = tiny
    out = tmp_path / "fit"
    fit = fit_capture(cap, _tiny_cfg(), out, boxes=boxes)
    for name in (
        "parts.json",
        "config.json",
        "losses.csv",
        "checkpoint.pt",
        "gaussians/part_0.ply",
        "gaussians/part_1.ply",
    ):
        assert (out / name).is_file(), name
    assert not partial_dir(out).exists()
    back = load_fit(out)
    assert np.array_equal(back.base.motion.R, np.eye(3)) and np.array_equal(
        back.base.motion.t, np.zeros(3)
    )
    mov = back.movable[0].motion
    assert np.linalg.norm(mov.t) > 0  # the movable part did move (gradients reached T1)
    with open(out / "losses.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["step"]) for r in rows] == list(range(6))
    assert float(rows[0]["image"]) > 0 and float(rows[0]["coverage"]) > 0
    assert (
        float(rows[0]["contact"]) >= 0 and float(rows[5]["extent"]) == 0.0
    )  # extent off at step 4
    assert TrainConfig.from_dict(json.loads((out / "config.json").read_text())) == _tiny_cfg()
    assert sum(len(p.gaussians) for p in fit.parts) == int(rows[-1]["num_gaussians"])


def test_resume_after_interrupt_equals_an_uninterrupted_run(tmp_path, tiny, monkeypatch):
    cap, boxes = tiny
    cfg = _tiny_cfg()
    ref = fit_capture(cap, cfg, tmp_path / "a", boxes=boxes)

    original = Trainer.train_step

    def interrupted(self):
        if self.step == 3:
            raise KeyboardInterrupt
        return original(self)

    monkeypatch.setattr(Trainer, "train_step", interrupted)
    out = tmp_path / "b"
    with pytest.raises(KeyboardInterrupt):
        fit_capture(cap, cfg, out, boxes=boxes)
    assert not out.exists() and (partial_dir(out) / "checkpoint.pt").is_file()
    assert torch.load(partial_dir(out) / "checkpoint.pt", weights_only=False)["step"] == 3
    monkeypatch.setattr(Trainer, "train_step", original)
    res = fit_capture(cap, cfg, out, resume=True)
    assert not partial_dir(out).exists()
    for a, b in zip(ref.parts, res.parts):
        assert len(a.gaussians) == len(b.gaussians)
        assert np.allclose(a.gaussians.means, b.gaussians.means, atol=1e-6)
        assert np.allclose(a.gaussians.opacities, b.gaussians.opacities, atol=1e-6)
        assert np.allclose(a.motion.t, b.motion.t, atol=1e-7) and np.allclose(
            a.box.center, b.box.center, atol=1e-7
        )
    # the same losses; the training clock goes on across the resume
    ra, rb = (
        list(csv.DictReader((d / "losses.csv").read_text().splitlines()))
        for d in (tmp_path / "a", out)
    )
    assert [{k: v for k, v in r.items() if k != "seconds"} for r in ra] == [
        {k: v for k, v in r.items() if k != "seconds"} for r in rb
    ]
    clock = [float(r["seconds"]) for r in rb]
    assert clock == sorted(clock) and clock[-1] > 0


def _with_views(cap: Capture, state: int, views) -> Capture:
    states = list(cap.states)
    states[state] = StateCapture(states[state].name, views)
    return Capture(states=tuple(states), gt=cap.gt)


def test_bad_inputs_raise_fit_error_and_write_nothing(tmp_path, tiny):
    cap, boxes = tiny
    out = tmp_path / "fit"
    v = cap.start.views[1]
    empty = View(v.name, v.rgb, np.zeros_like(v.mask), v.camera)
    cases = {
        "empty object mask": _with_views(cap, 0, [cap.start.views[0], empty]),
        "state 1 .*no views": _with_views(cap, 1, []),
    }
    from structuregs.capture.types import Camera

    small = cap.end.views[0]
    cam = Camera(small.camera.K, small.camera.viewmat, 12, 12)
    odd = View("odd", small.rgb[:12, :12], small.mask[:12, :12], cam)
    cases["differ in size"] = _with_views(cap, 1, [cap.end.views[1], odd])
    for msg, bad in cases.items():
        with pytest.raises(FitError, match=msg):
            fit_capture(bad, _tiny_cfg(), out, boxes=boxes)
        assert not out.exists() and not partial_dir(out).exists()
    with pytest.raises(FitError, match="num-parts 3"):
        fit_capture(cap, _tiny_cfg(num_parts=3), out, boxes=boxes)
    assert not out.exists()
    out.mkdir()
    with pytest.raises(FitError, match="exists"):
        fit_capture(cap, _tiny_cfg(), out, boxes=boxes)


def test_num_parts_larger_than_the_clusters_found(tmp_path):
    cap, _ = drawer_capture(n_views=10, size=32, n_gauss=1000)
    out = tmp_path / "fit"
    with pytest.raises(FitError, match="num_parts=4|num-parts 4"):
        fit_capture(cap, _tiny_cfg(num_parts=4), out)
    assert not out.exists() and not partial_dir(out).exists()


def test_cli_fit_writes_outputs_and_refuses_to_overwrite(tmp_path):
    from typer.testing import CliRunner

    from structuregs.capture.io import write_capture
    from structuregs.cli import app

    cap, _ = drawer_capture(n_views=10, size=32, n_gauss=1000)
    cap.meta = {}  # the synthetic scene's tensors are not part of a capture folder
    cdir = write_capture(cap, tmp_path / "cap")
    out = tmp_path / "fit"
    args = two_step_fit_args(cdir, out, image_size=24)
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output + repr(r.exception)
    assert (out / "parts.json").is_file() and (out / "gaussians" / "part_1.ply").is_file()
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["preset"] == "quick" and cfg["steps"] == 2 and cfg["image_size"] == 24
    # the init the fit started from, reusable with `fit --init`
    from structuregs.model.init_io import load_init

    assert len(load_init(out / "init.json").boxes) == 2
    assert json.loads((out / "init.json").read_text())["diagnostics"]["point_source"] == "hull"
    assert not (tmp_path / "fit.partial").exists()
    r = CliRunner().invoke(app, args)
    assert r.exit_code != 0 and "exists" in str(r.exception)


def test_end_state_as_reference_with_motion_search(tmp_path, tiny):
    cap, boxes = tiny
    # the drawer's box at the end state (moved by the synthetic travel) as the init would give it
    from structuregs.model.types import OrientedBox

    travel = cap.gt.joints[0].amount
    end_boxes = [
        boxes[0],
        OrientedBox(boxes[1].center + [travel, 0, 0], boxes[1].rotation, boxes[1].half_extents),
    ]
    cfg = _tiny_cfg(
        reference_state=1,
        steps=5,
        schedule=Schedule(image_start=0, contact_stop=4, extent_stop=4, motion_search_step=3),
    )
    out = tmp_path / "fit"
    fit = fit_capture(cap, cfg, out, boxes=end_boxes)
    info = json.loads((out / "train_info.json").read_text())
    assert info["reference_state"] == 1 and len(info["motion_search"]) == 1
    assert np.array_equal(fit.base.motion.R, np.eye(3))
    mov = fit.movable[0]
    # exported at the capture's state 0: T1 maps the state-0 box onto (about) the end box
    moved_center = mov.motion.apply(mov.box.center[None])[0]
    assert np.linalg.norm(moved_center - end_boxes[1].center) < 0.05
    assert mov.box.contains(mov.gaussians.means, pad=1e-4).all()
