"""Resolving a run's settings: the preset (or a run folder's saved tree), then a command's
own defaults, config files, flags, and ``--set KEY=VALUE`` items, later values winning.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from structuregs.errors import StructureGSError
from structuregs.safety import check_setting_bounds
from structuregs.settings.files import load_config_file
from structuregs.settings.keys import apply_changes, coerce, flat_tree, key_type, parse_sets
from structuregs.settings.tree import SHORTCUTS, ConfigError, PipelineConfig, preset_config
from structuregs.train.config import with_steps


def shortcut_values(options: Mapping[str, Any]) -> dict[str, Any]:
    """Flag or batch options by their short names (``steps``, ``seed``, ``check_duration``)
    -> {key: typed value}; ``None`` means "not given" and is left out."""
    out: dict[str, Any] = {}
    for name, value in options.items():
        if value is None:
            continue
        key = SHORTCUTS.get(name, name)
        out[key] = coerce(key, value, key_type(key))
    return out


def resolve_config(
    preset: str | None = None,
    files: Sequence[Path | str] = (),
    sets: Sequence[str] = (),
    flags: Mapping[str, Any] | None = None,
    base: PipelineConfig | None = None,
    defaults: Mapping[str, Any] | None = None,
    rescale_steps: bool = True,
) -> PipelineConfig:
    """The run's config: ``base`` (a run folder's saved config) or the named preset, then a
    command's own ``defaults`` (shortcut names), each config file in order, then ``flags``
    (shortcut names, ``None`` = not given), then ``--set`` items; later values win. A changed
    ``train.steps`` rescales the preset's schedule and densification steps (``with_steps``)
    before any other ``train`` key is applied, unless ``rescale_steps`` is False (a resumed
    fit, which keeps its schedule and only changes its length)."""
    layers: dict[str, Any] = shortcut_values(defaults or {}) if base is None else {}
    for f in files:
        layers.update(load_config_file(f))
    layers.update(shortcut_values(dict(flags or {}, **({"preset": preset} if preset else {}))))
    layers.update(parse_sets(sets))
    name = layers.pop("preset", None)
    if base is not None and name not in (None, base.preset):
        raise ConfigError(
            f"preset {name!r}: this run folder was made with the {base.preset!r} "
            "preset; a rerun keeps it (start a new run folder for another preset)"
        )
    cfg = base if base is not None else preset_config(name or "quick")
    steps = layers.pop("train.steps", None)
    if steps is not None and steps != cfg.train.steps and not rescale_steps:
        layers["train.steps"] = steps
    elif steps is not None and steps != cfg.train.steps:
        try:
            cfg = replace(cfg, train=with_steps(cfg.train, steps))
        except StructureGSError as e:
            raise ConfigError(f"train.steps = {steps}: {e}") from None
    cfg = apply_changes(cfg, "", layers)
    check_setting_bounds(flat_tree(cfg.to_dict()), ConfigError)  # NaN, negative, runaway sizes
    return cfg


def from_options(**options: Any) -> PipelineConfig:
    """A config from flat options (``preset``, ``seed``, ... and the ``SHORTCUTS`` names such as
    ``steps``, ``face_budget``), as the flags of ``structuregs run`` give them."""
    return resolve_config(flags=options)
