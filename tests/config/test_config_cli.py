"""From the outside: `structuregs run` with --config and --set changes what the run folder's
config.toml says and what the stages do; a rerun reads the settings back; `config show` prints
the resolved tree; bad keys exit 2 with one line naming them."""

from __future__ import annotations

import json

import pytest
import tomllib

from helpers.safety import run_main
from helpers.stage_inputs import TINY_FIT_ARGS
from helpers.synth import drawer_capture
from structuregs.capture.io import write_capture
from structuregs.errors import StructureGSError
from structuregs.pipeline import run as pipeline_run

TINY = [*TINY_FIT_ARGS, "--set", "progress=false"]  # `run` has no --no-progress


class _StopAfterJoints(StructureGSError):
    pass


@pytest.fixture(scope="module")
def capture_dir(tmp_path_factory):
    cap, _ = drawer_capture(n_views=8, size=32, n_gauss=600)
    cap.meta = {}
    return write_capture(cap, tmp_path_factory.mktemp("cfgcli") / "capture")


def _stop_at_mesh(monkeypatch):
    """The stages up to articulate run for real; the mesh stage stops the run (the later stages
    are covered by the pipeline tests)."""

    def stop(*a, **k):
        raise _StopAfterJoints("stopped before the mesh stage")

    monkeypatch.setattr(pipeline_run, "mesh_stage", stop)


def test_run_settings_reach_the_stages_and_the_run_folder(capture_dir, tmp_path, monkeypatch):
    _stop_at_mesh(monkeypatch)
    out = tmp_path / "out"
    conf = tmp_path / "run.toml"
    conf.write_text(
        "[init]\nresolution = 24\n[joints]\npivot_at = 'min_norm'\n"
        "threshold_deg = 4.0\n[train.lr]\nmeans = 0.02\n[mesh]\nface_budget = 999\n"
    )
    code, _, err = run_main(
        "run",
        capture_dir,
        "--out",
        out,
        "--config",
        conf,
        *TINY,
        "--set",
        "joints.pad_fraction=0.25",
        "--face-budget",
        "1234",
    )
    assert code == 2 and "stopped before the mesh stage" in err, err
    saved = tomllib.loads((out / "config.toml").read_text())
    assert saved["train"]["steps"] == 3 and saved["train"]["lr"]["means"] == 0.02
    assert saved["init"]["resolution"] == 24 and saved["num_parts"] == 2
    assert saved["joints"]["pivot_at"] == "min_norm" and saved["joints"]["pad_fraction"] == 0.25
    assert saved["mesh"]["face_budget"] == 1234  # the flag over the file
    # what the stages did with them
    fit_cfg = json.loads((out / "fit" / "config.json").read_text())
    assert fit_cfg["steps"] == 3 and fit_cfg["gaussians_per_part"] == 40
    assert fit_cfg["lr"]["means"] == 0.02 and fit_cfg["device"] == "cpu"
    init = json.loads((out / "fit" / "init.json").read_text())
    assert max(init["diagnostics"]["grid"]) == 24  # the init's voxel grid: init.resolution
    joints = json.loads((out / "articulate" / "joints.json").read_text())
    assert joints["config"]["pivot_at"] == "min_norm" and joints["config"]["threshold_deg"] == 4.0
    j = joints["joints"][0]
    q1 = j["amount"]
    assert j["upper"] - j["lower"] == pytest.approx(abs(q1) * 1.5, rel=1e-6)  # padded by 0.25 |q1|

    code, shown, _ = run_main("config", "show", "--run", out, "--format", "json")
    assert code == 0 and json.loads(shown)["train"]["steps"] == 3  # what a rerun starts from

    # a rerun starts from OUT/config.toml: a new pad changes the joints, the fit settings stay
    code, _, err = run_main(
        "run", capture_dir, "--out", out, "--from", "articulate", "--set", "joints.pad_fraction=0"
    )
    assert code == 2 and "stopped before the mesh stage" in err, err
    again = tomllib.loads((out / "config.toml").read_text())
    assert again["train"]["steps"] == 3 and again["init"]["resolution"] == 24
    assert again["joints"]["pad_fraction"] == 0.0 and again["mesh"]["face_budget"] == 1234
    j2 = json.loads((out / "articulate" / "joints.json").read_text())["joints"][0]
    assert j2["upper"] - j2["lower"] == pytest.approx(abs(q1), rel=1e-6)

    # a setting of the reused fit cannot change on a rerun: one line naming it, nothing touched
    before = (out / "config.toml").read_text()
    code, _, err = run_main(
        "run", capture_dir, "--out", out, "--from", "articulate", "--steps", "5"
    )
    assert code == 2
    assert err.strip().count("\n") == 0 and "train.steps: 3 -> 5" in err, err
    assert (out / "config.toml").read_text() == before


def test_bad_setting_exits_2_before_anything_runs(capture_dir, tmp_path):
    out = tmp_path / "out"
    code, _, err = run_main("run", capture_dir, "--out", out, "--set", "mesh.voxel=0.004")
    assert code == 2 and not out.exists()
    assert err.strip().count("\n") == 0, err
    assert "unknown setting 'mesh.voxel'; valid keys of section [mesh]: voxel_fraction" in err
    code, _, err = run_main("run", capture_dir, "--out", out, "--set", "train.steps=lots")
    assert code == 2 and "train.steps = 'lots': expected int" in err and not out.exists()


def test_config_show_prints_a_file_that_run_accepts(tmp_path):
    code, text, err = run_main(
        "config", "show", "--preset", "paper", "--set", "mesh.face_budget=777"
    )
    assert code == 0, err
    tree = tomllib.loads(text)
    assert tree["preset"] == "paper" and tree["train"]["steps"] == 10_000
    assert tree["mesh"]["face_budget"] == 777 and tree["collision"]["max_convex_hull"] == 16
    f = tmp_path / "start.toml"
    f.write_text(text)
    code, again, err = run_main("config", "show", "--config", f)
    assert code == 0 and tomllib.loads(again) == tree, err
    code, keys, _ = run_main("config", "keys", "check")
    assert code == 0 and "check.duration" in keys and "(--check-duration)" in keys
    assert "check.tolerances.penetration" in keys and "check.seed" not in keys
