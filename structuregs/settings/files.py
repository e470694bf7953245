"""Config files: a TOML (or JSON) file read as settings, a run folder's saved tree read back,
and the tree written as TOML.

A file's tables mirror the tree (``[train]``, ``[train.lr]``, ``[check.tolerances]``); TOML has
no null, so ``"none"`` clears an optional setting and is what the writer puts for ``None``.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from structuregs.settings.keys import apply_changes, flatten
from structuregs.settings.tree import ConfigError, PipelineConfig, preset_config

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def load_config_file(path: Path | str) -> dict[str, Any]:
    """A TOML (or ``.json``) config file -> {dotted key: typed value}."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file {p} not found")
    try:
        if p.suffix.lower() == ".json":
            data = json.loads(p.read_text())
        else:
            data = tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ConfigError(f"config file {p} cannot be read: {e}") from None
    if not isinstance(data, Mapping):
        raise ConfigError(f"config file {p}: expected a table of settings")
    return flatten(data, str(p))


def config_from_dict(data: Mapping[str, Any], where: str) -> PipelineConfig:
    """A whole saved tree (``config.toml``/``pipeline.json``'s ``config``) -> PipelineConfig,
    built from its own preset."""
    flat = flatten(data, where)
    cfg = preset_config(flat.pop("preset", "quick"))
    # the saved steps are the final ones: no rescaling of the saved schedule
    return apply_changes(cfg, "", flat)


def read_run_config(path: Path | str) -> PipelineConfig:
    return config_from_dict(
        tomllib.loads(Path(path).read_text())
        if Path(path).suffix != ".json"
        else json.loads(Path(path).read_text()),
        str(path),
    )


def _toml_ready(value: Any) -> Any:
    """None -> "none" (TOML has no null; the reader maps it back for optional settings)."""
    if isinstance(value, dict):
        return {k: _toml_ready(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_toml_ready(v) for v in value]
    return "none" if value is None else value


def to_toml(cfg: PipelineConfig) -> str:
    import tomli_w

    head = (
        "# structuregs run configuration: tables mirror the settings tree; "
        "'none' clears an optional value.\n"
    )
    return head + tomli_w.dumps(_toml_ready(cfg.to_dict()))


def write_run_config(path: Path | str, cfg: PipelineConfig) -> None:
    """Write ``cfg`` as TOML, atomically (a reader never sees half a file)."""
    from structuregs.io_utils import write_text_atomic

    write_text_atomic(path, to_toml(cfg))
