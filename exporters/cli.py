"""`structuregs convert`: a third-party URDF/MJCF asset -> our asset layout.

`structuregs export` lives in `structuregs/pipeline/cli.py`.
"""

from __future__ import annotations

from pathlib import Path

import typer

from structuregs.errors import StructureGSError
from structuregs.settings.stage import CONFIG_OPTION, SET_OPTION, out_option, setting_option


def _parse_masses(items: list[str]) -> tuple[tuple[str, float], ...]:
    out = []
    for item in items:
        name, sep, value = item.rpartition("=")
        try:
            kg = float(value)
        except ValueError:
            kg = float("nan")
        if not sep or not name or not kg > 0:
            raise StructureGSError(f"--mass expects LINK=KG with KG > 0, got {item!r}")
        out.append((name, kg))
    return tuple(out)


def convert(
    asset: str = typer.Argument(..., help="input URDF (.urdf) or MJCF (.xml)"),
    out: str = out_option("output asset folder"),
    config: list[Path] = CONFIG_OPTION,
    sets: list[str] = SET_OPTION,
    density: float | None = setting_option(
        "export.density: kg/m^3 for links without --mass (default 500)"
    ),
    mass: list[str] = typer.Option(
        [], "--mass", help="target mass of a link, LINK=KG (repeatable)"
    ),
    preset: str | None = setting_option(
        "CoACD preset the collision section starts from: quick, default or fine (default: "
        "the input's saved settings, else default)"
    ),
    max_hulls: int | None = setting_option(
        "collision.max_convex_hull: most convex hulls per link", "--max-hulls"
    ),
    max_hull_vertices: int | None = setting_option(
        "collision.max_ch_vertex: most vertices per hull"
    ),
    threshold: float | None = setting_option("collision.threshold: CoACD concavity threshold"),
    timeout: float | None = setting_option(
        "collision.timeout_s: CoACD seconds per link before falling back"
    ),
    workers: int | None = setting_option(
        "collision.workers: links decomposed in parallel (default: the cores given)"
    ),
    clearance: float | None = setting_option(
        "collision.clearance: m carved between parent hulls and moving parts over their "
        "range; <0: off (default 0.002)"
    ),
    seed: int | None = setting_option("collision.seed: CoACD seed (default 0)"),
    no_cache: bool = typer.Option(False, "--no-cache", help="ignore the CoACD cache"),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing output folder"),
    usd: bool = typer.Option(
        False,
        "--usd",
        help="also write OUT/usd/<name>.usdc (needs urdf-usd-converter: the usd extra)",
    ),
) -> None:
    """Re-export a third-party URDF/MJCF with convex-decomposed collisions and computed inertia.

    Settings (the collision section, export.density and export.scale_bounds): the input's
    folder's config.toml (or its run folder's) when there is one, else the quick preset with
    the CoACD preset --preset; then --config files; then the flags and --set (later wins). The
    settings used are written to OUT/config.toml."""
    import dataclasses

    from exporters.collision import PRESETS
    from exporters.convert import ConvertConfig
    from exporters.convert import convert as run_convert
    from structuregs.settings.stage import section_flags, stage_config, write_stage_settings

    if preset is not None and preset not in PRESETS:
        raise StructureGSError(f"unknown --preset {preset!r}; choose from {sorted(PRESETS)}")
    start = stage_config([asset], None, [], [])  # a run's asset keeps its CoACD settings
    base = start.config
    if start.source is None or preset is not None:
        base = dataclasses.replace(base, collision=PRESETS[preset or "default"])
    flags = {"density": density} | section_flags(
        "collision", max_convex_hull=max_hulls, max_ch_vertex=max_hull_vertices,
        threshold=threshold, timeout_s=timeout, workers=workers, clearance=clearance, seed=seed,
        use_cache=False if no_cache else None,
    )  # fmt: skip
    settings = stage_config([asset], None, config, sets, flags=flags, base=base)
    settings = dataclasses.replace(settings, source=start.source)
    typer.echo(settings.describe())
    cfg_tree = settings.config
    collision = cfg_tree.collision
    cfg = ConvertConfig(
        density=cfg_tree.export.density,
        masses=_parse_masses(mass),
        collision=collision,
        scale_bounds=cfg_tree.export.scale_bounds,
        hold=cfg_tree.export.hold(),
        urdf_materials=cfg_tree.export.urdf_materials,
    )
    if usd:
        from exporters.usd import require_converter

        require_converter()  # before minutes of CoACD
    at_a_time = collision.workers or "all cores"
    typer.echo(f"converting {asset}: reading meshes, then CoACD per link ({at_a_time} at a time)")
    asset_obj, result, report = run_convert(asset, out, cfg, overwrite=overwrite)
    write_stage_settings(result.out_dir, cfg_tree)
    if usd:
        from exporters.usd import write_usd

        typer.echo(f"wrote {write_usd(result.out_dir)} (OpenUSD, urdf-usd-converter)")
    typer.echo(f"wrote {result.out_dir} (model.urdf, model.xml, scene.xml, meshes/, config.toml)")
    for link, (before, after) in asset_obj.metadata.get("simplified", {}).items():
        typer.echo(
            f"  {link}: {before:,} faces simplified to {after:,} for collisions and mass "
            "(the visual mesh is unchanged)"
        )
    typer.echo(report.summary())
    carved = asset_obj.metadata.get("clearance")
    if carved is not None and carved.carved:
        typer.echo(
            "clearance: "
            + ", ".join(f"{k} {a} -> {b} hulls" for k, (a, b) in carved.carved.items())
        )
    for link in asset_obj.links:
        if link.mass > 0:
            typer.echo(f"  {link.name}: mass {link.mass:.4g} kg")
    if result.renamed:
        typer.echo(f"renamed: {result.renamed}")
    typer.echo(
        f"contact excludes: {len(result.excluded_pairs)} pairs "
        f"({len(result.touching_pairs)} touching at rest)"
    )
