"""From a two-state capture to a checked URDF/MJCF with the Python API, stage by stage.

    python examples/capture_to_asset.py                 # renders builtin:laptop first
    python examples/capture_to_asset.py path/to/capture # your own capture folder

Each stage's output is kept under out/example/ so that you can inspect or rerun it.
"""

import sys
from pathlib import Path

from structuregs.capture.io import read_capture
from structuregs.capture.render import RenderConfig, render_capture
from structuregs.pipeline.stages import (
    articulate_stage,
    check_stage,
    export_stage,
    fit_stage,
    mesh_stage,
)
from structuregs.settings.resolve import from_options

out = Path("out/example")
if len(sys.argv) > 1:
    capture_dir = Path(sys.argv[1])
else:  # a small synthetic capture with exact ground truth
    capture_dir = render_capture(
        "builtin:laptop",
        out / "capture",
        RenderConfig(views=24, width=96, height=96),
        overwrite=True,
    )

capture = read_capture(capture_dir)
cfg = from_options(preset="quick", seed=0)  # or resolve_config(files=["run.toml"], sets=[...])

fit = fit_stage(capture, out / "fit", cfg)  # Gaussians, boxes T0, motions T1 per part
joints = articulate_stage(fit, out / "articulate", cfg)  # revolute/prismatic, axis, pivot, limits
for j in joints:
    print(f"{j.name}: {j.type}, axis {j.axis.round(3)}, range [{j.lower:.3f}, {j.upper:.3f}]")
meshes = mesh_stage(fit, capture, out / "mesh", cfg)  # TSDF mesh per part (world, state 0)
export_stage(fit, joints, meshes, out / "asset", cfg, name="laptop")  # URDF + MJCF + hulls
report = check_stage(out / "asset", out / "check", cfg)  # MuJoCo, PyBullet, yourdfpy
print("sim check:", "pass" if report.exit_code == 0 else "fail", "->", out / "asset")
