"""The motion search's cost follows the run's length: ``fit --steps 5`` scores a handful of
candidate motions, the default budgets score the whole set."""

from __future__ import annotations

import json
import time

from typer.testing import CliRunner

from helpers.synth import drawer_capture
from structuregs.capture.io import write_capture
from structuregs.cli import app
from structuregs.model.motion_candidates import candidate_motions
from structuregs.train.config import PAPER, QUICK, with_steps
from structuregs.train.motion_search import budget_candidates


def test_short_fit_scores_few_candidates(tmp_path):
    cap, _ = drawer_capture(n_views=6, size=24, n_gauss=600)
    cap.meta = {}
    cap_dir = write_capture(cap, tmp_path / "cap")
    out = tmp_path / "fit"
    t0 = time.perf_counter()
    r = CliRunner().invoke(
        app,
        [
            "fit",
            str(cap_dir),
            "--out",
            str(out),
            "--steps",
            "5",
            "--device",
            "cpu",
            "--no-progress",
            "--image-size",
            "24",
        ],
    )
    seconds = time.perf_counter() - t0
    assert r.exit_code == 0, r.output + repr(r.exception)
    search = json.loads((out / "train_info.json").read_text())["motion_search"]
    assert search, "the quick preset searches the movable part's motion"
    for part in search:
        assert (
            part["candidates"] == 5
            and part["candidates_in_set"] > 500
            and part["refine_steps"] == 0
        )
    assert seconds < 60, seconds


def test_default_budgets_score_every_candidate():
    import torch

    c, R, h = torch.zeros(3), torch.eye(3), torch.tensor([0.3, 0.2, 0.05])
    every = candidate_motions(c, R, h)
    for cfg in (QUICK, PAPER):
        assert cfg.schedule.motion_search_per_step * cfg.steps >= len(every)
    assert len(budget_candidates(every, None)) == len(every)
    picked = budget_candidates(every, 5)
    assert [i for i, _ in picked] == [
        0,
        round((len(every) - 1) / 4),
        round((len(every) - 1) / 2),
        round(3 * (len(every) - 1) / 4),
        len(every) - 1,
    ]
    short = with_steps(QUICK, 5)
    assert short.schedule.motion_search_per_step == QUICK.schedule.motion_search_per_step
