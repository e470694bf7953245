"""`structuregs run`, `demo`, `eval` and `view`."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Optional

import typer

from structuregs.errors import StructureGSError


def _config(**kw):
    from structuregs.pipeline import PipelineConfig

    return PipelineConfig(**{k: v for k, v in kw.items() if v is not None})


def _print_summary(summary: dict) -> None:
    status = summary.get("check")
    typer.echo("")
    typer.echo(f"URDF:   {summary['urdf']}")
    typer.echo(f"MJCF:   {summary['mjcf']}")
    typer.echo(f"report: {summary['report']}")
    if status is not None:
        color = typer.colors.GREEN if status == "pass" else typer.colors.RED
        typer.secho(f"sim check: {status}", fg=color)
    times = ", ".join(f"{k} {v:.1f}s" for k, v in summary["timings"].items())
    typer.echo(f"timings: {times}")


def run(
    capture: Path = typer.Argument(..., help="capture folder (ours, PARIS, NeRF-synthetic, COLMAP) "
                                   "or a folder of photos with start/ and end/ (posed by SfM first)"),
    out: Path = typer.Option(..., "--out", "-o", help="output folder (one subfolder per stage)"),
    preset: str = typer.Option("quick", help="training preset: quick (CPU) or paper (GPU)"),
    steps: Optional[int] = typer.Option(None, help="override the preset's training steps"),
    num_parts: Optional[int] = typer.Option(None, help="total parts including the base"),
    seed: int = typer.Option(0, help="random seed"),
    device: str = typer.Option("auto", help="auto, cpu or cuda"),
    from_stage: str = typer.Option("fit", "--from",
                                   help="first stage to run: fit, articulate, mesh, export, "
                                        "check, eval, report (earlier stages are read from OUT)"),
    resume: bool = typer.Option(False, help="resume training from OUT/fit.partial"),
    holdout_every: int = typer.Option(0, help="hold out every k-th view for PSNR/SSIM (0: none)"),
    name: str = typer.Option("object", help="asset name written into URDF/MJCF"),
    check_duration: float = typer.Option(2.0, help="seconds of the MuJoCo stability check"),
    mesh_image_size: Optional[int] = typer.Option(
        None, help="longest side of the depth renders for TSDF fusion (default: the preset's)"),
    face_budget: Optional[int] = typer.Option(
        None, help="triangles per visual mesh (default: the preset's)"),
    max_hulls: Optional[int] = typer.Option(
        None, help="most convex hulls per link, CoACD (default: the preset's)"),
    marker: Optional[str] = typer.Option(
        None, help="photos: ArUco marker DICT:ID:SIZE_M in view (metric scale, world frame)"),
    object_height: Optional[float] = typer.Option(
        None, help="photos without a marker: the object's height in meters (scale)"),
) -> None:
    """Photos -> checked asset: (sfm,) fit, articulate, mesh, export, check, eval, report."""
    from structuregs.pipeline import run_pipeline

    cfg = _config(preset=preset, steps=steps, num_parts=num_parts, seed=seed, device=device,
                  holdout_every=holdout_every, check_duration=check_duration,
                  mesh_image_size=mesh_image_size, face_budget=face_budget, max_hulls=max_hulls,
                  marker=marker, object_height=object_height)
    summary = run_pipeline(capture, out, cfg, from_stage=from_stage, resume=resume, name=name)
    _print_summary(summary)
    if summary.get("check") == "fail":
        raise typer.Exit(1)


def demo(
    obj: str = typer.Option("drawer", "--object", help="built-in object: drawer, laptop, two_door"),
    out: Path = typer.Option(Path("out/demo"), "--out", "-o", help="output folder"),
    views: int = typer.Option(40, help="views per state of the rendered capture"),
    size: int = typer.Option(160, help="image size (pixels) of the rendered capture"),
    steps: Optional[int] = typer.Option(None, help="override the quick preset's steps"),
    seed: int = typer.Option(0, help="random seed"),
) -> None:
    """Render a built-in object in two states, then run the whole pipeline on it (quick preset)."""
    from structuregs.capture.builtins import list_builtins
    from structuregs.capture.render import RenderConfig, render_capture
    from structuregs.io_utils import ensure_output_dir
    from structuregs.pipeline import STAGES, check_stage_dependencies, run_pipeline

    if obj not in list_builtins():
        raise StructureGSError(f"unknown built-in object {obj!r}; choose one of {list_builtins()}")
    check_stage_dependencies(STAGES)  # before the render and the fit, not after them
    out = ensure_output_dir(Path(out), kind="pipeline run")
    capture_dir = out / "capture"
    render_capture(f"builtin:{obj}", capture_dir,
                   RenderConfig(views=views, width=size, height=size, seed=seed), overwrite=True)
    cfg = _config(preset="quick", steps=steps, seed=seed, holdout_every=8)
    summary = run_pipeline(capture_dir, out, cfg, name=obj)
    _print_summary(summary)
    if summary.get("check") == "fail":
        raise typer.Exit(1)


def export(
    fit_dir: Path = typer.Argument(..., help="fit folder written by `structuregs fit`"),
    out: Path = typer.Option(..., "--out", "-o", help="asset folder to write"),
    capture: Optional[Path] = typer.Option(None, help="capture the fit came from (default: the "
                                                       "path recorded in the fit)"),
    name: str = typer.Option("object", help="asset name written into URDF/MJCF"),
    pivot_at: str = typer.Option("box", help="joint origin: box or min_norm"),
    limit_pad_fraction: float = typer.Option(0.0, help="widen joint ranges by this fraction"),
    density: float = typer.Option(500.0, help="kg/m^3"),
    max_hulls: Optional[int] = typer.Option(
        None, help="most convex hulls per link, CoACD (default: the preset's)"),
    preset: str = typer.Option("quick", help="mesh and CoACD settings: quick (CPU) or paper"),
    mesh_image_size: Optional[int] = typer.Option(
        None, help="longest side of the depth renders for TSDF fusion (default: the preset's)"),
    face_budget: Optional[int] = typer.Option(
        None, help="triangles per visual mesh (default: the preset's)"),
    device: str = typer.Option("auto", help="auto, cpu or cuda (depth renders)"),
) -> None:
    """Fit folder -> joints, TSDF part meshes, CoACD hulls, inertia -> URDF + MJCF."""
    from structuregs.capture.io import read_capture
    from structuregs.model.io import load_fit
    from structuregs.pipeline import articulate_stage, export_stage, mesh_stage
    import tempfile

    from structuregs.io_utils import check_replaceable, check_separate

    check_replaceable(out, overwrite=True)  # before the meshes and CoACD: a writable folder of ours
    fit = load_fit(fit_dir)
    cap_path = capture or fit.capture_path
    if cap_path is None:
        raise StructureGSError(f"{fit_dir}: the fit does not record its capture; pass --capture")
    if capture is None and not Path(cap_path).exists():
        raise StructureGSError(
            f"{fit_dir}: the capture recorded in the fit ({cap_path}) is not found from "
            f"{Path.cwd()}; pass --capture CAPTURE_DIR")
    cap = read_capture(cap_path)
    cfg = _config(pivot_at=pivot_at, limit_pad_fraction=limit_pad_fraction, density=density,
                  max_hulls=max_hulls, preset=preset, mesh_image_size=mesh_image_size,
                  face_budget=face_budget, device=device)
    check_separate(out, [fit_dir, cap_path], what="asset folder")
    with tempfile.TemporaryDirectory(prefix="structuregs-export-") as work:
        work = Path(work)
        joints = articulate_stage(fit, work / "articulate", cfg)
        meshes = mesh_stage(fit, cap, work / "mesh", cfg)
        export_stage(fit, joints, meshes, Path(out), cfg, name,
                     extra_files={"joints.json": {"joints": [j.to_dict() for j in joints]}},
                     inputs=[fit_dir, cap_path])
    typer.echo(f"wrote {Path(out).resolve()} ({len(joints)} joints)")
    for j in joints:
        typer.echo(f"  {j.name}: {j.type} axis={[round(float(a), 4) for a in j.axis]} "
                   f"range=[{j.lower:.4g}, {j.upper:.4g}]")


def view(
    asset: Path = typer.Argument(..., help="asset folder (model.xml) or an MJCF/URDF file"),
) -> None:
    """Open an asset in MuJoCo's interactive viewer (joint sliders in the right panel)."""
    from structuregs.asset_folder import VIEW_MODEL_NAMES, find_model_file

    path = Path(asset)
    if path.is_dir():
        path = find_model_file(path, VIEW_MODEL_NAMES)
    if not path.is_file():
        raise StructureGSError(f"{path} not found")
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise StructureGSError(
            "no display found (DISPLAY/WAYLAND_DISPLAY unset): the interactive viewer needs a "
            f"desktop session. Open {path} on a machine with a screen, or look at report.html, "
            "which shows the asset rendered offscreen at its joint limits.")
    import mujoco
    import mujoco.viewer

    model = mujoco.MjModel.from_xml_path(str(path))
    mujoco.viewer.launch(model)


from structuregs.eval.cli import eval_cmd  # noqa: E402  (light: typer only)

COMMANDS = {"export": export, "run": run, "demo": demo, "eval": eval_cmd, "view": view}
