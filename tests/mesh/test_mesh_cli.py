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


def test_mesh_cli_keeps_the_measured_surface_of_a_thin_part(tmp_path):
    # a door 2 cm thick whose Gaussians (and fitted box) sit 2 cm behind the surface that the
    # capture's depth maps measure: `structuregs mesh` puts the door where the depth maps see it
    import trimesh

    from structuregs.capture.io import write_capture
    from structuregs.capture.types import Capture, StateCapture, View
    from structuregs.mesh import hemisphere_cameras
    from structuregs.mesh.synthetic import gaussians_on_mesh, raycast_views
    from structuregs.model.io import save_fit
    from structuregs.model.types import FitResult, FittedPart, OrientedBox, RigidMotion

    door = trimesh.creation.box(extents=[0.4, 0.02, 0.5]).apply_translation([0, 0, 0.25])
    behind = door.copy().apply_translation([0, 0.02, 0])
    box = OrientedBox(np.array([0, 0.02, 0.25]), np.eye(3), np.array([0.2, 0.01, 0.25]))
    part = FittedPart(0, "door", True, box, RigidMotion.identity(), gaussians_on_mesh(behind, 3000))
    save_fit(tmp_path / "fit", FitResult([part]))
    cams = hemisphere_cameras(12, center=(0, 0, 0.25), radius=1.2, width=48, height=48)
    blank = np.zeros((48, 48, 3), np.uint8)
    views = [
        View(f"{i}", blank, v.depth > 0, v.camera, depth=v.depth.astype(np.float32))
        for i, v in enumerate(raycast_views(door, cams))
    ]
    cap = write_capture(
        Capture((StateCapture("start", views[:6]), StateCapture("end", views[6:]))),
        tmp_path / "cap",
    )
    app = typer.Typer()
    app.command()(mesh_cmd)
    out = tmp_path / "run" / "mesh"
    args = [str(tmp_path / "fit"), "--capture", str(cap), "--out", str(out)]
    res = CliRunner().invoke(app, [*args, "--voxel-fraction", str(1 / 48), "--face-budget", "0"])
    assert res.exit_code == 0, res.output
    mesh = read_part_meshes(out)["door"]
    voxel = json.loads((out / "meshes.json").read_text())["parts"][0]["voxel_size"]
    assert mesh.bounds[0][1] < -0.01 + voxel  # the measured front face, 2 cm before the box
    _, dist, _ = trimesh.proximity.closest_point(
        mesh, trimesh.sample.sample_surface(door, 2000, seed=0)[0]
    )
    assert np.mean(dist) < voxel
