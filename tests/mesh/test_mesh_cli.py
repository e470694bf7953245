import json

import numpy as np
import typer
from typer.testing import CliRunner

from helpers.stage_inputs import BOX_EXTENTS, box_fit_and_capture
from structuregs.mesh import read_part_meshes
from structuregs.mesh.cli import mesh_cmd


def test_mesh_cli_on_fit_and_capture(tmp_path):
    fit, cap = box_fit_and_capture(tmp_path)
    app = typer.Typer()
    app.command()(mesh_cmd)
    out = tmp_path / "run" / "mesh"
    res = CliRunner().invoke(
        app,
        [
            str(fit),
            "--capture",
            str(cap),
            "--out",
            str(out),
            "--voxel-fraction",
            str(1 / 40),
            "--face-budget",
            "1500",
        ],
    )
    assert res.exit_code == 0, res.output
    index = json.loads((out / "meshes.json").read_text())
    assert (
        index["parts"][0]["name"] == "base" and index["parts"][0]["views"] == 8
    )  # 4 + 4 (state 1)
    mesh = read_part_meshes(out)["base"]
    assert mesh.is_watertight and len(mesh.faces) <= 1500
    box_volume = float(np.prod(BOX_EXTENTS))
    assert abs(mesh.volume - box_volume) / box_volume < 0.25
