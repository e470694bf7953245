"""One configuration tree for a whole run, its complete presets, and how it is set.

``PipelineConfig`` holds a few run-wide settings (preset, seed, device, num_parts,
holdout_every, progress) and one section per stage, each the stage's own frozen config
dataclass (``sfm``, ``init``, ``train``, ``joints``, ``mesh``, ``collision``, ``export``,
``check``).

A setting is named by its dotted path in the tree (``train.steps``, ``train.lr.means``,
``mesh.voxel_fraction``, ``check.tolerances.penetration``). Values come, lowest first, from
the preset (``PRESETS``), then a config file (TOML whose tables mirror the tree, or JSON),
then the command line (flags, which are shortcuts for keys, and ``--set KEY=VALUE``).

A few leaf fields repeat a run-wide setting (``train.seed``, ``train.device``,
``init.num_parts`` ...): they are filled from it (``OWNED``) and cannot be set on their own,
so that each setting has one name.

Every name is importable from here; each lives in the module of its concern:

    structuregs.config_tree     PipelineConfig, PRESETS, OWNED, SHORTCUTS, ConfigError
    structuregs.config_keys     the tree's keys and their typed values (--set, file tables)
    structuregs.config_files    config files read, the run folder's config.toml read and written
    structuregs.config_resolve  preset, defaults, files, flags and --set resolved into one tree
    structuregs.config_reruns   the first stage each setting changes (KEY_STAGE), stale_changes
"""

from __future__ import annotations

from structuregs.config_files import (
    config_from_dict,
    load_config_file,
    read_run_config,
    to_toml,
    write_run_config,
)
from structuregs.config_keys import (
    NONE_WORDS,
    all_keys,
    coerce,
    describe_keys,
    flatten,
    parse_sets,
    parse_value,
)
from structuregs.config_reruns import KEY_STAGE, stale_changes
from structuregs.config_resolve import from_options, resolve_config, shortcut_values
from structuregs.config_tree import (
    CONFIG_FILE,
    OWNED,
    PRESETS,
    SHORTCUTS,
    ConfigError,
    PipelineConfig,
    preset_config,
)

__all__ = [
    "CONFIG_FILE",
    "KEY_STAGE",
    "NONE_WORDS",
    "OWNED",
    "PRESETS",
    "SHORTCUTS",
    "ConfigError",
    "PipelineConfig",
    "all_keys",
    "coerce",
    "config_from_dict",
    "describe_keys",
    "flatten",
    "from_options",
    "load_config_file",
    "parse_sets",
    "parse_value",
    "preset_config",
    "read_run_config",
    "resolve_config",
    "shortcut_values",
    "stale_changes",
    "to_toml",
    "write_run_config",
]
