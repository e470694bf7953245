"""Inputs of stage runs that take seconds on CPU: the settings of a tiny fit (for the trainer
and for the command line) and a saved one-part fit with the cameras of its capture."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import trimesh

from structuregs.capture.io import write_capture
from structuregs.capture.types import Capture, StateCapture, View
from structuregs.mesh import hemisphere_cameras
from structuregs.mesh.synthetic import gaussians_on_mesh
from structuregs.model.io import save_fit
from structuregs.model.types import FitResult, FittedPart, OrientedBox, RigidMotion
from structuregs.train.config import QUICK, Schedule, TrainConfig

# `fit` / `run` options of a fit of a few seconds: 3 steps, 40 Gaussians a part, a coarse
# structure grid, full-size images, two parts on the CPU
TINY_FIT_ARGS = [
    "--set",
    "train.steps=3",
    "--set",
    "train.gaussians_per_part=40",
    "--set",
    "train.structure_points=128",
    "--set",
    "train.image_size=none",
    "--num-parts",
    "2",
    "--device",
    "cpu",
]


def two_step_fit_args(capture: Path | str, out: Path | str, image_size: int) -> list[str]:
    """``structuregs fit`` arguments of a 2-step CPU fit of ``capture`` into ``out`` (images
    ``image_size`` pixels on their long side, no progress bar)."""
    return [
        "fit",
        str(capture),
        "--out",
        str(out),
        "--steps",
        "2",
        "--device",
        "cpu",
        "--no-progress",
        "--image-size",
        str(image_size),
    ]


def tiny_train_config(
    steps: int,
    views_per_step: int,
    gaussians_per_part: int,
    structure_points: int,
    checkpoint_every: int,
    **changes,
) -> TrainConfig:
    """The quick preset cut down to a CPU fit of seconds on a tiny capture: full-size images, a
    log line every step, the image loss from the first step and the contact and extent terms
    for the first two thirds of the steps; ``changes`` replace any other field."""
    stop = 2 * steps // 3
    return replace(
        QUICK,
        steps=steps,
        image_size=None,
        views_per_step=views_per_step,
        gaussians_per_part=gaussians_per_part,
        structure_points=structure_points,
        checkpoint_every=checkpoint_every,
        log_every=1,
        device="cpu",
        schedule=Schedule(image_start=0, contact_stop=stop, extent_stop=stop),
        **changes,
    )


BOX_EXTENTS = (0.4, 0.3, 0.2)  # m: the part of box_fit_and_capture, standing on z = 0


def box_fit_and_capture(root: Path) -> tuple[Path, Path]:
    """``root/fit``: one static part "base" of 1,500 Gaussians on a BOX_EXTENTS box;
    ``root/cap``: 8 blank 48 x 48 views of it from a hemisphere, 4 per state -> (fit, capture)."""
    box = trimesh.creation.box(BOX_EXTENTS)
    box.apply_translation([0, 0, BOX_EXTENTS[2] / 2])
    half = np.array(BOX_EXTENTS) / 2
    obb = OrientedBox(np.array([0, 0, half[2]]), np.eye(3), half * 1.02)
    fit = FitResult(
        [FittedPart(0, "base", True, obb, RigidMotion.identity(), gaussians_on_mesh(box, 1500))]
    )
    save_fit(root / "fit", fit)
    cams = hemisphere_cameras(8, center=(0, 0, half[2]), radius=1.2, width=48, height=48)
    blank = np.zeros((48, 48, 3), np.uint8)
    views = [View(f"{i}", blank, np.zeros((48, 48), bool), c) for i, c in enumerate(cams)]
    cap = Capture((StateCapture("start", views[:4]), StateCapture("end", views[4:])))
    return root / "fit", write_capture(cap, root / "cap")
