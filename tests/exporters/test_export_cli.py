"""`structuregs convert` through its typer function (registered in structuregs/cli.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from exporters.cli import _parse_masses, convert
from structuregs.errors import StructureGSError

PARTNET = Path(__file__).resolve().parents[2].parent / "shared" / "assets" / "partnet"
OBJ = PARTNET / "gensim2_stapler_press_103099" / "mobility.urdf"

app = typer.Typer()
app.command()(convert)


@pytest.mark.skipif(not OBJ.is_file(), reason="shared assets not found")
def test_cli_convert(tmp_path):
    out = tmp_path / "stapler"
    args = [
        str(OBJ),
        "--out",
        str(out),
        "--preset",
        "quick",
        "--max-hulls",
        "4",
        "--mass",
        "link_1=0.2",
    ]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output + repr(res.exception)
    assert "link_1: mass 0.2 kg" in res.output
    assert "hulls" in res.output
    assert (out / "model.urdf").is_file() and (out / "model.xml").is_file()
    # existing output without --overwrite: a clear error, folder untouched
    before = sorted(p.name for p in out.iterdir())
    res = CliRunner().invoke(app, args)
    assert res.exit_code != 0 and "exists" in str(res.exception)
    assert sorted(p.name for p in out.iterdir()) == before
    res = CliRunner().invoke(app, args + ["--overwrite"])
    assert res.exit_code == 0, res.output


def test_cli_bad_mass_and_preset(tmp_path):
    with pytest.raises(StructureGSError, match="LINK=KG"):
        _parse_masses(["link_1"])
    with pytest.raises(StructureGSError, match="LINK=KG"):
        _parse_masses(["link_1=-3"])
    assert _parse_masses(["a=1.5", "b=2"]) == (("a", 1.5), ("b", 2.0))
    res = CliRunner().invoke(app, [str(OBJ), "--out", str(tmp_path / "x"), "--preset", "nope"])
    assert res.exit_code != 0 and "unknown --preset" in str(res.exception)
    assert not (tmp_path / "x").exists()


@pytest.mark.skipif(not OBJ.is_file(), reason="shared assets not found")
def test_installed_command(tmp_path):
    """The `structuregs convert` entry point as a user runs it (exit code 2 on a project error)."""
    import shutil
    import subprocess

    exe = shutil.which("structuregs")
    if exe is None:
        pytest.skip("structuregs is not installed in this environment")
    out = tmp_path / "stapler"
    proc = subprocess.run(
        [exe, "convert", str(OBJ), "--out", str(out), "--preset", "quick", "--max-hulls", "4"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (out / "model.xml").is_file() and "hulls" in proc.stdout
    bad = subprocess.run(
        [exe, "convert", str(tmp_path / "missing.urdf"), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2 and "input asset not found" in bad.stderr
    assert not (tmp_path / "o").exists()
