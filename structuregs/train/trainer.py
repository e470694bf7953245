"""Fit StructureGS parts to a two-state capture: :func:`fit_capture` and its output folder.

Where the parts of a fit live: the training step (:class:`~structuregs.train.step.Trainer`),
the loop (:mod:`structuregs.train.loop`), what a fresh fit starts from
(:mod:`structuregs.train.setup`) and the checkpoint and loss files
(:mod:`structuregs.train.checkpoints`); this module keeps their public names importable.

Folders: ``fit_capture(..., out=FIT_DIR)`` keeps its working state in ``FIT_DIR.partial/``
(``checkpoint.pt`` every ``checkpoint_every`` steps and on Ctrl-C, ``losses.csv``); at the end
the final folder is written atomically (config.json, parts.json, gaussians/, losses.csv,
checkpoint.pt) and the ``.partial`` folder is removed. ``resume=True`` continues from
``FIT_DIR.partial/checkpoint.pt`` (or from ``FIT_DIR/checkpoint.pt`` of a finished run, to
train for more steps).
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Sequence
from pathlib import Path

import torch

from structuregs.capture.types import Capture
from structuregs.errors import FitError
from structuregs.io_utils import atomic_output_dir, write_json
from structuregs.model.types import FitResult, OrientedBox, RigidMotion
from structuregs.run_layout import TRAIN_CONFIG_FILE, TRAIN_INFO_FILE
from structuregs.safety import locks_output
from structuregs.train.checkpoints import (
    CHECKPOINT,
    INIT,
    LOSS_COLUMNS,
    LOSSES,
    find_checkpoint,
    load_checkpoint,
    partial_dir,
    resolve_resume_config,
    write_losses_csv,
)
from structuregs.train.config import TrainConfig
from structuregs.train.data import validate_capture
from structuregs.train.loop import run_loop
from structuregs.train.setup import (
    init_colors_from_views,
    initial_boxes,
    new_trainer,
    prepare_data,
    resolve_device,
)
from structuregs.train.step import Trainer

__all__ = [
    "CHECKPOINT",
    "INIT",
    "LOSSES",
    "LOSS_COLUMNS",
    "Trainer",
    "find_checkpoint",
    "fit_capture",
    "init_colors_from_views",
    "initial_boxes",
    "load_checkpoint",
    "new_trainer",
    "partial_dir",
    "prepare_data",
    "resolve_device",
    "resolve_resume_config",
    "write_losses_csv",
]


def _train(
    capture: Capture,
    cfg: TrainConfig,
    device: torch.device,
    work: Path | None,
    ckpt: dict | None,
    boxes,
    motions,
    progress: bool,
    init=None,
    released: Sequence[int] = (),
) -> tuple[Trainer, int, float]:
    """Build the trainer (fresh or from ``ckpt``) and run the loop; returns it, the reference
    state and the start time."""
    if ckpt is not None:
        ref = int(ckpt.get("reference_state", 0))
    elif boxes is None:
        boxes, init_state, init_motions, init_released = initial_boxes(
            capture, cfg, work / INIT if work is not None else None, init
        )
        ref = cfg.reference_state if cfg.reference_state is not None else init_state
        if motions is None and ref == init_state:
            motions, released = init_motions, init_released
    else:
        ref = cfg.reference_state if cfg.reference_state is not None else 0
    if ref not in (0, 1):
        raise FitError(f"reference_state must be 0 or 1, got {ref}")
    # the model's state 0 is the capture's state `ref` (see TrainConfig.reference_state)
    if ckpt is not None:
        data = prepare_data(capture, cfg, ref, device)
        tr = Trainer.from_checkpoint(ckpt, data, cfg, device)
    else:
        tr = new_trainer(capture, cfg, boxes, motions, ref, device, released)
    tr.reference_state = ref
    t0 = time.time()
    run_loop(tr, progress, work / CHECKPOINT if work is not None else None)
    return tr, ref, t0


def _prepare_work_dir(
    capture: Capture,
    cfg: TrainConfig,
    out_p: Path,
    work: Path,
    inputs: Sequence[Path | str],
    resume: bool,
    resume_steps: int | None,
    overwrite: bool,
) -> tuple[TrainConfig, dict | None]:
    """Check what the fit may replace, read the checkpoint a resume continues, and make the work
    folder -> (the config of this run, the checkpoint or None)."""
    from structuregs.io_utils import (
        check_replaceable,
        check_separate,
        ensure_output_dir,
        remove_output_dir,
    )

    ckpt = None
    reads = [capture.root, *inputs]
    check_separate(out_p, reads, what="fit folder", error=FitError)
    check_separate(work, reads, what="fit work folder", error=FitError)
    if resume:
        found = find_checkpoint(out_p)
        if found is None:
            raise FitError(
                f"--resume: there is no checkpoint to resume in {work} or {out_p}; "
                "run without --resume to start a new fit"
            )
        check_replaceable(out_p, overwrite=True, error=FitError, kind="fit")
        ckpt, saved = load_checkpoint(found)
        # a resumed run keeps its config; only its length (and the device) may change
        cfg = resolve_resume_config(cfg, saved, resume_steps)
    else:
        check_replaceable(
            out_p, overwrite, hint="pass --overwrite (or --resume)", error=FitError, kind="fit"
        )
        if work.exists():
            if find_checkpoint(out_p) == work / CHECKPOINT and not overwrite:
                raise FitError(
                    f"an interrupted fit is saved in {work}; pass --resume to continue it, "
                    "--overwrite to start over, or choose another --out"
                )
            remove_output_dir(work)
    ensure_output_dir(work, kind="fit work folder")
    return cfg, ckpt


def _write_fit_dir(
    out_p: Path,
    work: Path,
    capture: Capture,
    inputs: Sequence[Path | str],
    fit: FitResult,
    cfg: TrainConfig,
    tr: Trainer,
    ref: int,
    device: torch.device,
    t0: float,
) -> None:
    """The finished fit folder, written whole; then the work folder goes."""
    from structuregs.io_utils import remove_output_dir
    from structuregs.model.io import save_fit

    with atomic_output_dir(
        out_p, overwrite=True, kind="fit", inputs=[capture.root, *inputs]
    ) as tmp:
        save_fit(tmp, fit)
        write_json(tmp / TRAIN_CONFIG_FILE, cfg.to_dict())
        write_losses_csv(tmp / LOSSES, tr.losses)
        tr.save_checkpoint(tmp / CHECKPOINT)
        # the init of this fit: in the work folder (kept across --resume), or in the finished
        # fit folder that a --resume continues
        init_src = next((p for p in (work / INIT, out_p / INIT) if p.is_file()), None)
        if init_src is not None:
            shutil.copy2(init_src, tmp / INIT)
        write_json(
            tmp / TRAIN_INFO_FILE,
            {
                "steps": tr.step,
                "wall_seconds": round(time.time() - t0, 2),
                "device": str(device),
                "num_gaussians": tr.model.counts(),
                "torch_threads": torch.get_num_threads(),
                "reference_state": ref,
                "motion_search": tr.search_report,
                **({"released_motions": tr.released} if tr.released else {}),
                "slide_max_deg": cfg.slide_max_deg,
                "slides": tr.slides,
                **({"exposure": _exposure_report(tr)} if tr.exposure is not None else {}),
            },
        )
    remove_output_dir(work)


def _exposure_report(tr: Trainer) -> dict:
    """Each photo's learned gains (red, green, blue) by state and photo name."""
    assert tr.exposure is not None
    return {
        "mode": tr.exposure.mode,
        "gains": {
            d.name: {
                n: [round(float(g), 4) for g in row]
                for n, row in zip(
                    d.view_names or [str(i) for i in range(len(d))], tr.exposure.gains(s).tolist()
                )
            }
            for s, d in enumerate(tr.data)
        },
    }


@locks_output("out")  # one fit at a time writes OUT and its .partial checkpoints
def fit_capture(
    capture: Capture,
    cfg: TrainConfig,
    out: Path | str | None = None,
    *,
    boxes: Sequence[OrientedBox] | None = None,
    motions: dict[int, RigidMotion] | None = None,
    released: Sequence[int] = (),
    resume: bool = False,
    resume_steps: int | None = None,
    overwrite: bool = False,
    inputs: Sequence[Path | str] = (),
    progress: bool = False,
    init=None,
) -> FitResult:
    """Fit StructureGS parts to a two-state capture and return the FitResult (world, state 0).

    boxes: initial part boxes at state 0 (base first); default from ``structuregs.model.init``.
    motions: {movable part index k >= 1: initial T1} (e.g. measured on depth points by the
    init); those parts skip the render-based motion search. Default: the init's, when it ran.
    released: the parts of ``motions`` measured on stereo points (``InitFile.released``), held
    only until the motion-search step (``TrainConfig.keep_stereo_motions``).
    init: the ``InitConfig`` of that initialization (default: its defaults).
    out: fit folder to write (atomically); its ``.partial`` sibling holds checkpoints. It may
    replace only a fit folder structuregs wrote (``overwrite``), never the capture or a folder
    holding it (``structuregs.io_utils``); ``inputs``: other files the fit reads (an init file).
    resume: continue from the checkpoint in ``out.partial`` (or ``out``); FitError when there is
    none. The run keeps the saved config; ``resume_steps`` changes its length (default: the
    saved number of steps).
    """
    from structuregs.io_utils import remove_output_dir

    validate_capture(capture)
    if cfg.num_parts is not None and cfg.num_parts < 2:
        raise FitError(
            f"--num-parts {cfg.num_parts}: a fit needs the base and at least one moving part "
            "(--num-parts 2 or more), otherwise there is no joint to recover"
        )
    device = resolve_device(cfg.device)
    out_p = Path(out).resolve() if out is not None else None
    work = partial_dir(out_p) if out_p is not None else None
    ckpt = None
    if resume and out_p is None:
        raise FitError("resume=True needs the fit folder (out) that holds the checkpoint")
    if out_p is not None:
        assert work is not None  # set with out_p
        cfg, ckpt = _prepare_work_dir(
            capture, cfg, out_p, work, inputs, resume, resume_steps, overwrite
        )
    try:
        tr, ref, t0 = _train(
            capture, cfg, device, work, ckpt, boxes, motions, progress, init, released
        )
    except BaseException:
        # a work folder without a checkpoint holds nothing worth resuming
        if work is not None and not (work / CHECKPOINT).is_file():
            remove_output_dir(work)
        raise
    fit = tr.model.to_fit_result(
        capture_path=str(Path(capture.root).resolve()) if capture.root else None,
        reference_state=ref,
    )
    if out_p is not None:
        assert work is not None  # set with out_p
        _write_fit_dir(out_p, work, capture, inputs, fit, cfg, tr, ref, device, t0)
    return fit
