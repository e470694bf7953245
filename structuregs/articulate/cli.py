"""``structuregs articulate FIT_DIR --out OUT/articulate``: joints.json from a fit folder."""

from __future__ import annotations

from pathlib import Path

import typer

from structuregs.safety import locks_output
from structuregs.settings.stage import CONFIG_OPTION, SET_OPTION, out_option, setting_option


# one writer at a time, from the start: a second command into the folder stops before any work
@locks_output("out")
def articulate_cmd(
    fit_dir: Path = typer.Argument(
        ..., help="Fit folder (parts.json) written by `structuregs fit`."
    ),
    out: Path = out_option(
        "Stage folder to write (joints.json inside); replaced atomically.", short=False
    ),
    threshold_deg: float | None = setting_option(
        "Rotation below this (deg, default 5) -> prismatic, else revolute."
    ),
    pad_fraction: float | None = setting_option(
        "Widen each range on both ends by this fraction of |q1| (default 0)."
    ),
    pad_rad: float | None = setting_option(
        "Widen revolute ranges on both ends by this many radians (default 0)."
    ),
    pad_m: float | None = setting_option(
        "Widen prismatic ranges on both ends by this many meters (default 0)."
    ),
    on_static: str | None = setting_option(
        "A part that does not move: 'error' (default) or 'fixed' (fixed joint)."
    ),
    pivot_at: str | None = setting_option(
        "Revolute pivot: 'min_norm' (paper; default without saved settings) or 'box' "
        "(nearest the part box center)."
    ),
    canonical_axis: bool | None = setting_option(
        "Flip axes so their largest component is positive (default off)."
    ),
    overrides: Path | None = setting_option(
        'JSON {"part or joint name": {"lower"|"upper"|"effort"|"velocity"|"damping"|"armature": value}}.'
    ),
    config: list[Path] = CONFIG_OPTION,
    sets: list[str] = SET_OPTION,
    capture: Path | None = typer.Option(
        None,
        "--capture",
        help="The fit's capture: its masks add the confidence's 'seen' check and, when every "
        "view has a depth map, each joint is refined against the depth.",
    ),
    refine: bool = typer.Option(
        True,
        "--refine/--no-refine",
        help="Refine joints against the capture's depth maps (joints.refine.mode auto/off).",
    ),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace OUT if it exists"),
) -> None:
    """Classify each movable part's joint and write joints.json (and config.toml).

    Settings (the joints section): FIT_DIR's config.toml (or its run folder's) when there is
    one, else the defaults; then --config files; then the flags and --set (later wins)."""
    from structuregs.articulate.joints import estimate_joints, write_joints
    from structuregs.io_utils import atomic_output_dir, check_replaceable, check_separate, read_json
    from structuregs.model.io import load_fit
    from structuregs.run_layout import JOINTS_FILE
    from structuregs.settings.stage import articulate_settings, write_stage_settings

    settings = articulate_settings(
        fit_dir, config, sets, threshold_deg=threshold_deg, pad_fraction=pad_fraction,
        pad_rad=pad_rad, pad_m=pad_m, on_static=on_static, pivot_at=pivot_at,
        canonical_axis=canonical_axis,
        overrides=read_json(overrides, what="joint overrides file") if overrides else None,
    )  # fmt: skip
    cfg = settings.config.joints
    if not refine:
        from dataclasses import replace

        cfg = replace(cfg, refine=replace(cfg.refine, mode="off"))
    check_separate(out, [fit_dir, overrides, capture], what="articulate folder")  # before work
    check_replaceable(out, overwrite, kind="articulate")
    typer.echo(settings.describe())
    fit = load_fit(fit_dir, with_gaussians=capture is not None)
    if capture is None:
        joints = estimate_joints(fit, cfg)
    else:
        from structuregs.articulate.joints import refine_joints, search_kind_scores
        from structuregs.capture.io import read_capture

        cap = read_capture(capture)
        views = [([v.camera for v in st.views], [v.mask for v in st.views]) for st in cap.states]
        kinds = search_kind_scores(fit_dir, fit)
        joints = estimate_joints(fit, cfg, views=views, kind_scores=kinds)
        joints = refine_joints(
            joints, fit, [st.views for st in cap.states], cfg, views=views, kind_scores=kinds
        )
    with atomic_output_dir(
        out, overwrite, kind="articulate", inputs=[fit_dir, overrides, capture]
    ) as tmp:
        write_joints(tmp / JOINTS_FILE, joints, cfg)
        write_stage_settings(tmp, settings.config)
    for j in joints:
        unit = "m" if j.type == "prismatic" else "rad"
        typer.echo(
            f"{j.name}: {j.type} {j.parent} -> {j.child}, axis {[round(float(a), 4) for a in j.axis]}, "
            f"q1 {j.amount:.4f} {unit}, range [{j.lower:.4f}, {j.upper:.4f}], screw residual {j.screw_residual:.2e} m"
            + (f", {j.confidence.summary()}" if j.confidence is not None else "")
        )
        if j.refinement is not None:
            typer.echo(f"  {j.refinement.summary()}")
    typer.echo(f"joints: {Path(out) / JOINTS_FILE}")
