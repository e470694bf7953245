"""The settings tree: typed parsing of keys and values, precedence of preset, file and command
line, errors that name the key, and the TOML written into run folders read back unchanged."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest
import tomllib

from exporters.collision import PRESETS as COLLISION_PRESETS
from structuregs.mesh import MESH_PRESETS
from structuregs.pipeline.run import STAGES
from structuregs.settings.files import load_config_file, read_run_config, to_toml, write_run_config
from structuregs.settings.keys import all_keys, parse_sets
from structuregs.settings.reruns import stale_changes
from structuregs.settings.resolve import from_options, resolve_config
from structuregs.settings.tree import PRESETS, SHORTCUTS, ConfigError, PipelineConfig
from structuregs.train.config import PAPER, QUICK, with_steps


def test_presets_are_complete_and_the_bare_tree_is_quick():
    assert PipelineConfig() == PRESETS["quick"]
    q, p = PRESETS["quick"], PRESETS["paper"]
    assert (q.train, q.mesh, q.collision) == (
        QUICK,
        MESH_PRESETS["quick"],
        COLLISION_PRESETS["quick"],
    )
    assert (p.train, p.mesh, p.collision) == (
        PAPER,
        MESH_PRESETS["paper"],
        COLLISION_PRESETS["paper"],
    )
    # the run's defaults that differ from the stage modules' own
    assert q.joints.pivot_at == "box" and q.check.duration == 2.0 and q.check.strict
    # every shortcut names a real key, and no key is reachable under two names
    keys = all_keys()
    assert set(SHORTCUTS.values()) <= set(keys) and len(keys) == len(set(keys))
    assert "train.seed" not in keys and "seed" in keys and "mesh.device" not in keys


def test_set_values_are_typed_from_the_fields():
    got = parse_sets(
        [
            "train.steps=2000",
            "mesh.voxel_fraction=0.004",
            "train.init_colors=false",
            "train.image_size=none",
            "train.background=[1, 1, 1]",
            "init.moving_state=1",
            "init.point_source=hull",
            "sfm.marker=4X4_50:0:0.05",
            "export.name=123",
            "check.skip=pybullet,yourdfpy",
            "joints.overrides={door = {upper = 1.2}}",
            "init.bounds=[[-1, -1, 0], [1, 1, 2]]",
        ]
    )
    assert got == {
        "train.steps": 2000,
        "mesh.voxel_fraction": 0.004,
        "train.init_colors": False,
        "train.image_size": None,
        "train.background": (1.0, 1.0, 1.0),
        "init.moving_state": 1,
        "init.point_source": "hull",
        "sfm.marker": "4X4_50:0:0.05",
        "export.name": "123",
        "check.skip": ("pybullet", "yourdfpy"),
        "joints.overrides": {"door": {"upper": 1.2}},
        "init.bounds": ((-1.0, -1.0, 0.0), (1.0, 1.0, 2.0)),
    }
    assert type(got["train.steps"]) is int and type(got["train.background"][0]) is float


@pytest.mark.parametrize(
    "item, message",
    [
        (
            "train.stepz=3",
            r"unknown setting 'train.stepz'; valid keys of section \[train\]: steps, image_size",
        ),
        ("steps=3", r"unknown setting 'steps' \(the flag --steps is train.steps\)"),
        (
            "nope.x=1",
            r"unknown setting 'nope.x'; valid keys of the top level: preset, seed, .*, check$",
        ),
        ("train.steps=many", r"train.steps = 'many': expected int$"),
        ("seed=1.5", r"seed = 1.5: expected int \(a whole number\)"),
        ("train.init_colors=maybe", r"train.init_colors = 'maybe': expected bool"),
        ("joints.pivot_at=middle", r"joints.pivot_at = 'middle': expected 'min_norm' \| 'box'"),
        ("train.background=[1, 1]", r"train.background = \[1, 1\]: expected .*\(3 items\)"),
        ("train.seed=3", r"train.seed follows the run's 'seed' setting; set seed instead"),
        (
            "train.lr=3",
            r"train.lr is a section, not a value; set one of its keys: train.lr.means, ",
        ),
        ("train.steps.x=3", r"train.steps is a value, not a section"),
        ("train.steps", r"--set expects KEY=VALUE"),
    ],
)
def test_bad_keys_and_values_name_the_key(item, message):
    with pytest.raises(ConfigError, match=message):
        resolve_config(sets=[item])


def test_a_section_check_names_the_section():
    with pytest.raises(
        ConfigError, match=r"\[mesh\] voxel_fraction must be in \(0, 0.5\], got 2.0"
    ):
        resolve_config(sets=["mesh.voxel_fraction=2"])
    with pytest.raises(
        ConfigError, match=r"unknown preset 'fast'; choose one of quick, fine, paper"
    ):
        resolve_config("fast")


def test_precedence_preset_then_file_then_flags_then_set(tmp_path):
    f = tmp_path / "run.toml"
    f.write_text(
        'preset = "paper"\nseed = 4\n[mesh]\nface_budget = 3000\nvoxel_fraction = 0.01\n'
        "[collision]\nmax_convex_hull = 5\n[train.lr]\nmeans = 0.02\n"
    )
    cfg = resolve_config(
        files=[f], flags={"face_budget": 2500, "max_hulls": None}, sets=["mesh.face_budget=2000"]
    )
    assert cfg.preset == "paper" and cfg.train.steps == PAPER.steps  # the file's preset
    assert cfg.mesh.max_image_size == MESH_PRESETS["paper"].max_image_size  # from the preset
    assert cfg.mesh.voxel_fraction == 0.01 and cfg.collision.max_convex_hull == 5  # the file
    assert cfg.mesh.face_budget == 2000  # --set over the flag over the file
    assert cfg.train.lr.means == 0.02 and cfg.train.lr.box == PAPER.lr.box
    # run-wide settings reach the leaves that repeat them
    assert cfg.seed == 4 and cfg.train.seed == 4 and cfg.check.seed == 4 and cfg.sfm.seed == 4
    assert cfg.export.collision == cfg.collision
    # a flag's preset wins over the file's, and a later file over an earlier one
    g = tmp_path / "more.toml"
    g.write_text("[mesh]\nvoxel_fraction = 0.02\n")
    cfg = resolve_config("quick", files=[f, g])
    assert (
        cfg.preset == "quick" and cfg.train.steps == QUICK.steps and cfg.mesh.voxel_fraction == 0.02
    )


def test_steps_rescale_the_schedule_before_explicit_schedule_keys():
    cfg = resolve_config(sets=["train.steps=2000"])
    assert cfg.train == replace(with_steps(QUICK, 2000), preset="quick")
    cfg = resolve_config(sets=["train.steps=2000", "train.schedule.image_start=7"])
    assert cfg.train.schedule.image_start == 7
    assert cfg.train.schedule.contact_stop == with_steps(QUICK, 2000).schedule.contact_stop
    with pytest.raises(ConfigError, match="train.steps = 0: --steps must be >= 1"):
        resolve_config(sets=["train.steps=0"])


@pytest.mark.parametrize(
    "text, message",
    [
        (
            "[mesh]\nvoxel_fraction = 'fine'\n",
            r"bad.toml: mesh.voxel_fraction = 'fine': expected float",
        ),
        (
            "[mesh]\nvoxel = 0.004\n",
            r"bad.toml: unknown setting 'mesh.voxel'; valid keys of section \[mesh\]: voxel_fraction",
        ),
        ("train = 3\n", r"bad.toml: train is a section: write it as a table \[train\]"),
        ("[mesh\n", r"config file .*bad.toml cannot be read"),
        (None, r"config file .*bad.toml not found"),
    ],
)
def test_file_errors_name_the_file_and_key(tmp_path, text, message):
    bad = tmp_path / "bad.toml"
    if text is not None:
        bad.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_config_file(bad)


@pytest.mark.parametrize("name", list(PRESETS))
def test_written_config_reads_back_unchanged(tmp_path, name):
    cfg = resolve_config(
        name,
        sets=[
            "train.image_size=none",
            "joints.overrides={door = {upper = 1.2}}",
            "init.bounds=[[-1, -1, 0], [1, 1, 2]]",
            "sfm.marker=4X4_50:0:0.05",
            "check.expect=limits.json",
            "train.steps=37",
            "num_parts=3",
        ],
    )
    path = tmp_path / "config.toml"
    write_run_config(path, cfg)
    assert read_run_config(path) == cfg
    assert tomllib.loads(path.read_text())["train"]["steps"] == 37
    assert not [p for p in tmp_path.iterdir() if p.name != "config.toml"]  # no temporary left
    # the same tree as JSON (pipeline.json's "config") reads back too
    (tmp_path / "c.json").write_text(json.dumps(cfg.to_dict()))
    assert read_run_config(tmp_path / "c.json") == cfg
    assert tomllib.loads(to_toml(PRESETS[name]))["preset"] == name


def test_reruns_refuse_settings_of_stages_they_reuse():
    saved = from_options(steps=30)
    new = resolve_config(base=saved, sets=["mesh.face_budget=100", "train.lr.means=0.5"])
    assert new.train.steps == 30  # a rerun starts from the saved settings, not the preset's
    assert stale_changes(saved, new, "mesh", STAGES) == ["train.lr.means: 0.016 -> 0.5"]
    assert stale_changes(saved, new, "fit", STAGES) == []
    assert stale_changes(saved, new, "check", STAGES) == [
        "train.lr.means: 0.016 -> 0.5",
        "mesh.face_budget: 5000 -> 100",
    ]
    longer = resolve_config(base=saved, sets=["train.steps=60", "device=cpu"], rescale_steps=False)
    assert longer.train.schedule == saved.train.schedule
    assert stale_changes(saved, longer, "fit", STAGES, resume=True) == []
    assert stale_changes(saved, new, "fit", STAGES, resume=True) == ["train.lr.means: 0.016 -> 0.5"]
    with pytest.raises(ConfigError, match="made with the 'quick' preset"):
        resolve_config("paper", base=saved)


def test_batch_options_take_short_names_and_tree_keys(tmp_path):
    from structuregs.batch.inputs import BatchInputError, normalize_options
    from structuregs.batch.tasks import pipeline_config

    opts = normalize_options(
        {
            "steps": 40,
            "train.lr.means": 0.03,
            "--check-duration": 0.5,
            "skip_checks": "pybullet",
            "name": "cab",
        },
        "run",
        "m.yaml",
        tmp_path,
    )
    cfg = pipeline_config(opts)
    assert cfg.train.steps == 40 and cfg.train.lr.means == 0.03 and cfg.check.duration == 0.5
    assert cfg.check.skip == ("pybullet",) and not cfg.progress
    with pytest.raises(BatchInputError, match="unknown option 'train.stepz' for batch run"):
        normalize_options({"train.stepz": 1}, "run", "m.yaml", tmp_path)


def test_a_tree_built_directly_keeps_its_leaves_in_step():
    cfg = PipelineConfig(seed=7, device="cpu", num_parts=3)
    assert (cfg.train.seed, cfg.check.seed, cfg.sfm.seed) == (7, 7, 7)
    assert cfg.train.device == "cpu" and cfg.train.num_parts == cfg.init.num_parts == 3
    assert replace(cfg, seed=8).train.seed == 8
    with pytest.raises(ConfigError, match=r"device = 'gpu': expected 'auto' \| 'cpu' \| 'cuda'"):
        resolve_config(sets=["device=gpu"])
