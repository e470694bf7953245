"""`structuregs run`, `demo`, `eval` and `view`."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import typer

from structuregs.errors import StructureGSError
from structuregs.run_layout import EXPORT_SETTINGS_FILE, JOINTS_FILE, RunLayout
from structuregs.safety import locks_output
from structuregs.settings.stage import CONFIG_OPTION, SET_OPTION, out_option, setting_option

# options `run` and `export` share (shortcuts for keys of the settings tree)
NAME_OPTION = setting_option("export.name: asset name in URDF/MJCF (default: object)")
MESH_IMAGE_SIZE_OPTION = setting_option(
    "mesh.max_image_size: longest side of the depth renders for TSDF fusion"
)
FACE_BUDGET_OPTION = setting_option("mesh.face_budget: triangles per visual mesh")
MAX_HULLS_OPTION = setting_option("collision.max_convex_hull: most convex hulls per link (CoACD)")


def _resolve(
    preset: str | None,
    config: list[Path],
    sets: list[str],
    base=None,
    defaults: dict | None = None,
    rescale_steps: bool = True,
    **flags,
):
    from structuregs.settings.resolve import resolve_config

    return resolve_config(
        preset,
        files=config,
        sets=sets,
        flags=flags,
        base=base,
        defaults=defaults,
        rescale_steps=rescale_steps,
    )


def _print_summary(summary: dict) -> None:
    status = summary.get("check")
    typer.echo("")
    if summary.get("stopped_after"):
        typer.echo(f"stopped after {summary['stopped_after']}; finish with: {summary['finish']}")
    for label, key in (("URDF:  ", "urdf"), ("MJCF:  ", "mjcf"), ("report:", "report")):
        if summary.get(key):
            typer.echo(f"{label} {summary[key]}")
    if status is not None:
        color = typer.colors.GREEN if status == "pass" else typer.colors.RED
        typer.secho(f"sim check: {status}", fg=color)
    times = ", ".join(f"{k} {v:.1f}s" for k, v in summary["timings"].items())
    typer.echo(f"timings: {times}")
    for j in summary.get("joints", []):
        conf = j.get("confidence")
        ref = j.get("refinement") or {}
        refined = (
            ", refined against depth"
            if ref.get("used")
            else (f", not refined: {ref['reason']}" if ref.get("reason") else "")
        )
        if conf is None:
            typer.echo(f"joint {j['name']}: {j['type']}{refined}")
        elif conf["doubtful"]:
            typer.secho(
                f"warning: joint {j['name']}: {j['type']}, confidence {conf['score']:.2f}, "
                f"DOUBTFUL: {'; '.join(conf['reasons'])}{refined}",
                fg=typer.colors.YELLOW,
            )
        else:
            typer.echo(f"joint {j['name']}: {j['type']}, confidence {conf['score']:.2f}{refined}")


DOUBT_EXIT_CODE = 3
"""Exit status of ``run --fail-on-doubt`` when a joint is doubtful (1: a sim check failed)."""


def _doubtful(summary: dict) -> list[str]:
    return [
        j["name"] for j in summary.get("joints", []) if (j.get("confidence") or {}).get("doubtful")
    ]


def run(
    capture: Path = typer.Argument(
        ...,
        help="capture folder (ours, PARIS, NeRF-synthetic, COLMAP) "
        "or a folder of photos with start/ and end/ (posed by SfM first)",
    ),
    out: Path = out_option("output folder (one subfolder per stage)"),
    config: list[Path] = CONFIG_OPTION,
    sets: list[str] = SET_OPTION,
    preset: str | None = setting_option(
        "preset: quick (CPU, default), fine (CPU, about an hour) or paper (GPU)"
    ),
    steps: int | None = setting_option(
        "train.steps: training steps (the schedule scales with them)"
    ),
    num_parts: int | None = setting_option("total parts including the base"),
    seed: int | None = setting_option("random seed (default 0)"),
    device: str | None = setting_option("auto (default), cpu or cuda"),
    from_stage: str = typer.Option(
        "fit",
        "--from",
        help="first stage to run: fit, articulate, mesh, export, "
        "check, eval, report (earlier stages are read from OUT, "
        "settings from OUT/config.toml)",
    ),
    to_stage: str = typer.Option(
        "report",
        "--to",
        help="last stage to run (e.g. articulate on a GPU machine without the mesh "
        "libraries; finish elsewhere with --from mesh)",
    ),
    resume: bool = typer.Option(False, help="resume training from OUT/fit.partial"),
    holdout_every: int | None = setting_option(
        "hold out every k-th view for PSNR/SSIM (default 0: none)"
    ),
    name: str | None = NAME_OPTION,
    check_duration: float | None = setting_option(
        "check.duration: seconds of the MuJoCo stability check (default 2)"
    ),
    mesh_image_size: int | None = MESH_IMAGE_SIZE_OPTION,
    face_budget: int | None = FACE_BUDGET_OPTION,
    max_hulls: int | None = MAX_HULLS_OPTION,
    marker: str | None = setting_option(
        "sfm.marker: ArUco marker DICT:MARKER_ID:SIZE_M in the photos (scale, world frame)"
    ),
    object_height: float | None = setting_option(
        "sfm.object_height: photos without a marker, the object's height in meters"
    ),
    fail_on_doubt: bool = typer.Option(
        False,
        help=f"exit with status {DOUBT_EXIT_CODE} when a joint is doubtful (its motion is "
        "tiny, both joint types fit, it sank into the base or was barely seen); "
        "without it a warning is printed",
    ),
) -> None:
    """Photos -> checked asset: (sfm,) fit, articulate, mesh, export, check, eval, report.

    Settings come from the preset, then --config files, then the flags and --set (later
    wins); a rerun (--from, --resume) starts from OUT/config.toml instead of the preset."""
    from structuregs.pipeline.run import run_pipeline
    from structuregs.settings.files import read_run_config

    saved = RunLayout(Path(out)).settings
    base = read_run_config(saved) if (from_stage != "fit" or resume) and saved.is_file() else None
    cfg = _resolve(
        preset,
        config,
        sets,
        base=base,
        rescale_steps=not resume,
        steps=steps,
        num_parts=num_parts,
        seed=seed,
        device=device,
        holdout_every=holdout_every,
        name=name,
        check_duration=check_duration,
        mesh_image_size=mesh_image_size,
        face_budget=face_budget,
        max_hulls=max_hulls,
        marker=marker,
        object_height=object_height,
    )
    summary = run_pipeline(
        capture,
        out,
        cfg,
        from_stage=from_stage,
        resume=resume,
        changed_upstream="error",
        to_stage=to_stage,
    )
    _print_summary(summary)
    if summary.get("check") == "fail":
        raise typer.Exit(1)
    if fail_on_doubt and _doubtful(summary):
        typer.secho(
            f"doubtful joints {_doubtful(summary)} (--fail-on-doubt)", fg=typer.colors.RED, err=True
        )
        raise typer.Exit(DOUBT_EXIT_CODE)


def demo(
    obj: str = typer.Option("drawer", "--object", help="built-in object: drawer, laptop, two_door"),
    out: Path = typer.Option(Path("out/demo"), "--out", "-o", help="output folder"),
    views: int = typer.Option(40, help="views per state of the rendered capture"),
    size: int = typer.Option(160, help="image size (pixels) of the rendered capture"),
    config: list[Path] = CONFIG_OPTION,
    sets: list[str] = SET_OPTION,
    steps: int | None = setting_option("train.steps: override the quick preset's steps"),
    seed: int | None = setting_option("random seed of the render and the run (default 0)"),
) -> None:
    """Render a built-in object in two states, then run the whole pipeline on it (quick preset,
    every 8th view held out; --config and --set change any setting)."""
    from structuregs.capture.builtins import list_builtins
    from structuregs.capture.render import RenderConfig, render_capture
    from structuregs.io_utils import ensure_output_dir
    from structuregs.pipeline.dependencies import check_stage_dependencies
    from structuregs.pipeline.run import STAGES, run_pipeline

    if obj not in list_builtins():
        raise StructureGSError(f"unknown built-in object {obj!r}; choose one of {list_builtins()}")
    cfg = _resolve(
        "quick", config, sets, defaults={"holdout_every": 8, "name": obj}, steps=steps, seed=seed
    )  # before the render: a bad setting fails at once
    check_stage_dependencies(STAGES)  # before the render and the fit, not after them
    out = ensure_output_dir(Path(out), kind="pipeline run")
    capture_dir = RunLayout(out).capture_dir
    render_capture(
        f"builtin:{obj}",
        capture_dir,
        RenderConfig(views=views, width=size, height=size, seed=cfg.seed),
        overwrite=True,
    )
    summary = run_pipeline(capture_dir, out, cfg)
    _print_summary(summary)
    if summary.get("check") == "fail":
        raise typer.Exit(1)


# one writer at a time, from the start: a second command into the folder stops before any work
@locks_output("out")
def export(
    fit_dir: Path = typer.Argument(..., help="fit folder written by `structuregs fit`"),
    out: Path = out_option("asset folder to write"),
    capture: Path | None = typer.Option(
        None, help="capture the fit came from (default: the path recorded in the fit)"
    ),
    config: list[Path] = CONFIG_OPTION,
    sets: list[str] = SET_OPTION,
    name: str | None = NAME_OPTION,
    pivot_at: str | None = setting_option("joints.pivot_at: box (default) or min_norm"),
    limit_pad_fraction: float | None = setting_option(
        "joints.pad_fraction: widen joint ranges by this fraction (default 0)"
    ),
    density: float | None = setting_option("export.density: kg/m^3 (default 500)"),
    max_hulls: int | None = MAX_HULLS_OPTION,
    preset: str | None = setting_option("mesh and CoACD settings: quick (default) or paper"),
    mesh_image_size: int | None = MESH_IMAGE_SIZE_OPTION,
    face_budget: int | None = FACE_BUDGET_OPTION,
    device: str | None = setting_option("auto (default), cpu or cuda (depth renders)"),
    overwrite: bool = typer.Option(
        False, "--overwrite", help="replace OUT (an asset) if it exists"
    ),
    ros_package: str | None = typer.Option(
        None,
        "--ros-package",
        metavar="NAME",
        help="also lay the asset folder out as the ROS package NAME (package.xml, "
        "urdf/NAME.urdf with package://NAME/meshes/...); the folder must be named NAME",
    ),
    usd: bool = typer.Option(
        False,
        "--usd",
        help="also write OUT/usd/<name>.usdc (needs urdf-usd-converter: the usd extra)",
    ),
) -> None:
    """Fit folder -> joints, TSDF part meshes, CoACD hulls, inertia -> URDF + MJCF."""
    if usd:
        from exporters.usd import require_converter

        require_converter()  # before the meshes and CoACD
    import tempfile

    from structuregs.capture.io import read_capture
    from structuregs.io_utils import check_replaceable, check_separate
    from structuregs.model.io import load_fit
    from structuregs.pipeline.stages import articulate_stage, export_stage, mesh_stage
    from structuregs.safety import CAPTURE_CAMERA_FILES, check_same_input

    cfg = _resolve(
        preset,
        config,
        sets,
        pivot_at=pivot_at,
        limit_pad_fraction=limit_pad_fraction,
        density=density,
        max_hulls=max_hulls,
        mesh_image_size=mesh_image_size,
        face_budget=face_budget,
        device=device,
        name=name,
    )
    name = cfg.export.name
    check_replaceable(out, overwrite, kind="asset")  # before the meshes and CoACD: ours, an asset
    if ros_package is not None:
        from exporters.ros_package import check_ros_package_name

        check_ros_package_name(ros_package, out)
    fit = load_fit(fit_dir)
    cap_path = capture or fit.capture_path
    if cap_path is None:
        raise StructureGSError(f"{fit_dir}: the fit does not record its capture; pass --capture")
    if capture is None and not Path(cap_path).exists():
        raise StructureGSError(
            f"{fit_dir}: the capture recorded in the fit ({cap_path}) is not found from "
            f"{Path.cwd()}; pass --capture CAPTURE_DIR"
        )
    if capture is not None:  # another object's capture would give another object's meshes
        check_same_input(capture, fit.capture_path, CAPTURE_CAMERA_FILES, "--capture")
    cap = read_capture(cap_path)
    check_separate(out, [fit_dir, cap_path], what="asset folder")
    with tempfile.TemporaryDirectory(prefix="structuregs-export-") as work_name:
        work = Path(work_name)
        joints = articulate_stage(
            fit, RunLayout(work).articulate_dir, cfg, capture=cap, fit_dir=Path(fit_dir)
        )
        meshes = mesh_stage(fit, cap, RunLayout(work).mesh_dir, cfg)
        export_stage(
            fit,
            joints,
            meshes,
            Path(out),
            cfg,
            name,
            extra_files={
                JOINTS_FILE: {"joints": [j.to_dict() for j in joints]},
                EXPORT_SETTINGS_FILE: cfg.to_dict(),
            },
            inputs=[fit_dir, cap_path],
            overwrite=overwrite,
        )
    typer.echo(f"wrote {Path(out).resolve()} ({len(joints)} joints)")
    if ros_package is not None:
        from exporters.ros_package import write_ros_package

        urdf = write_ros_package(out, ros_package)
        typer.echo(f"ROS package {ros_package}: package.xml, {urdf.relative_to(Path(out))}")
    if usd:
        from exporters.usd import write_usd

        typer.echo(f"wrote {write_usd(out)} (OpenUSD, urdf-usd-converter)")
    for j in joints:
        typer.echo(
            f"  {j.name}: {j.type} axis={[round(float(a), 4) for a in j.axis]} "
            f"range=[{j.lower:.4g}, {j.upper:.4g}]"
        )


def view(
    asset: Path = typer.Argument(
        ..., help="run folder, asset folder (model.urdf, model.xml) or a URDF/MJCF file"
    ),
    web: bool = typer.Option(
        False, "--web", help="serve the web viewer even where a display is found"
    ),
    host: str = typer.Option(
        "127.0.0.1",
        help="web viewer address (0.0.0.0 serves every network interface; the default, this "
        "machine only, is reached from elsewhere through an SSH tunnel: ssh -L PORT:localhost:PORT)",
    ),
    port: int = typer.Option(
        8080, help="web viewer port (the next free one if taken; 0: any free one)"
    ),
) -> None:
    """Look at an asset: MuJoCo's window where there is a display, else (or with --web) a web
    page with a slider per joint, the fitted Gaussians of each part, the joint axes, the
    capture's cameras and the collision hulls on a toggle."""
    path = Path(asset)
    if not path.exists():
        raise StructureGSError(f"{path} not found: give a run folder, an asset folder or a file")
    if web or not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        _serve_web(path, host, port)
        return
    from structuregs.asset_folder import VIEW_MODEL_NAMES, find_model_file
    from structuregs.run_layout import ASSET_DIR

    if path.is_dir() and (path / ASSET_DIR).is_dir():
        path = path / ASSET_DIR
    if path.is_dir():
        path = find_model_file(path, VIEW_MODEL_NAMES)
    import mujoco
    import mujoco.viewer

    model = mujoco.MjModel.from_xml_path(str(path))
    mujoco.viewer.launch(model)


def _serve_web(path: Path, host: str, port: int) -> None:
    import time

    from structuregs.viewer.scene import load_scene
    from structuregs.viewer.server import WebViewer

    if not 0 <= port < 65536:
        raise StructureGSError(f"--port {port}: choose a TCP port in 0..65535 (0: any free one)")
    scene = load_scene(path)
    app = WebViewer(scene, host=host, port=port)
    shown = [f"{len(scene.joints)} joints"]
    if scene.gaussians:
        shown.append(f"Gaussians of {len(scene.gaussians)} links from {scene.fit_dir}")
    if scene.cameras:
        shown.append(f"{len(scene.cameras)} cameras from {scene.capture_dir}")
    typer.echo(f"{scene.urdf}: {', '.join(shown)}")
    typer.echo(f"web viewer at {app.url} (Ctrl-C stops it)")
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()


config_app = typer.Typer(
    help="The settings tree: print it resolved (a start for a --config file) or list its keys.",
    no_args_is_help=True,
)


@config_app.command("show")
def config_show(
    preset: str | None = setting_option("preset to start from: quick (default) or paper"),
    config: list[Path] = CONFIG_OPTION,
    sets: list[str] = SET_OPTION,
    run_dir: Path | None = typer.Option(
        None, "--run", help="start from a run folder's config.toml (what `run --from` reuses)"
    ),
    fmt: str = typer.Option("toml", "--format", help="toml or json"),
) -> None:
    """Print every setting, resolved as `run` would (preset < --config < --set)."""
    import json

    from structuregs.settings.files import read_run_config, to_toml
    from structuregs.settings.tree import ConfigError

    if fmt not in ("toml", "json"):
        raise ConfigError(f"--format {fmt!r}: choose toml or json")
    base = None
    if run_dir is not None:
        saved = RunLayout(Path(run_dir)).settings
        if not saved.is_file():
            raise ConfigError(
                f"--run {run_dir}: no {saved.name} inside (not a run folder, or "
                "written before settings were saved)"
            )
        base = read_run_config(saved)
    cfg = _resolve(preset, config, sets, base=base)
    typer.echo(
        json.dumps(cfg.to_dict(), indent=2) if fmt == "json" else to_toml(cfg), nl=fmt == "json"
    )


@config_app.command("keys")
def config_keys(
    section: str | None = typer.Argument(
        None, help="only the keys under this section, e.g. train.lr or mesh"
    ),
    preset: str | None = typer.Option(None, help="preset whose values are shown"),
) -> None:
    """List every key of the tree with its type and the preset's value."""
    from structuregs.settings.keys import describe_keys
    from structuregs.settings.tree import SHORTCUTS, ConfigError

    rows = [
        r
        for r in describe_keys(_resolve(preset, [], []))
        if section is None or r[0] == section or r[0].startswith(section + ".")
    ]
    if not rows:
        raise ConfigError(
            f"no setting under {section!r}; sections: preset-wide keys, sfm, init, "
            "train, joints, mesh, collision, export, check"
        )
    flags = {v: k for k, v in SHORTCUTS.items()}
    width = max(len(r[0]) for r in rows)
    for key, kind, value in rows:
        flag = f"  (--{flags[key].replace('_', '-')})" if key in flags else ""
        typer.echo(f"{key:<{width}}  {kind:<24} {value!r}{flag}")


from structuregs.eval.cli import eval_cmd  # noqa: E402 - the commands above are defined first

COMMANDS: dict[str, Callable[..., Any]] = {
    "export": export,
    "run": run,
    "demo": demo,
    "eval": eval_cmd,
    "view": view,
}
