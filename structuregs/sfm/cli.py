"""`structuregs sfm`: phone photos of two states -> a capture folder."""

from __future__ import annotations

from pathlib import Path

import typer

from structuregs.settings.stage import CONFIG_OPTION, SET_OPTION, out_option, setting_option


def sfm_cmd(
    photos: Path = typer.Argument(
        ...,
        help="folder with start/ and end/ photos (JPEG/PNG); "
        "optional masks/start/NAME.png, masks/end/NAME.png",
    ),
    out: Path = out_option("capture folder to write"),
    config: list[Path] = CONFIG_OPTION,
    sets: list[str] = SET_OPTION,
    marker: str | None = setting_option(
        "sfm.marker: ArUco marker in the photos, DICT:MARKER_ID:SIZE_M "
        "(e.g. DICT_4X4_50:0:0.15): metric scale and world frame"
    ),
    object_height: float | None = setting_option(
        "sfm.object_height: without a marker, the object's height in meters"
    ),
    max_image_size: int | None = setting_option(
        "sfm.max_image_size: long side of the working photos (pixels, default 1600)"
    ),
    max_features: int | None = setting_option(
        "sfm.max_features: SIFT features per photo (default 4096)"
    ),
    exhaustive_max_images: int | None = setting_option(
        "sfm.exhaustive_max_images: exhaustive matching up to this many photos (default "
        "80); beyond, sequential + cross-state"
    ),
    depth: bool | None = setting_option(
        "sfm.depth: depth maps of the object by plane-sweep stereo (for the "
        "initialization; default on)",
        "--depth/--no-depth",
    ),
    threads: int | None = setting_option(
        "sfm.num_threads: threads for feature extraction and matching (2; mapping runs on one, so that a seed gives the same model each run)"
    ),
    seed: int | None = setting_option("random seed (default 0)"),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace OUT if it exists"),
    quiet: bool = typer.Option(False, "--quiet", help="no progress bars"),
) -> None:
    """Photos -> capture: poses (pycolmap), masks, metric scale and z-up frame, SfM points.

    Settings (the sfm section and the seed): the quick preset's; then --config files; then the
    flags and --set (later wins). The settings used are written to OUT/config.toml, where the
    stages run on the capture start from."""
    from structuregs.settings.stage import section_flags, stage_config, write_stage_settings
    from structuregs.sfm import run_sfm

    flags = {"seed": seed, "progress": False if quiet else None} | section_flags(
        "sfm", marker=marker, object_height=object_height, max_image_size=max_image_size,
        max_features=max_features, exhaustive_max_images=exhaustive_max_images, depth=depth,
        num_threads=threads,
    )  # fmt: skip
    settings = stage_config([photos], None, config, sets, flags=flags)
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
