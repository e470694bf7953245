"""The training loop: steps until the configured length, with a progress bar, a stop on a
non-finite loss, periodic checkpoints and a checkpoint on Ctrl-C."""

from __future__ import annotations

import math
from pathlib import Path

from structuregs.errors import FitError
from structuregs.train.checkpoints import LOSSES, write_losses_csv
from structuregs.train.step import Trainer


def run_loop(tr: Trainer, progress: bool, ckpt_path: Path | None) -> None:
    cfg = tr.cfg
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, initial=tr.step, desc="fit", dynamic_ncols=True)
    try:
        while tr.step < cfg.steps:
            row = tr.train_step()
            if bar is not None:
                bar.update(1)
                if "total" in row:
                    bar.set_postfix(
                        img=f"{row['image']:.3f}",
                        cov=f"{row['coverage']:.3f}",
                        mar=f"{row['margin']:.3f}",
                        con=f"{row['contact']:.2g}",
                        n=row["num_gaussians"],
                        refresh=False,
                    )
            if "total" in row and not math.isfinite(row["total"]):  # read on logged steps only
                raise FitError(
                    f"the loss became {row['total']} by step {row['step']}; try a lower learning rate"
                )
            if (
                ckpt_path is not None
                and tr.step % max(1, cfg.checkpoint_every) == 0
                and tr.step < cfg.steps
            ):
                tr.save_checkpoint(ckpt_path)
                write_losses_csv(ckpt_path.parent / LOSSES, tr.losses)
    except KeyboardInterrupt:
        if ckpt_path is not None:
            tr.save_checkpoint(ckpt_path)
            write_losses_csv(ckpt_path.parent / LOSSES, tr.losses)
            if bar is not None:
                bar.write(
                    f"interrupted at step {tr.step}: checkpoint saved to {ckpt_path}; rerun with --resume"
                )
        raise
    finally:
        if bar is not None:
            bar.close()
