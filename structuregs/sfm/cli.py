"""`structuregs sfm`: phone photos of two states -> a capture folder."""

from __future__ import annotations

from pathlib import Path

import typer

from structuregs.stage_config import CONFIG_OPTION, SET_OPTION


def sfm_cmd(
    photos: Path = typer.Argument(
        ...,
        help="folder with start/ and end/ photos (JPEG/PNG); "
        "optional masks/start/NAME.png, masks/end/NAME.png",
    ),
    out: Path = typer.Option(..., "--out", "-o", help="capture folder to write"),
    config: list[Path] = CONFIG_OPTION,
    sets: list[str] = SET_OPTION,
    marker: str | None = typer.Option(
        None,
        help="sfm.marker: ArUco marker in the photos, DICT:ID:SIZE_M "
        "(e.g. DICT_4X4_50:0:0.15): metric scale and world frame",
    ),
    object_height: float | None = typer.Option(
        None, help="sfm.object_height: without a marker, the object's height in meters"
    ),
    max_image_size: int | None = typer.Option(
        None, help="sfm.max_image_size: long side of the working photos (pixels, default 1600)"
    ),
    max_features: int | None = typer.Option(
        None, help="sfm.max_features: SIFT features per photo (default 4096)"
    ),
    exhaustive_max_images: int | None = typer.Option(
        None,
        help="sfm.exhaustive_max_images: exhaustive matching up to this many photos (default "
        "80); beyond, sequential + cross-state",
    ),
    depth: bool | None = typer.Option(
        None,
        "--depth/--no-depth",
        help="sfm.depth: depth maps of the object by plane-sweep stereo (for the "
        "initialization; default on)",
    ),
    threads: int | None = typer.Option(
        None, help="sfm.num_threads: threads for feature extraction, matching and mapping (2)"
    ),
    seed: int | None = typer.Option(None, help="random seed (default 0)"),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace OUT if it exists"),
    quiet: bool = typer.Option(False, "--quiet", help="no progress bars"),
) -> None:
    """Photos -> capture: poses (pycolmap), masks, metric scale and z-up frame, SfM points.

    Settings (the sfm section and the seed): the quick preset's; then --config files; then the
    flags and --set (later wins). The settings used are written to OUT/config.toml, where the
    stages run on the capture start from."""
    from structuregs.sfm import run_sfm
    from structuregs.stage_config import stage_config, write_stage_settings

    options = {
        "marker": marker, "object_height": object_height, "max_image_size": max_image_size,
        "max_features": max_features, "exhaustive_max_images": exhaustive_max_images,
        "depth": depth, "num_threads": threads,
    }  # fmt: skip
    settings = stage_config(
        [photos],
        None,
        config,
        sets,
        flags={
            "seed": seed,
            "progress": False if quiet else None,
            **{f"sfm.{k}": v for k, v in options.items()},
        },
    )
    cfg = settings.config.sfm
    res = run_sfm(photos, out, cfg, overwrite=overwrite)
    write_stage_settings(res.capture_dir, settings.config)
    r = res.report
    reg = ", ".join(f"{s} {a}/{b}" for s, (a, b) in r["registered"].items())
    typer.echo(
        f"registered {reg}; reprojection error {r['reprojection_error_px']['mean']:.2f} px; "
        f"frame: {r['frame']['source']}; masks: {r['masks']['method']}"
        + ("" if r["masks"]["reliable"] else " (UNRELIABLE: see sfm/masks.jpg)")
    )
