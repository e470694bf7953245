"""The settings tree for a stage command run alone (fit, init, articulate, mesh, convert, check).

A stage resolves the same tree as ``structuregs run``, lowest first: the saved settings of
the folder it reads (its own ``config.toml``, or its run folder's: see
``structuregs.run_layout.stage_settings_file``), else the preset and the command's own
defaults; then each ``--config`` file; then its flags and ``--set``. The parsing, the
precedence and the one-line errors are ``structuregs.settings.resolve.resolve_config``'s. What
the stage used is written into its output as ``config.toml`` (atomically), so the next stage run
on that folder starts from it.

The typer options these commands (and ``run``, ``export``, ``config``) share are defined here
too: ``--config``, ``--set``, ``--preset``, one setting's option (``setting_option``) and
``--out`` (``out_option``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import typer

# options every command that resolves the settings tree takes
CONFIG_OPTION = typer.Option(  # noqa: B008
    [],
    "--config",
    metavar="FILE",
    help="TOML (or JSON) file of settings, one table per section "
    "of the tree (train, train.lr, mesh ...); repeatable, a later file wins over an earlier one",
)
SET_OPTION = typer.Option(  # noqa: B008
    [],
    "--set",
    metavar="KEY=VALUE",
    help="any setting, e.g. train.steps=2000 or "
    "mesh.voxel_fraction=0.01 (repeatable; wins over --config and the preset; "
    "`structuregs config keys` lists them)",
)
STAGE_PRESET_OPTION = typer.Option(  # noqa: B008
    None,
    "--preset",
    help="preset when the input folder has no saved settings: quick (CPU) or paper (GPU); a "
    "folder with a config.toml keeps its own",
)


def setting_option(help: str, *flags: str) -> Any:
    """An option for one setting: ``None`` unless given, so that the saved settings, the preset
    and ``--config`` decide (``flags``: its names when not the parameter's)."""
    return typer.Option(None, *flags, help=help)


def out_option(help: str, *, short: bool = True) -> Any:
    """The required ``--out`` (and ``-o`` when ``short``) of a command."""
    return typer.Option(..., "--out", *(("-o",) if short else ()), help=help)


def section_flags(section: str, **values: Any) -> dict[str, Any]:
    """``values`` as flags of the keys of one section of the tree (``section.name``)."""
    return {f"{section}.{k}": v for k, v in values.items()}


@dataclass(frozen=True)
class StageSettings:
    """A stage's resolved tree and the saved settings file it started from (None: the preset)."""

    config: Any  # structuregs.settings.tree.PipelineConfig
    source: Path | None

    def describe(self) -> str:
        start = f"{self.source}" if self.source is not None else f"the {self.config.preset} preset"
        return f"settings: {start}, then --config and --set"


def stage_config(
    inputs: Sequence[Path | str | None],
    preset: str | None,
    files: Sequence[Path | str],
    sets: Sequence[str],
    flags: Mapping[str, Any] | None = None,
    *,
    defaults: Mapping[str, Any] | None = None,
    base=None,
    rescale_steps: bool = True,
) -> StageSettings:
    """The tree of a stage run on ``inputs`` (the first one with saved settings is the start).

    ``flags`` and ``defaults``: the command's options by tree key or ``SHORTCUTS`` name
    (``None`` = not given); ``defaults`` apply only without saved settings (a bare folder keeps
    the command's historical defaults, a run's folder keeps the run's). ``base``: a tree to
    start from instead (the command built it)."""
    from structuregs.run_layout import stage_settings_file
    from structuregs.settings.files import read_run_config
    from structuregs.settings.resolve import resolve_config

    source = None
    if base is None:
        source = next(
            (s for p in inputs if p is not None and (s := stage_settings_file(p)) is not None),
            None,
        )
        base = read_run_config(source) if source is not None else None
    cfg = resolve_config(
        preset,
        files=files,
        sets=sets,
        flags=flags,
        base=base,
        defaults=defaults,
        rescale_steps=rescale_steps,
    )
    return StageSettings(cfg, source)


def write_stage_settings(folder: Path | str, cfg) -> Path:
    """``folder/config.toml`` with ``cfg`` (the whole tree), written atomically."""
    from structuregs.run_layout import SETTINGS_FILE
    from structuregs.settings.files import write_run_config

    path = Path(folder) / SETTINGS_FILE
    write_run_config(path, cfg)
    return path


def articulate_settings(fit_dir: Path | str, files, sets, **joint_flags) -> StageSettings:
    """The tree of ``structuregs articulate FIT_DIR``: ``joint_flags`` name keys of the joints
    section. Without saved settings the pivot is the paper's minimum-norm one (the command's
    default; a run places it by the part box)."""
    return stage_config(
        [fit_dir],
        None,
        files,
        sets,
        flags={f"joints.{k}": v for k, v in joint_flags.items()},
        defaults={"joints.pivot_at": "min_norm"},
    )
