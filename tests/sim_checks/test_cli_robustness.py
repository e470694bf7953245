"""`structuregs check` options and outputs: bad values and unusable paths are exit 2 with one
line (never a traceback, never exit 1, which CI reads as a failed asset); a crash in a
simulator never escapes; each result is one table row; large models scale."""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest
from typer.testing import CliRunner

from sim_checks import CheckConfig, run_checks
from sim_checks.config import CheckOptionError
from sim_checks.report import CheckReport, CheckResult, render_table


def _cli():
    from structuregs.cli import app

    return CliRunner(), app


def _error_lines(res) -> list[str]:
    return [ln for ln in res.output.splitlines() if ln.strip()]


@pytest.mark.parametrize("value", ["-1", "0", "nan", "inf"])
def test_bad_duration_is_a_bad_option(good_template, tmp_path, value):
    runner, app = _cli()
    out = tmp_path / "r.json"
    res = runner.invoke(
        app, ["check", str(good_template), "--check-duration", value, "--json", str(out)]
    )
    assert res.exit_code == 2, res.output
    lines = _error_lines(res)
    assert len(lines) == 1 and lines[0].startswith("error: --check-duration"), lines
    assert not out.exists()  # nothing ran, nothing written
    with pytest.raises(CheckOptionError):
        CheckConfig(duration=float(value))


@pytest.mark.parametrize("flag", ["--json", "--junit"])
def test_unwritable_report_path_is_exit_2_before_checking(good_template, tmp_path, flag):
    runner, app = _cli()
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    res = runner.invoke(app, ["check", str(good_template), flag, str(blocker / "r.out")])
    assert res.exit_code == 2, res.output
    lines = _error_lines(res)
    assert len(lines) == 1 and flag in lines[0] and "not a folder" in lines[0], lines
    res = runner.invoke(app, ["check", str(good_template), flag, str(tmp_path)])
    assert res.exit_code == 2 and "is a folder" in res.output


def test_report_write_failure_after_a_pass_is_exit_2(good_template, tmp_path, monkeypatch):
    import sim_checks.report as report_mod

    def refuse(path, text):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(report_mod, "write_text_atomic", refuse)
    runner, app = _cli()
    res = runner.invoke(
        app,
        [
            "check",
            str(good_template / "model.xml"),
            "--skip",
            "mujoco",
            "--json",
            str(tmp_path / "r.json"),
        ],
    )
    assert res.exit_code == 2, res.output
    lines = _error_lines(res)
    assert lines == [
        f"error: --json {tmp_path / 'r.json'}: cannot write the report (Permission denied)"
    ]
    assert res.exception is None or isinstance(res.exception, SystemExit)


def test_reports_are_written_whole(good_template, tmp_path):
    from sim_checks.report import write_json_report

    rep = CheckReport(asset="a", results=[CheckResult("static.tree", "pass", "ok")])
    target = tmp_path / "deep" / "r.json"
    write_json_report(rep, target)
    assert json.loads(target.read_text())["exit_code"] == 0
    assert [p.name for p in target.parent.iterdir()] == ["r.json"]  # no temporary left over


def test_multi_line_messages_stay_one_row():
    rep = CheckReport(
        asset="a",
        results=[
            CheckResult("mujoco.compile", "fail", "Error: bad mesh\nElement 'geom', line 3\n"),
            CheckResult("static.tree", "pass", "one tree"),
        ],
        load_error="XML Error: x\nElement 'compiler', line 2",
    )
    rep.results[0].model = rep.results[1].model = "m.xml"
    lines = render_table(rep).splitlines()
    assert lines[0] == "LOAD ERROR  XML Error: x | Element 'compiler', line 2"
    rows = [ln for ln in lines if ln.strip().startswith(("FAIL", "PASS"))]
    assert len(rows) == 2 and "bad mesh | Element 'geom', line 3" in rows[0]
    assert len(lines) == 6  # load error, model header, column header, 2 rows, summary


NAN_MJCF = """<mujoco model="nan"><worldbody><body name="b"><joint name="h" axis="nan 1 0"
  range="-1 1"/><geom size="0.1"/></body></worldbody></mujoco>"""


def test_nan_in_mjcf_fails_statically_and_reports_are_written(tmp_path):
    xml = tmp_path / "nan.xml"
    xml.write_text(NAN_MJCF)
    out_json, out_xml = tmp_path / "r.json", tmp_path / "r.xml"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "structuregs.cli",
            "check",
            str(xml),
            "--json",
            str(out_json),
            "--junit",
            str(out_xml),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 1, proc.stdout + proc.stderr
    data = json.loads(out_json.read_text())
    by = {r["name"]: r for r in data["results"]}
    assert by["static.finite_numbers"]["status"] == "fail"
    assert "'nan 1 0'" in by["static.finite_numbers"]["message"]
    # nothing non-finite is handed to MuJoCo
    assert (
        by["mujoco.compile"]["status"] == "skip"
        and "finite_numbers" in by["mujoco.compile"]["message"]
    )
    assert ET.parse(out_xml).getroot().get("failures") != "0"


def test_a_simulator_crash_is_a_failed_compile_not_a_crash(good_template, tmp_path, monkeypatch):
    """The compile runs in a child process first: a child killed by a signal becomes a failed
    mujoco.compile naming the signal, and every other rule still reports."""
    fake = tmp_path / "python"
    fake.write_text("#!/bin/sh\nkill -SEGV $$\n")
    fake.chmod(0o755)
    monkeypatch.setattr(sys, "executable", str(fake))
    rep = run_checks(good_template / "model.xml", CheckConfig(duration=0.5))
    comp = rep.by_name("mujoco.compile")[0]
    assert comp.status == "fail" and "SIGSEGV" in comp.message, comp.message
    assert {r.status for r in rep.by_name("mujoco.stability")} == {"skip"}
    assert rep.by_name("static.tree")[0].status == "pass" and rep.exit_code == 1


def test_long_chain_scales_and_reports_progress(tmp_path):
    """A generated 40-link chain: every MuJoCo rule ran on every joint, found nothing, and the
    progress callback saw each rule (timing is the benchmark's business)."""
    from sim_checks.fixture_asset import chain_urdf_text

    urdf = tmp_path / "chain.urdf"
    urdf.write_text(chain_urdf_text(40))
    seen: list[tuple[str, str]] = []
    rep = run_checks(
        urdf,
        CheckConfig(duration=0.5, fk_samples=2, skip=("pybullet",)),
        progress=lambda model, rule: seen.append((model, rule)),
    )
    assert rep.exit_code == 0, [(r.name, r.subject, r.message) for r in rep.failures()]
    reach = rep.by_name("mujoco.reachability")[0]
    assert len(reach.details["pushes"]) == 2 * 39  # below MAX_PUSHES: every joint, both sides
    # each joint at each limit adds no overlap; only the all-joints poses (the chain curls
    # onto itself) are reported, as the house-rule warning they are
    lim = rep.by_name("mujoco.limit_penetration")
    assert {(r.status, r.subject) for r in lim} <= {
        ("pass", ""),
        ("warn", "all@lower"),
        ("warn", "all@upper"),
    }
    assert ("chain.urdf", "mujoco.reachability") in seen and ("chain.urdf", "static.tree") in seen


def test_old_duration_flag_still_works_with_a_warning(good_template, tmp_path):
    """`check --duration` is the deprecated name of --check-duration (the name `run` uses)."""
    runner, app = _cli()
    out = tmp_path / "r.json"
    res = runner.invoke(
        app,
        [
            "check",
            str(good_template),
            "--duration",
            "0.25",
            "--skip",
            "pybullet",
            "--json",
            str(out),
            "--quiet",
        ],
    )
    assert res.exit_code == 0, res.output
    assert "--duration is deprecated; use --check-duration" in res.output
    assert json.loads(out.read_text())["config"]["duration"] == 0.25
