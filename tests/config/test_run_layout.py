"""The run-folder layout object: the on-disk names (a file format: reruns, eval, batch and the
report read them), and where a stage finds its saved settings."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from structuregs.io_utils import mark_output_dir
from structuregs.pipeline.run import RUN_LAYOUT, STAGE_OUTPUTS
from structuregs.run_layout import RunLayout, stage_settings_file


def test_every_path_of_a_run_folder():
    run = RunLayout("out")
    assert isinstance(run.root, Path)
    expected = {
        "settings": "config.toml",
        "capture_dir": "capture",
        "fit_dir": "fit",
        "fit_partial": "fit.partial",
        "articulate_dir": "articulate",
        "joints": "articulate/joints.json",
        "mesh_dir": "mesh",
        "mesh_index": "mesh/meshes.json",
        "asset_dir": "asset",
        "check_dir": "check",
        "check_report": "check/report.json",
        "check_junit": "check/junit.xml",
        "nvs_dir": "nvs",
        "eval": "eval.json",
        "report": "report.html",
        "summary": "pipeline.json",
    }
    rel = {name: getattr(run, name).relative_to(run.root).as_posix() for name in expected}
    assert rel == expected
    fit = run.fit
    assert [
        p.relative_to(run.root).as_posix()
        for p in (fit.parts, fit.gaussians, fit.train_config, fit.train_info, fit.losses)
    ] == [
        "fit/parts.json",
        "fit/gaussians",
        "fit/config.json",
        "fit/train_info.json",
        "fit/losses.csv",
    ]
    assert (fit.checkpoint.name, fit.init.name, fit.settings.name) == (
        "checkpoint.pt",
        "init.json",
        "config.toml",
    )
    asset = run.asset
    assert [p.name for p in (asset.urdf, asset.mjcf, asset.scene, asset.expected_limits)] == [
        "model.urdf",
        "model.xml",
        "scene.xml",
        "expected_limits.json",
    ]
    assert asset.meshes == run.root / "asset" / "meshes"
    assert run.capture.sfm_report == run.root / "capture" / "sfm.json"


def test_layout_is_frozen_and_compares_by_folder(tmp_path):
    run = RunLayout(tmp_path)
    with pytest.raises(dataclasses.FrozenInstanceError):
        run.root = tmp_path / "other"  # type: ignore[misc]
    assert RunLayout(str(tmp_path)) == run and hash(RunLayout(str(tmp_path))) == hash(run)
    assert not any(tmp_path.iterdir())  # building one writes nothing


def test_every_name_the_pipeline_writes_is_in_the_layout(tmp_path):
    run = RunLayout(tmp_path)
    top = {
        p.name
        for p in (
            run.settings, run.capture_dir, run.fit_dir, run.fit_partial, run.articulate_dir,
            run.mesh_dir, run.asset_dir, run.check_dir, run.nvs_dir, run.eval, run.report,
            run.summary,
        )
    }  # fmt: skip
    assert top == set(RUN_LAYOUT)
    assert {n for names in STAGE_OUTPUTS.values() for n in names} <= top


def test_saved_settings_of_a_stage_input(tmp_path):
    run = tmp_path / "run"
    (run / "fit").mkdir(parents=True)
    (run / "asset").mkdir()
    (run / "config.toml").write_text("preset = 'quick'\n")
    # not written by structuregs (no marker): never taken for saved settings
    assert stage_settings_file(run / "fit") is None
    mark_output_dir(run, "pipeline run")
    assert stage_settings_file(run / "fit") == run / "config.toml"
    assert stage_settings_file(run / "asset" / "model.urdf") == run / "config.toml"  # a file
    assert stage_settings_file(run) == run / "config.toml"  # the run folder itself
    # a stage folder's own settings come first, when the stage wrote it
    (run / "fit" / "config.toml").write_text("preset = 'quick'\n")
    assert stage_settings_file(run / "fit") == run / "config.toml"
    mark_output_dir(run / "fit", "fit")
    assert stage_settings_file(run / "fit") == run / "fit" / "config.toml"
    # only a run's own stage folder names look one level up
    (run / "mine").mkdir()
    assert stage_settings_file(run / "mine") is None
    assert stage_settings_file(tmp_path / "nowhere") is None
