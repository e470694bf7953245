"""The fit's files: checkpoints (write, read, find for ``--resume``) and the loss log.

A checkpoint is a pair: ``checkpoint.pt`` (tensors and plain Python types only, so that
``torch.load(weights_only=True)`` reads it and it cannot run code) and ``checkpoint.json``
beside it (the resolved config and the step, so a resume uses the saved config and can check
that both files belong together). A running fit keeps its checkpoint in the ``.partial``
sibling of its folder.
"""

from __future__ import annotations

import csv
from dataclasses import replace
from pathlib import Path

import torch

from structuregs.errors import FitError
from structuregs.io_utils import write_json
from structuregs.run_layout import CHECKPOINT_FILE, INIT_FILE, LOSSES_FILE, PARTIAL_SUFFIX
from structuregs.train.config import TrainConfig

CHECKPOINT = CHECKPOINT_FILE
LOSSES = LOSSES_FILE
INIT = INIT_FILE
LOSS_COLUMNS = (
    "step",
    "total",
    "image",
    "coverage",
    "margin",
    "contact",
    "extent",
    "num_gaussians",
    "seconds",
)


def partial_dir(out: Path | str) -> Path:
    out = Path(out).resolve()
    return out.parent / f"{out.name}{PARTIAL_SUFFIX}"


def save_checkpoint(path: Path, state: dict, step: int, cfg: TrainConfig) -> None:
    """``path`` (the loop state ``state``, see ``Trainer.checkpoint``) and
    ``path.with_suffix('.json')`` (the resolved config and the step), each written whole."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    torch.save(state, tmp)
    meta_tmp = path.with_suffix(".json.tmp")
    write_json(meta_tmp, {"step": step, "config": cfg.to_dict()})
    meta_tmp.replace(path.with_suffix(".json"))
    tmp.replace(path)


def load_checkpoint(path: Path) -> tuple[dict, TrainConfig]:
    """Read a checkpoint written by ``Trainer.save_checkpoint``: the tensors with
    ``torch.load(weights_only=True)``, so a checkpoint from elsewhere cannot run code, and the
    config from the JSON file beside it. FitError naming the file when either is unusable."""
    import pickle

    from structuregs.io_utils import read_json

    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError, AttributeError) as e:
        first = str(e).strip().splitlines()[0][:160] if str(e).strip() else type(e).__name__
        raise FitError(
            f"refusing to load the checkpoint {path}: it is not a plain tensor checkpoint written "
            f"by structuregs ({first}). A checkpoint that needs more than tensors and plain types "
            "could run code when loaded; start a new fit without --resume"
        ) from e
    if not isinstance(ckpt, dict) or "model" not in ckpt or "step" not in ckpt:
        raise FitError(
            f"{path} is not a structuregs fit checkpoint; start a new fit without --resume"
        )
    meta_path = path.with_suffix(".json")
    if meta_path.is_file():
        meta = read_json(meta_path, what="checkpoint config")
        if not isinstance(meta, dict) or int(meta.get("step", -1)) != int(ckpt["step"]):
            raise FitError(
                f"{meta_path} does not match {path.name} (step {ckpt['step']}); "
                "the checkpoint pair is inconsistent, start a new fit without --resume"
            )
        cfg_dict = meta.get("config")
    else:  # checkpoints of earlier versions kept the config inside
        cfg_dict = ckpt.get("config")
    if not isinstance(cfg_dict, dict):
        raise FitError(
            f"{meta_path} is missing (the config of the checkpoint {path}); "
            "start a new fit without --resume"
        )
    return ckpt, TrainConfig.from_dict(cfg_dict)


def write_losses_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(LOSS_COLUMNS)
        for r in rows:
            wr.writerow(
                [r["step"]]
                + [f"{r[k]:.6g}" for k in LOSS_COLUMNS[1:-2]]
                + [r["num_gaussians"], r.get("seconds", "")]
            )


def find_checkpoint(out: Path | str) -> Path | None:
    """The checkpoint a ``--resume`` of the fit folder ``out`` continues: the interrupted run's
    (``out.partial/checkpoint.pt``), else the finished fit's (``out/checkpoint.pt``)."""
    out_p = Path(out).resolve()
    return next(
        (c for c in (partial_dir(out_p) / CHECKPOINT, out_p / CHECKPOINT) if c.is_file()), None
    )


def resolve_resume_config(cfg: TrainConfig, saved: TrainConfig, steps: int | None) -> TrainConfig:
    """The config of a resumed run: the saved one (schedule, presets, sizes), with the device of
    this run and, when given, a new length ``steps`` (the schedule is not rescaled)."""
    return replace(saved, steps=saved.steps if steps is None else int(steps), device=cfg.device)
