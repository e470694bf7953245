"""From the outside: every stage command takes --config and --set like `run`; a stage run on a
folder with saved settings (its own config.toml, or its run folder's) starts from them; what
the stage used lands in its output; a bad key is one line naming it and nothing is written."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import tomllib

from helpers.safety import run_main
from helpers.stage_inputs import TINY_FIT_ARGS, box_fit_and_capture
from helpers.synth import drawer_capture
from sim_checks.fixture_asset import write_good_asset
from structuregs.capture.io import write_capture
from structuregs.io_utils import mark_output_dir
from structuregs.model.io import save_fit
from structuregs.model.types import FitResult, FittedPart, OrientedBox, RigidMotion
from structuregs.settings.files import write_run_config
from structuregs.settings.resolve import resolve_config

PARTNET = Path(__file__).resolve().parents[2].parent / "shared" / "assets" / "partnet"
STAPLER = PARTNET / "gensim2_stapler_press_103099" / "mobility.urdf"

TINY_FIT = [*TINY_FIT_ARGS, "--no-progress"]


def _saved(folder: Path) -> dict:
    return tomllib.loads((folder / "config.toml").read_text())


def _one_line_error(code: int, err: str, *needles: str) -> None:
    assert code == 2 and err.strip().count("\n") == 0, err
    for n in needles:
        assert n in err, err


def _run_folder(root: Path, *sets: str) -> Path:
    """A run folder as `structuregs run` leaves it: marked, with its resolved config.toml."""
    root.mkdir(parents=True)
    mark_output_dir(root, "pipeline run")
    write_run_config(root / "config.toml", resolve_config(sets=sets))
    return root


@pytest.fixture(scope="module")
def capture_dir(tmp_path_factory):
    cap, _ = drawer_capture(n_views=8, size=32, n_gauss=600)
    cap.meta = {}
    return write_capture(cap, tmp_path_factory.mktemp("stagecfg") / "capture")


def _hinge_fit(folder: Path) -> Path:
    """A fit folder with one revolute door (60 deg about z) and one drawer (0.2 m)."""
    box = OrientedBox(np.zeros(3), np.eye(3), np.ones(3) * 0.1)
    c, s = math.cos(math.radians(60)), math.sin(math.radians(60))
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    pivot = np.array([0.3, -0.1, 0.0])
    fit = FitResult(
        [
            FittedPart(0, "base", True, box, RigidMotion.identity()),
            FittedPart(1, "door", False, box, RigidMotion(R, pivot - R @ pivot)),
            FittedPart(2, "drawer", False, box, RigidMotion(np.eye(3), np.array([0, -0.2, 0]))),
        ]
    )
    save_fit(folder, fit)
    return folder


def _joints(folder: Path) -> dict:
    return {j["child"]: j for j in json.loads((folder / "joints.json").read_text())["joints"]}


def test_fit_writes_its_settings_and_the_next_stage_starts_from_them(capture_dir, tmp_path):
    fit = tmp_path / "fit"
    code, out, err = run_main(
        "fit",
        capture_dir,
        "--out",
        fit,
        *TINY_FIT,
        "--set",
        "init.resolution=24",
        "--set",
        "joints.pad_fraction=0.25",
    )
    assert code == 0, err
    assert "settings: the quick preset" in out
    saved = _saved(fit)
    assert saved["train"]["steps"] == 3 and saved["train"]["gaussians_per_part"] == 40
    assert saved["init"]["resolution"] == 24 and saved["num_parts"] == 2
    assert saved["joints"]["pad_fraction"] == 0.25 and saved["device"] == "cpu"
    # what the fit did with them
    assert json.loads((fit / "config.json").read_text())["steps"] == 3
    assert max(json.loads((fit / "init.json").read_text())["diagnostics"]["grid"]) == 24

    # articulate on that fit folder: the fit's tree (pad 0.25, the run's box pivot) is the start
    code, out, err = run_main("articulate", fit, "--out", tmp_path / "art")
    assert code == 0, err
    assert f"settings: {fit / 'config.toml'}" in out
    j = _joints(tmp_path / "art")["part_1"]
    assert j["upper"] - j["lower"] == pytest.approx(abs(j["amount"]) * 1.5, rel=1e-6)
    assert _saved(tmp_path / "art")["joints"] == {**saved["joints"], "pivot_at": "box"}
    assert _saved(tmp_path / "art")["train"] == saved["train"]  # the whole tree carried on
    # --set wins over the saved settings
    code, _, err = run_main(
        "articulate", fit, "--out", tmp_path / "art0", "--set", "joints.pad_fraction=0"
    )
    assert code == 0, err
    j0 = _joints(tmp_path / "art0")["part_1"]
    assert j0["upper"] - j0["lower"] == pytest.approx(abs(j["amount"]), rel=1e-6)


def test_init_takes_the_init_section(capture_dir, tmp_path):
    conf = tmp_path / "init.toml"
    conf.write_text("[init]\nresolution = 20\nmotion_estimate = 'off'\n")
    out = tmp_path / "init.json"
    code, _, err = run_main(
        "init", capture_dir, "--out", out, "--config", conf, "--set", "init.resolution=24"
    )
    assert code == 0, err
    diag = json.loads(out.read_text())["diagnostics"]
    assert max(diag["grid"]) == 24  # --set over the file
    assert diag["settings"]["resolution"] == 24 and diag["settings"]["motion_estimate"] == "off"
    code, _, err = run_main(
        "init", capture_dir, "--out", tmp_path / "x.json", "--set", "init.res=2"
    )
    _one_line_error(code, err, "unknown setting 'init.res'", "resolution")
    assert not (tmp_path / "x.json").exists()


def test_articulate_precedence_config_file_then_flags_then_set(tmp_path):
    fit = _hinge_fit(tmp_path / "fit")
    conf = tmp_path / "joints.toml"
    conf.write_text("[joints]\npad_rad = 0.2\npad_fraction = 0.5\n")
    code, out, err = run_main(
        "articulate",
        fit,
        "--out",
        tmp_path / "a",
        "--config",
        conf,
        "--pad-fraction",
        "0.1",
        "--set",
        "joints.pad_m=0.05",
    )
    assert code == 0, err
    assert "settings: the quick preset" in out  # a bare fit folder: no saved settings
    door, drawer = _joints(tmp_path / "a")["door"], _joints(tmp_path / "a")["drawer"]
    q = math.radians(60)
    assert door["upper"] == pytest.approx(q + 0.1 * q + 0.2, abs=1e-6)  # file pad_rad, flag frac
    assert drawer["upper"] - drawer["lower"] == pytest.approx(0.2 * 1.2 + 0.1, abs=1e-6)
    saved = _saved(tmp_path / "a")["joints"]
    assert (saved["pad_fraction"], saved["pad_rad"], saved["pad_m"]) == (0.1, 0.2, 0.05)
    assert saved["pivot_at"] == "min_norm"  # the command's own default without saved settings


def test_a_stage_folder_of_a_run_starts_from_the_run_settings(tmp_path):
    run = _run_folder(tmp_path / "run", "joints.pad_rad=0.3", "seed=7")
    _hinge_fit(run / "fit")
    code, out, err = run_main("articulate", run / "fit", "--out", tmp_path / "a")
    assert code == 0, err
    assert f"settings: {run / 'config.toml'}" in out
    assert _joints(tmp_path / "a")["door"]["upper"] == pytest.approx(math.radians(60) + 0.3)
    assert _saved(tmp_path / "a")["seed"] == 7
    # an unmarked folder's config.toml is someone else's file: never read as settings
    other = tmp_path / "project"
    _hinge_fit(other / "fit")
    (other / "config.toml").write_text("baseURL = 'https://example.org'\n")
    code, out, err = run_main("articulate", other / "fit", "--out", tmp_path / "b")
    assert code == 0 and "settings: the quick preset" in out, err


def test_bad_stage_setting_is_one_line_and_writes_nothing(tmp_path):
    fit = _hinge_fit(tmp_path / "fit")
    out = tmp_path / "a"
    code, _, err = run_main("articulate", fit, "--out", out, "--set", "joints.pad=0.1")
    _one_line_error(code, err, "unknown setting 'joints.pad'", "pad_fraction")
    code, _, err = run_main("articulate", fit, "--out", out, "--set", "joints.pad_m=far")
    _one_line_error(code, err, "joints.pad_m = 'far': expected float")
    bad = tmp_path / "bad.toml"
    bad.write_text("[joints]\nthreshold = 4\n")
    code, _, err = run_main("articulate", fit, "--out", out, "--config", bad)
    _one_line_error(code, err, str(bad), "unknown setting 'joints.threshold'")
    assert not out.exists()


@pytest.fixture()
def mesh_inputs(tmp_path):
    return box_fit_and_capture(tmp_path)


def test_mesh_settings_change_the_meshes_and_are_saved(mesh_inputs, tmp_path):
    fit, cap = mesh_inputs
    conf = tmp_path / "mesh.toml"
    conf.write_text("[mesh]\nvoxel_fraction = 0.025\nface_budget = 600\n")
    faces = {}
    for budget in (None, 200):
        out = tmp_path / f"mesh_{budget}"
        extra = ["--set", f"mesh.face_budget={budget}"] if budget else []
        code, _, err = run_main(
            "mesh", fit, "--capture", cap, "--out", out, "--config", conf, *extra
        )
        assert code == 0, err
        index = json.loads((out / "meshes.json").read_text())
        faces[budget] = index["parts"][0]["faces"]
        saved = _saved(out)
        assert saved["preset"] == "paper"  # the command's default without saved settings
        assert saved["mesh"]["voxel_fraction"] == 0.025
        assert saved["mesh"]["face_budget"] == (budget or 600)
    assert 200 < faces[None] <= 600 and faces[200] <= 200


def test_check_settings_reach_the_report(tmp_path):
    asset = write_good_asset(tmp_path / "asset")
    skip = ["--skip", "pybullet,yourdfpy"]
    report = tmp_path / "r.json"
    code, _, err = run_main(
        "check", asset, *skip, "--json", report, "--set", "check.duration=0.25", "--seed", "3"
    )
    assert code == 0, err
    cfg = json.loads(report.read_text())["config"]
    assert cfg["duration"] == 0.25 and cfg["seed"] == 3 and cfg["strict"] is False
    # a run's asset is checked with the run's settings (strict house rules, its duration)
    run = _run_folder(tmp_path / "run", "check.duration=0.5")
    shutil.copytree(asset, run / "asset")
    code, out, err = run_main("check", run / "asset", *skip, "--json", report)
    assert f"settings: {run / 'config.toml'}" in out, err
    cfg = json.loads(report.read_text())["config"]
    assert cfg["duration"] == 0.5 and cfg["strict"] is True
    conf = tmp_path / "check.toml"
    conf.write_text("[check]\nstrict = false\n[check.tolerances]\npenetration = 0.004\n")
    code, _, err = run_main("check", run / "asset", *skip, "--json", report, "--config", conf)
    cfg = json.loads(report.read_text())["config"]
    assert not cfg["strict"] and cfg["tolerances"]["penetration"] == 0.004, err
    code, _, err = run_main("check", asset, "--set", "check.durration=1")
    _one_line_error(code, err, "unknown setting 'check.durration'", "duration")


@pytest.mark.skipif(not STAPLER.is_file(), reason="shared assets not found")
def test_convert_takes_the_collision_section(tmp_path):
    out = tmp_path / "stapler"
    code, _, err = run_main(
        "convert",
        STAPLER,
        "--out",
        out,
        "--preset",
        "quick",
        "--set",
        "collision.max_convex_hull=1",
        "--set",
        "export.density=250",
    )
    assert code == 0, err
    saved = _saved(out)
    assert saved["collision"]["max_convex_hull"] == 1 and saved["export"]["density"] == 250
    hulls: dict[str, int] = {}
    for f in (out / "meshes").glob("*collision*"):
        link = f.stem.split("_collision")[0]
        hulls[link] = hulls.get(link, 0) + 1
    # one hull a link, except where the clearance carving split a parent (at most 4x)
    assert hulls and min(hulls.values()) == 1 and max(hulls.values()) <= 4, hulls
    code, _, err = run_main(
        "convert", STAPLER, "--out", tmp_path / "x", "--set", "collision.hulls=2"
    )
    _one_line_error(code, err, "unknown setting 'collision.hulls'", "max_convex_hull")
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("command", ["fit", "init", "articulate", "mesh", "convert", "check"])
def test_every_stage_command_documents_its_settings(command, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    code, text, _ = run_main(command, "--help")
    assert code == 0
    assert "--config" in text and "--set" in text and "config.toml" in text
