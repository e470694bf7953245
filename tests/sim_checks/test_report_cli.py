"""The good fixture passes everywhere; JUnit/JSON shapes; exit codes of `structuregs check`."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest
from typer.testing import CliRunner

from sim_checks import CheckConfig, run_checks, to_junit
from sim_checks.fixture_asset import edit_xml, find
from sim_checks.report import CheckReport, CheckResult, render_table

ALL_RULES = {
    "static.xml_parses",
    "static.finite_numbers",
    "static.number_syntax",
    "static.unique_names",
    "static.tree",
    "static.joint_limits",
    "static.effort_velocity",
    "static.joint_axes",
    "static.inertial",
    "static.mesh_paths",
    "static.mesh_geometry",
    "mujoco.compile",
    "mujoco.model_matches",
    "mujoco.rest_penetration",
    "mujoco.limit_penetration",
    "mujoco.reachability",
    "mujoco.stability",
    "mujoco.rest_drift",
    "yourdfpy.validate",
    "yourdfpy.mesh_refs",
    "yourdfpy.fk_agreement",
    "pybullet.load",
    "pybullet.joint_info",
    "pybullet.passive_limits",
    "pybullet.position_control",
    "pybullet.damping",
    "pybullet.rest_drift",
    "expect.limits",
}


@pytest.fixture(scope="module")
def good_report(good_template):
    return run_checks(good_template, CheckConfig(seed=1))


def test_good_asset_passes_every_rule(good_report):
    rep = good_report
    assert rep.exit_code == 0, [(r.name, r.subject, r.message) for r in rep.failures()]
    assert [r.name for r in rep.results if r.status == "warn"] == []
    urdf = {r.name for r in rep.results if r.model == "model.urdf" and r.status == "pass"}
    assert urdf == ALL_RULES  # every rule ran and passed on the URDF
    xml = {r.name for r in rep.results if r.model == "model.xml" and r.status == "pass"}
    assert {n for n in ALL_RULES if n.split(".")[0] in ("static", "mujoco", "expect")} <= xml
    fk = rep.by_name("yourdfpy.fk_agreement")[0]
    assert fk.details["libraries"] == ["mujoco", "pybullet", "yourdfpy"]
    assert fk.details["max_error"] < 1e-6
    stab = rep.by_name("mujoco.stability", "model.urdf")[0].details
    assert stab["warnings"] == {} and stab["base_drift"] == 0.0 and stab["max_speed"] > 0.01


def test_junit_shape(good_template, tmp_path):
    bad = tmp_path / "bad"
    shutil.copytree(good_template, bad)
    edit_xml(
        bad / "model.urdf", lambda r: find(r, "joint[@name='hinge']/limit").set("lower", "0.5")
    )
    rep = run_checks(bad, CheckConfig(duration=0.5, skip=("pybullet",)))
    root = ET.fromstring(to_junit(rep))
    assert root.tag == "testsuites"
    suites = root.findall("testsuite")
    assert [s.get("name") for s in suites] == [
        "sim_checks:model.urdf",
        "sim_checks:model.xml",
        "sim_checks:model.urdf+model.xml",
    ]
    total_fail = 0
    for s in suites:
        cases = s.findall("testcase")
        assert int(s.get("tests")) == len(cases) > 0
        fails = [c for c in cases if c.find("failure") is not None]
        skips = [c for c in cases if c.find("skipped") is not None]
        assert int(s.get("failures")) == len(fails)
        assert int(s.get("skipped")) == len(skips)
        assert int(s.get("errors")) == 0 and float(s.get("time")) >= 0
        for c in cases:
            assert (
                c.get("classname").startswith("sim_checks.")
                and c.get("name")
                and c.get("time") is not None
            )
        for c in fails:
            f = c.find("failure")
            assert f.get("message") and f.get("type")
        total_fail += len(fails)
    assert int(root.get("failures")) == total_fail >= 1
    names = [c.get("name") for c in suites[0].findall("testcase") if c.find("failure") is not None]
    assert "joint_limits[hinge]" in names


def test_junit_load_error_is_an_error_case():
    rep = CheckReport(asset="x", load_error="asset not found: x")
    root = ET.fromstring(to_junit(rep))
    err = root.find("testsuite/testcase/error")
    assert err is not None and "not found" in err.get("message") and root.get("errors") == "1"


def test_table_names_subject_and_summary(good_report):
    rep = CheckReport(
        asset="a",
        results=[
            CheckResult(
                "static.joint_limits",
                "fail",
                "joint 'j' lower > upper",
                subject="j",
                model="model.urdf",
            )
        ],
    )
    text = render_table(rep)
    assert "FAIL" in text and "static.joint_limits" in text and " j " in text
    assert text.splitlines()[-1].startswith("FAILED: 0 passed, 1 failed")
    assert render_table(good_report).splitlines()[-1].startswith("OK: ")


def _cli():
    from structuregs.cli import app

    return CliRunner(), app


def test_cli_exit_codes_and_outputs(good_template, tmp_path):
    runner, app = _cli()
    out_json, out_xml = tmp_path / "r.json", tmp_path / "r.xml"
    res = runner.invoke(
        app,
        [
            "check",
            str(good_template),
            "--json",
            str(out_json),
            "--junit",
            str(out_xml),
            "--skip",
            "pybullet",
            "--duration",
            "0.5",
            "--seed",
            "2",
            "-q",
        ],
    )
    assert res.exit_code == 0, res.output
    data = json.loads(out_json.read_text())
    assert (
        data["exit_code"] == 0
        and data["config"]["seed"] == 2
        and data["config"]["skip"] == ["pybullet"]
    )
    assert not any(r["name"].startswith("pybullet.") for r in data["results"])
    assert ET.parse(out_xml).getroot().tag == "testsuites"

    bad = tmp_path / "bad"
    shutil.copytree(good_template, bad)
    spec = json.loads((bad / "expected_limits.json").read_text())
    spec["joints"]["slide"]["upper"] = 0.2
    (tmp_path / "spec.yaml").write_text(__import__("yaml").safe_dump(spec))
    res = runner.invoke(
        app,
        [
            "check",
            str(bad / "model.xml"),
            "--expect",
            str(tmp_path / "spec.yaml"),
            "--skip",
            "mujoco",
            "--skip",
            "static",
        ],
    )
    assert res.exit_code == 1, res.output
    assert "expect.limits" in res.output and "slide" in res.output

    res = runner.invoke(app, ["check", str(tmp_path / "missing")])
    assert res.exit_code == 2 and "not found" in res.output
    res = runner.invoke(app, ["check", str(good_template), "--tolerance", "bogus=1"])
    assert res.exit_code == 2 and "penetration" in res.output  # lists the valid names
    res = runner.invoke(app, ["check", str(good_template), "--skip", "bullet"])
    assert res.exit_code == 2 and "pybullet" in res.output


def test_installed_command_runs(good_template, tmp_path):
    exe = shutil.which("structuregs") or str(
        __import__("pathlib").Path(sys.executable).parent / "structuregs"
    )
    proc = subprocess.run(
        [
            exe,
            "check",
            str(good_template / "model.xml"),
            "--duration",
            "0.5",
            "--tolerance",
            "penetration=0.002",
        ],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "mujoco.stability" in proc.stdout and proc.stdout.strip().splitlines()[-1].startswith(
        "OK:"
    )


def test_json_report_is_strict_json_with_nan_details():
    import numpy as np

    from sim_checks.report import to_json

    rep = CheckReport(
        asset="a",
        results=[
            CheckResult(
                "static.joint_axes",
                "fail",
                "axis not finite",
                subject="j",
                details={"axis": np.array([np.nan, 1.0, 0.0]), "n": float("inf")},
            )
        ],
    )
    data = json.loads(to_json(rep))  # allow_nan=False inside: would raise on a bare NaN
    assert data["results"][0]["details"] == {"axis": ["nan", 1.0, 0.0], "n": "inf"}
    assert data["exit_code"] == 1 and data["counts"]["fail"] == 1
