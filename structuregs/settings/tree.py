"""The settings tree of a run: ``PipelineConfig`` and its complete presets.

``PipelineConfig`` holds a few run-wide settings (preset, seed, device, num_parts,
holdout_every, progress) and one section per stage, each the stage's own frozen config
dataclass:

    sfm        structuregs.sfm.SfmConfig                (photo folders only)
    init       structuregs.model.init.InitConfig        (initial part boxes)
    train      structuregs.train.config.TrainConfig     (weights, schedule, lr, densify)
    joints     structuregs.articulate.JointConfig
    mesh       structuregs.mesh.MeshConfig              (TSDF fusion)
    collision  exporters.collision.CollisionConfig      (CoACD)
    export     exporters.build.BuildConfig              (name, density, scale bounds)
    check      sim_checks.config.CheckConfig            (tolerances included)

Also here: the leaves filled from a run-wide setting (``OWNED``), the command-line flags that
name a key (``SHORTCUTS``) and ``ConfigError``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Literal

from exporters.build import BuildConfig
from exporters.collision import PRESETS as COLLISION_PRESETS
from exporters.collision import CollisionConfig
from sim_checks.config import CheckConfig
from structuregs.articulate.joints import JointConfig
from structuregs.errors import StructureGSError
from structuregs.mesh.tsdf import MESH_PRESETS, MeshConfig
from structuregs.model.init import InitConfig
from structuregs.run_layout import SETTINGS_FILE
from structuregs.sfm.stage import SfmConfig
from structuregs.train.config import FINE, PAPER, QUICK, TrainConfig

CONFIG_FILE = SETTINGS_FILE
"""Name of the resolved config written into every run folder."""


class ConfigError(StructureGSError):
    """A config file, key or value that cannot be used; the message names it."""


@dataclass(frozen=True)
class PipelineConfig:
    """Every setting of a run. Build one with :func:`resolve_config` (or take ``PRESETS[name]``);
    the bare constructor gives the quick preset's sections."""

    preset: str = "quick"
    """the complete preset the other values start from: quick (CPU, minutes) or paper (GPU)"""
    seed: int = 0
    """seeds the fit, the photo SfM and the sim check's random actuation"""
    device: Literal["auto", "cpu", "cuda"] = "auto"
    """auto (CUDA when available), cpu or cuda: the fit and the mesh stage's depth renders"""
    num_parts: int | None = None
    """total parts including the base (none: from the initialization's clusters)"""
    holdout_every: int = 0
    """hold out every k-th view of each state from training for PSNR/SSIM (0 = none)"""
    progress: bool = True
    """progress bars"""
    sfm: SfmConfig = field(default_factory=SfmConfig)
    init: InitConfig = field(default_factory=InitConfig)
    train: TrainConfig = field(default_factory=lambda: QUICK)
    joints: JointConfig = field(default_factory=lambda: JointConfig(pivot_at="box"))
    mesh: MeshConfig = field(default_factory=lambda: MESH_PRESETS["quick"])
    collision: CollisionConfig = field(default_factory=lambda: COLLISION_PRESETS["quick"])
    export: BuildConfig = field(default_factory=BuildConfig)
    check: CheckConfig = field(default_factory=lambda: CheckConfig(duration=2.0, strict=True))

    def __post_init__(self) -> None:
        # the leaves that repeat a run-wide setting follow it (OWNED), however the tree is built
        owned: dict[str, dict[str, Any]] = {
            "sfm": {"seed": self.seed, "progress": self.progress},
            "init": {"num_parts": self.num_parts},
            "train": {
                "preset": self.preset,
                "seed": self.seed,
                "device": self.device,
                "num_parts": self.num_parts,
            },
            "export": {"collision": self.collision},
            "check": {"seed": self.seed},
        }
        for section, values in owned.items():
            leaf = getattr(self, section)
            if any(getattr(leaf, k) != v for k, v in values.items()):
                object.__setattr__(self, section, replace(leaf, **values))

    def to_dict(self) -> dict:
        """The settable tree as plain data (owned fields left out; ``None`` kept)."""
        return _plain(self, "")


# The complete presets: every stage's settings of a run come from one of these. Adding a
# preset is one entry here (its sections may reuse the stage modules' own constants).
PRESETS: dict[str, PipelineConfig] = {
    "quick": PipelineConfig(),
    "fine": PipelineConfig(
        preset="fine",
        train=FINE,
        mesh=MESH_PRESETS["fine"],
        collision=COLLISION_PRESETS["quick"],
    ),
    "paper": PipelineConfig(
        preset="paper",
        train=PAPER,
        mesh=MESH_PRESETS["paper"],
        collision=COLLISION_PRESETS["paper"],
    ),
}


def preset_config(name: str) -> PipelineConfig:
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    return PRESETS[name]


OWNED: dict[str, str] = {
    "sfm.seed": "seed",
    "sfm.progress": "progress",
    "init.num_parts": "num_parts",
    "train.preset": "preset",
    "train.seed": "seed",
    "train.device": "device",
    "train.num_parts": "num_parts",
    "mesh.device": "device",
    "export.collision": "collision",
    "check.seed": "seed",
}
"""Leaf fields filled from another setting (the value) rather than set on their own."""

SHORTCUTS: dict[str, str] = {
    "steps": "train.steps",
    "image_size": "train.image_size",
    "pivot_at": "joints.pivot_at",
    "limit_pad_fraction": "joints.pad_fraction",
    "mesh_image_size": "mesh.max_image_size",
    "face_budget": "mesh.face_budget",
    "max_hulls": "collision.max_convex_hull",
    "density": "export.density",
    "name": "export.name",
    "check_duration": "check.duration",
    "skip_checks": "check.skip",
    "marker": "sfm.marker",
    "object_height": "sfm.object_height",
}
"""Command-line flags (and batch options) that name a key of the tree: ``--steps`` is
``train.steps``. Run-wide settings (``seed``, ``device`` ...) are their own flags."""


def join_key(path: str, name: str) -> str:
    """The dotted key of ``name`` in the section at ``path``."""
    return f"{path}.{name}" if path else name


def _plain(value: Any, path: str) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {
            f.name: _plain(getattr(value, f.name), join_key(path, f.name))
            for f in fields(value)
            if join_key(path, f.name) not in OWNED
        }
    if isinstance(value, Mapping):
        return {str(k): _plain(v, path) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v, path) for v in value]
    if isinstance(value, Path):
        return str(value)
    return value
