"""`structuregs convert`: a third-party URDF/MJCF asset -> our asset layout.

`structuregs export` lives in `structuregs/pipeline_cli.py`.
"""

from __future__ import annotations

import typer

from structuregs.errors import StructureGSError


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
    out: str = typer.Option(..., "--out", "-o", help="output asset folder"),
    density: float = typer.Option(500.0, help="kg/m^3 for links without --mass"),
    mass: list[str] = typer.Option(
        [], "--mass", help="target mass of a link, LINK=KG (repeatable)"
    ),
    preset: str = typer.Option("default", help="CoACD preset: quick, default or fine"),
    max_hulls: int | None = typer.Option(None, "--max-hulls", help="most convex hulls per link"),
    max_hull_vertices: int | None = typer.Option(None, help="most vertices per hull"),
    threshold: float | None = typer.Option(None, help="CoACD concavity threshold"),
    timeout: float | None = typer.Option(None, help="CoACD seconds per link before falling back"),
    workers: int = typer.Option(2, help="links decomposed in parallel"),
    clearance: float = typer.Option(
        0.002, help="m carved between parent hulls and moving parts over their range; <0: off"
    ),
    seed: int = typer.Option(0, help="CoACD seed"),
    no_cache: bool = typer.Option(False, "--no-cache", help="ignore the CoACD cache"),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing output folder"),
) -> None:
    """Re-export a third-party URDF/MJCF with convex-decomposed collisions and computed inertia."""
    import dataclasses

    from exporters.collision import PRESETS
    from exporters.convert import ConvertConfig
    from exporters.convert import convert as run_convert

    if preset not in PRESETS:
        raise StructureGSError(f"unknown --preset {preset!r}; choose from {sorted(PRESETS)}")
    changes = {"workers": workers, "seed": seed, "use_cache": not no_cache, "clearance": clearance}
    for key, value in (
        ("max_convex_hull", max_hulls),
        ("max_ch_vertex", max_hull_vertices),
        ("threshold", threshold),
        ("timeout_s", timeout),
    ):
        if value is not None:
            changes[key] = value
    collision = dataclasses.replace(PRESETS[preset], **changes)
    cfg = ConvertConfig(density=density, masses=_parse_masses(mass), collision=collision)
    typer.echo(f"converting {asset}: reading meshes, then CoACD per link ({workers} at a time)")
    asset_obj, result, report = run_convert(asset, out, cfg, overwrite=overwrite)
    typer.echo(f"wrote {result.out_dir} (model.urdf, model.xml, scene.xml, meshes/)")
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
