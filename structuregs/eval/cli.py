"""``structuregs eval OUT --gt CAPTURE/gt.json [--json out.json]``."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, cast

import typer

if TYPE_CHECKING:
    from structuregs.eval.metrics import ChamferMode


def eval_cmd(
    out: Path = typer.Argument(
        ..., help="Pipeline output folder (articulate/joints.json, mesh/, optional nvs/)."
    ),
    gt: Path = typer.Option(
        ..., "--gt", help="Ground truth: CAPTURE/gt.json (or the capture folder)."
    ),
    json_out: Path | None = typer.Option(
        None, "--json", help="Also write the full report as JSON here."
    ),
    n_points: int = typer.Option(
        10_000, help="Points sampled per mesh for Chamfer (paper: 10,000)."
    ),
    chamfer: str = typer.Option(
        "paris", help="Chamfer convention: 'paris' (squared, summed) or 'l1'."
    ),
    seed: int = typer.Option(0, help="Sampling seed."),
    align: str = typer.Option(
        "auto",
        help="Frame of the comparison: auto (none for rendered captures, the marker's "
        "frame for SfM captures with a marker, else a similarity of the SfM cameras onto the "
        "true ones), none, or cameras.",
    ),
) -> None:
    """Score joints and part meshes against ground truth with the paper's metrics."""
    from structuregs.eval.evaluate import EvalConfig, evaluate
    from structuregs.eval.io import read_ground_truth, read_prediction

    if chamfer not in ("paris", "l1"):
        raise typer.BadParameter(f"--chamfer must be 'paris' or 'l1', got {chamfer!r}")
    from structuregs.eval.align import alignment_for
    from structuregs.run_layout import RunLayout
    from structuregs.safety import check_report_path

    run = RunLayout(out)  # the report never goes over the truth or what is scored
    check_report_path(json_out, [gt, run.articulate_dir, run.mesh_dir, run.nvs_dir], "--json")
    truth = read_ground_truth(gt)  # first: a malformed truth fails before the meshes load
    joints, meshes, images = read_prediction(out)
    alignment = alignment_for(out, gt, align)
    joints = [alignment.apply_joint(j) for j in joints]
    meshes = {k: alignment.apply_mesh(m) for k, m in meshes.items()}
    report = evaluate(
        joints,
        meshes,
        truth,
        images=images,
        cfg=EvalConfig(n_points=n_points, chamfer=cast("ChamferMode", chamfer), seed=seed),
    )
    report.config["alignment"] = alignment.to_dict()
    typer.echo(report.table())
    how = {
        "none": "the capture's own frame",
        "marker": "the marker's frame (no alignment)",
        "cameras": f"a similarity of {alignment.cameras} SfM cameras onto the true ones "
        f"(scale {alignment.scale:.4g}, camera RMSE {alignment.camera_rmse or 0:.4g} m)",
    }
    typer.echo(f"compared in {how[alignment.mode]}")
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        report.to_json(json_out)
        typer.echo(f"report: {json_out}")
