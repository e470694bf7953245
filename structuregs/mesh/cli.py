"""``structuregs mesh FIT_DIR --capture CAPTURE --out OUT/mesh``: one mesh per part."""

from __future__ import annotations

from pathlib import Path

import typer


def mesh_cmd(
    fit_dir: Path = typer.Argument(
        ..., help="Fit folder (parts.json, gaussians/) from `structuregs fit`."
    ),
    capture: Path = typer.Option(
        ..., "--capture", help="The capture the fit was trained on (its cameras)."
    ),
    out: Path = typer.Option(
        ..., "--out", help="Stage folder (meshes.json + a mesh per part), written atomically."
    ),
    preset: str = typer.Option(
        "paper", help="Base settings: 'paper' (fine) or 'quick' (CPU demo)."
    ),
    voxel_fraction: float | None = typer.Option(
        None, help="Voxel edge / the part box's longest edge."
    ),
    face_budget: int | None = typer.Option(
        None, help="Target triangles per part mesh (0 = keep all)."
    ),
    alpha_threshold: float | None = typer.Option(
        None, help="Rendered alpha below this is background."
    ),
    max_views: int | None = typer.Option(
        None, help="At most this many cameras per state (0 = all)."
    ),
    max_image_size: int | None = typer.Option(
        None, help="Render at most this many pixels on the longest side."
    ),
    use_state1: bool = typer.Option(
        True, "--state1/--no-state1", help="Also fuse end-state cameras mapped through T1."
    ),
    device: str = typer.Option(
        "cpu", help="Torch device for rendering ('cuda' uses gsplat when available)."
    ),
    fmt: str = typer.Option("ply", "--format", help="Mesh file format: ply or obj."),
) -> None:
    """TSDF-fuse each part's rendered depth into a watertight, decimated, colored mesh."""
    from dataclasses import replace

    from structuregs.capture.io import read_capture
    from structuregs.io_utils import atomic_output_dir, check_replaceable, check_separate
    from structuregs.mesh.io import write_part_meshes
    from structuregs.mesh.tsdf import extract_part_meshes, mesh_preset
    from structuregs.model.io import load_fit

    given = {
        "voxel_fraction": voxel_fraction, "face_budget": face_budget, "alpha_threshold": alpha_threshold,
        "max_views_per_state": max_views, "max_image_size": max_image_size,
    }  # fmt: skip
    try:
        base = mesh_preset(preset)
    except ValueError as e:
        raise typer.BadParameter(str(e)) from e
    cfg = replace(
        base,
        use_state1=use_state1,
        device=device,
        **{k: v for k, v in given.items() if v is not None},
    )
    check_separate(out, [fit_dir, capture], what="mesh folder")  # before minutes of TSDF work
    check_replaceable(out, overwrite=True)
    cap = read_capture(capture)
    fit = load_fit(fit_dir)
    cams0 = [v.camera for v in cap.start.views]
    cams1 = [v.camera for v in cap.end.views]
    meshes = extract_part_meshes(fit, cams0, cams1, cfg)
    with atomic_output_dir(out, kind="mesh", inputs=[fit_dir, capture]) as tmp:
        write_part_meshes(meshes, tmp, fmt=fmt, config=cfg.to_dict())
    for name, m in meshes.items():
        st = m.metadata.get("structuregs", {})
        typer.echo(
            f"{name}: {len(m.faces)} faces, watertight {m.is_watertight}, voxel {st.get('voxel_size', 0):.4f} m"
        )
    typer.echo(f"meshes: {out}")
