"""`structuregs sfm`: phone photos of two states -> a capture folder."""

from __future__ import annotations

from pathlib import Path

import typer


def sfm_cmd(
    photos: Path = typer.Argument(
        ...,
        help="folder with start/ and end/ photos (JPEG/PNG); "
        "optional masks/start/NAME.png, masks/end/NAME.png",
    ),
    out: Path = typer.Option(..., "--out", "-o", help="capture folder to write"),
    marker: str | None = typer.Option(
        None,
        help="ArUco marker in the photos, DICT:ID:SIZE_M "
        "(e.g. DICT_4X4_50:0:0.15): metric scale and world frame",
    ),
    object_height: float | None = typer.Option(
        None, help="without a marker: the object's height in meters, for the scale"
    ),
    max_image_size: int = typer.Option(1600, help="long side of the working photos (pixels)"),
    max_features: int = typer.Option(4096, help="SIFT features per photo"),
    exhaustive_max_images: int = typer.Option(
        80, help="exhaustive matching up to this many photos; beyond, sequential + cross-state"
    ),
    depth: bool = typer.Option(
        True,
        "--depth/--no-depth",
        help="depth maps of the object by plane-sweep stereo (for the initialization)",
    ),
    threads: int = typer.Option(2, help="threads for feature extraction, matching and mapping"),
    seed: int = typer.Option(0, help="random seed"),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace OUT if it exists"),
    quiet: bool = typer.Option(False, "--quiet", help="no progress bars"),
) -> None:
    """Photos -> capture: poses (pycolmap), masks, metric scale and z-up frame, SfM points."""
    from structuregs.sfm import SfmConfig, run_sfm

    cfg = SfmConfig(
        marker=marker,
        object_height=object_height,
        max_image_size=max_image_size,
        max_features=max_features,
        exhaustive_max_images=exhaustive_max_images,
        num_threads=threads,
        seed=seed,
        progress=not quiet,
        depth=depth,
    )
    res = run_sfm(photos, out, cfg, overwrite=overwrite)
    r = res.report
    reg = ", ".join(f"{s} {a}/{b}" for s, (a, b) in r["registered"].items())
    typer.echo(
        f"registered {reg}; reprojection error {r['reprojection_error_px']['mean']:.2f} px; "
        f"frame: {r['frame']['source']}; masks: {r['masks']['method']}"
        + ("" if r["masks"]["reliable"] else " (UNRELIABLE: see sfm/masks.jpg)")
    )
