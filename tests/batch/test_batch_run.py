"""`structuregs batch run` over three built-in captures with the quick preset (slow: minutes)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from structuregs.batch import read_results, run_batch

REPO = Path(__file__).resolve().parents[2]
OBJECTS = {"drawer": "prismatic", "laptop": "revolute", "lid_box": "revolute"}


@pytest.mark.slow
def test_batch_run_three_builtin_captures(tmp_path):
    captures = tmp_path / "captures"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    for name in OBJECTS:
        subprocess.run(
            [
                sys.executable,
                "-m",
                "structuregs.cli",
                "render",
                f"builtin:{name}",
                "--out",
                str(captures / name),
                "--views",
                "12",
                "--width",
                "64",
                "--height",
                "64",
                "--quiet",
            ],
            cwd=REPO,
            env=env,
            check=True,
            capture_output=True,
        )
    manifest = tmp_path / "captures.yaml"
    manifest.write_text(
        "defaults: {preset: quick, steps: 300, device: cpu, check_duration: 1.0}\n"
        "captures:\n" + "".join(f"  - captures/{n}\n" for n in OBJECTS)
    )
    out = tmp_path / "out"
    outcome = run_batch("run", manifest, out, jobs=2, progress=False)

    assert [r["id"] for r in outcome.rows] == [f"captures__{n}" for n in sorted(OBJECTS)]
    for row in outcome.rows:
        name = row["id"].split("__")[1]
        assert row["status"] == "ok", (row["id"], row["error"], row.get("log_tail"))
        folder = out / row["id"]
        assert (folder / "asset" / "model.urdf").is_file() and (folder / "report.html").is_file()
        # the pipeline's own summary names the final folder, not the temporary one
        summary = json.loads((folder / "pipeline.json").read_text())
        assert summary["urdf"] == str((folder / "asset" / "model.urdf").resolve())
        assert row["verdict"] in ("pass", "fail") and row["exit_code"] in (0, 1)
        assert row["joints"], row["id"]  # a movable part was found and exported
        assert OBJECTS[name] in {j["type"] for j in row["joints"]}, (name, row["joints"])
        assert {"fit", "mesh", "export", "check"} <= set(row["seconds"])
        assert "axis_error_deg" in row["metrics"]  # built-ins carry ground truth
        assert (out / row["outputs"]["thumbnail"]).is_file()
    doc = read_results(out)
    assert doc["batch"]["complete"] and doc["batch"]["ran"] == len(OBJECTS)
    assert "captures__laptop/report.html" in (out / "index.html").read_text()

    again = run_batch("run", manifest, out, jobs=2, progress=False)
    assert again.ran == [] and again.reused == [r["id"] for r in outcome.rows]
