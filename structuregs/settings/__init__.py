"""Settings: one configuration tree for a whole run, its complete presets, and how it is set.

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

Each name lives in (and is imported from) the module of its concern:

    structuregs.settings.tree     PipelineConfig, PRESETS, OWNED, SHORTCUTS, ConfigError
    structuregs.settings.keys     the tree's keys and their typed values (--set, file tables)
    structuregs.settings.files    config files read, the run folder's config.toml read and written
    structuregs.settings.resolve  preset, defaults, files, flags and --set resolved into one tree
    structuregs.settings.reruns   the first stage each setting changes (KEY_STAGE), stale_changes
    structuregs.settings.stage    a stage command's tree (fit, mesh, check ...) and shared options
"""
