"""A resumed fit continues with its saved config (the Ctrl-C hint names no options), and a fit
that could not recover any joint is refused up front."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from helpers.synth import drawer_capture
from structuregs.capture.io import write_capture
from structuregs.cli import app
from structuregs.errors import FitError
from structuregs.train.trainer import Trainer, partial_dir


@pytest.fixture(scope="module")
def cap_dir(tmp_path_factory):
    cap, _ = drawer_capture(n_views=4, size=20, n_gauss=400)
    cap.meta = {}
    return write_capture(cap, tmp_path_factory.mktemp("cap") / "cap")


def test_following_the_interrupt_hint_resumes_the_saved_20_step_run(tmp_path, cap_dir, monkeypatch):
    out = tmp_path / "fit"
    args = [
        "fit",
        str(cap_dir),
        "--out",
        str(out),
        "--steps",
        "20",
        "--device",
        "cpu",
        "--no-progress",
        "--image-size",
        "16",
    ]
    original = Trainer.train_step

    def interrupted(self):
        if self.step == 7:
            raise KeyboardInterrupt
        return original(self)

    monkeypatch.setattr(Trainer, "train_step", interrupted)
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 130
    hint = r.output.strip().splitlines()[-1]
    assert "resume with: structuregs fit" in hint and "--steps" not in hint
    saved = json.loads((partial_dir(out) / "checkpoint.json").read_text())
    assert saved["step"] == 7 and saved["config"]["steps"] == 20
    monkeypatch.setattr(Trainer, "train_step", original)
    resume_cmd = hint.split("resume with: structuregs ")[1].split(" (")[0].split()
    r = CliRunner().invoke(app, resume_cmd + ["--device", "cpu", "--no-progress"])
    assert r.exit_code == 0, r.output + repr(r.exception)
    info = json.loads((out / "train_info.json").read_text())
    cfg = json.loads((out / "config.json").read_text())
    assert info["steps"] == 20 and cfg["steps"] == 20
    # the 20-step schedule, not the preset's 1,000-step one
    assert cfg["schedule"]["motion_search_step"] == 5 and cfg["densify"]["refine_stop_iter"] == 17
    # --steps on a resume sets a new length and keeps the schedule
    r = CliRunner().invoke(app, resume_cmd + ["--steps", "24", "--device", "cpu", "--no-progress"])
    assert r.exit_code == 0, r.output + repr(r.exception)
    assert json.loads((out / "train_info.json").read_text())["steps"] == 24
    assert json.loads((out / "config.json").read_text())["schedule"]["motion_search_step"] == 5


def test_one_part_fit_is_refused(tmp_path, cap_dir):
    r = CliRunner().invoke(
        app,
        [
            "fit",
            str(cap_dir),
            "--out",
            str(tmp_path / "fit"),
            "--num-parts",
            "1",
            "--steps",
            "2",
            "--device",
            "cpu",
            "--no-progress",
        ],
    )
    assert isinstance(r.exception, FitError) and "--num-parts 2 or more" in str(r.exception)
    assert not (tmp_path / "fit").exists() and not (tmp_path / "fit.partial").exists()
