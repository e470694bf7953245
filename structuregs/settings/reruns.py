"""Which stage a setting changes first, and the settings a rerun would not apply.

A rerun from a later stage (``--from mesh``) or a resumed fit reuses earlier stages' outputs;
``stale_changes`` lists the settings that differ from the run folder's saved ones but change
only the stages that are reused.
"""

from __future__ import annotations

from collections.abc import Sequence

from structuregs.settings.keys import flat_tree
from structuregs.settings.tree import PipelineConfig

KEY_STAGE: dict[str, str] = {
    "seed": "fit",
    "num_parts": "fit",
    "holdout_every": "fit",
    "init": "fit",
    "train": "fit",
    "joints": "articulate",
    "mesh": "mesh",
    "collision": "export",
    "export": "export",
    "check": "check",
}
"""First stage whose output a setting changes (the ones not listed change none: the sfm
capture is reused by its own fingerprint, device and progress change no result)."""


def stale_changes(
    saved: PipelineConfig,
    new: PipelineConfig,
    first_stage: str,
    stages: Sequence[str],
    resume: bool = False,
) -> list[str]:
    """Settings that differ between ``saved`` and ``new`` but change a stage before
    ``first_stage`` (which a rerun reuses), as ``key: old -> new``. A resumed fit keeps its
    saved training settings except its length."""
    old_flat, new_flat = flat_tree(saved.to_dict()), flat_tree(new.to_dict())
    first = stages.index(first_stage)
    out = []
    for key, value in new_flat.items():
        if old_flat.get(key) == value:
            continue
        stage = KEY_STAGE.get(key.split(".")[0])
        if stage is None:
            continue
        reused = stages.index(stage) < first or (resume and stage == "fit" and key != "train.steps")
        if reused:
            out.append(f"{key}: {old_flat.get(key)!r} -> {value!r}")
    return out
