"""`structuregs splats`: a fit's Gaussians as standard 3DGS .ply files (`view` lives in
`structuregs/pipeline/cli.py`)."""

from __future__ import annotations

from pathlib import Path

import typer

from structuregs.settings.stage import out_option


def splats_cmd(
    fit_dir: Path = typer.Argument(..., help="fit folder, or a run folder (its fit/)"),
    out: Path = out_option("folder to write the .ply files into"),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace an output folder of ours"),
) -> None:
    """Write the fitted Gaussians as 3DGS .ply files that splat viewers and editors open: one
    per part and one of the whole object, at state 0 and at state 1."""
    from structuregs.io_utils import atomic_output_dir
    from structuregs.model.io import load_fit
    from structuregs.run_layout import FIT_DIR, PARTS_FILE
    from structuregs.viewer.splats import write_splats

    src = Path(fit_dir)
    if not (src / PARTS_FILE).is_file() and (src / FIT_DIR / PARTS_FILE).is_file():
        src = src / FIT_DIR
    fit = load_fit(src)
    with atomic_output_dir(out, overwrite=overwrite, kind="splats", inputs=[src]) as tmp:
        index = write_splats(fit, tmp)
    typer.echo(f"wrote {Path(out).resolve()}")
    for state, rec in index["states"].items():
        typer.echo(f"  {rec['file']}: {rec['num_gaussians']:,} Gaussians ({state})")
    for part, files in index["parts"].items():
        typer.echo(f"  {part}: {', '.join(files.values())}")
