"""``structuregs mesh FIT_DIR --capture CAPTURE --out OUT/mesh``: one mesh per part."""

from __future__ import annotations

from pathlib import Path

import typer

from structuregs.safety import locks_output
from structuregs.settings.stage import CONFIG_OPTION, SET_OPTION, setting_option


# one writer at a time, from the start: a second command into the folder stops before any work
@locks_output("out")
def mesh_cmd(
    fit_dir: Path = typer.Argument(
        ..., help="Fit folder (parts.json, gaussians/) from `structuregs fit`."
    ),
    capture: Path = typer.Option(
        ..., "--capture", help="The capture the fit was trained on (its cameras)."
    ),
    out: Path = typer.Option(
        ...,
        "--out",
        help="Stage folder (meshes.json + a mesh per part + config.toml), written atomically.",
    ),
    config: list[Path] = CONFIG_OPTION,
    sets: list[str] = SET_OPTION,
    preset: str | None = setting_option(
        "Preset when FIT_DIR has no saved settings: 'paper' (fine, the default) or 'quick' "
        "(CPU demo); a folder with a config.toml keeps its own."
    ),
    voxel_fraction: float | None = setting_option(
        "mesh.voxel_fraction: voxel edge / the part box's longest edge."
    ),
    face_budget: int | None = setting_option(
        "mesh.face_budget: target triangles per part mesh (0 = keep all)."
    ),
    alpha_threshold: float | None = setting_option(
        "mesh.alpha_threshold: rendered alpha below this is background."
    ),
    max_views: int | None = setting_option(
        "mesh.max_views_per_state: at most this many cameras per state (0 = all)."
    ),
    max_image_size: int | None = setting_option(
        "mesh.max_image_size: render at most this many pixels on the longest side."
    ),
    use_state1: bool | None = setting_option(
        "mesh.use_state1: also fuse end-state cameras mapped through T1 (default on).",
        "--state1/--no-state1",
    ),
    device: str | None = setting_option(
        "Torch device for rendering: cpu (default without saved settings), cuda (gsplat) or auto."
    ),
    fmt: str = typer.Option("ply", "--format", help="Mesh file format: ply or obj."),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace OUT if it exists"),
) -> None:
    """TSDF-fuse each part's rendered depth into a watertight, decimated, colored mesh.

    Settings (the mesh section and the device): FIT_DIR's config.toml (or its run folder's)
    when there is one, else the preset; then --config files; then the flags and --set (later
    wins). The settings used are written to OUT/config.toml."""
    from structuregs.capture.io import read_capture
    from structuregs.io_utils import atomic_output_dir, check_replaceable, check_separate
    from structuregs.mesh.io import write_part_meshes
    from structuregs.mesh.tsdf import extract_part_meshes
    from structuregs.model.io import load_fit
    from structuregs.pipeline.stages import mesh_config
    from structuregs.settings.stage import section_flags, stage_config, write_stage_settings

    flags = {"device": device} | section_flags(
        "mesh", voxel_fraction=voxel_fraction, face_budget=face_budget,
        alpha_threshold=alpha_threshold, max_views_per_state=max_views,
        max_image_size=max_image_size, use_state1=use_state1,
    )  # fmt: skip
    defaults = {"preset": "paper", "device": "cpu"}
    settings = stage_config([fit_dir], preset, config, sets, flags=flags, defaults=defaults)
    cfg = mesh_config(settings.config)
    check_separate(out, [fit_dir, capture], what="mesh folder")  # before minutes of TSDF work
    check_replaceable(out, overwrite, kind="mesh")
    cap = read_capture(capture)
    fit = load_fit(fit_dir)
    typer.echo(settings.describe())
    cams0 = [v.camera for v in cap.start.views]
    cams1 = [v.camera for v in cap.end.views]
    meshes = extract_part_meshes(
        fit,
        cams0,
        cams1,
        cfg,
        depth_state0=[v.depth for v in cap.start.views],
        depth_state1=[v.depth for v in cap.end.views],
    )
    with atomic_output_dir(out, overwrite, kind="mesh", inputs=[fit_dir, capture]) as tmp:
        write_part_meshes(meshes, tmp, fmt=fmt, config=cfg.to_dict())
        write_stage_settings(tmp, settings.config)
    for name, m in meshes.items():
        st = m.metadata.get("structuregs", {})
        typer.echo(
            f"{name}: {len(m.faces)} faces, watertight {m.is_watertight}, voxel {st.get('voxel_size', 0):.4f} m"
        )
    typer.echo(f"meshes: {out}")
