"""``structuregs articulate FIT_DIR --out OUT/articulate``: joints.json from a fit folder."""

from __future__ import annotations

from pathlib import Path

import typer


def articulate_cmd(
    fit_dir: Path = typer.Argument(
        ..., help="Fit folder (parts.json) written by `structuregs fit`."
    ),
    out: Path = typer.Option(
        ..., "--out", help="Stage folder to write (joints.json inside); replaced atomically."
    ),
    threshold_deg: float = typer.Option(
        5.0, help="Rotation below this (deg) -> prismatic, else revolute."
    ),
    pad_fraction: float = typer.Option(
        0.0, help="Widen each range on both ends by this fraction of |q1|."
    ),
    pad_rad: float = typer.Option(
        0.0, help="Widen revolute ranges on both ends by this many radians."
    ),
    pad_m: float = typer.Option(
        0.0, help="Widen prismatic ranges on both ends by this many meters."
    ),
    on_static: str = typer.Option(
        "error", help="A part that does not move: 'error' or 'fixed' (fixed joint)."
    ),
    pivot_at: str = typer.Option(
        "min_norm",
        help="Revolute pivot: 'min_norm' (paper) or 'box' (nearest the part box center).",
    ),
    canonical_axis: bool = typer.Option(
        False, help="Flip axes so their largest component is positive."
    ),
    overrides: Path | None = typer.Option(
        None,
        help='JSON {"part or joint name": {"lower"|"upper"|"effort"|"velocity"|"damping"|"armature": value}}.',
    ),
    capture: Path | None = typer.Option(
        None,
        "--capture",
        help="The fit's capture: its masks add the confidence's 'seen' check and, when every "
        "view has a depth map, each joint is refined against the depth.",
    ),
    refine: bool = typer.Option(
        True, "--refine/--no-refine", help="Refine joints against the capture's depth maps."
    ),
) -> None:
    """Classify each movable part's joint and write joints.json."""
    from structuregs.articulate.joints import JointConfig, estimate_joints, write_joints
    from structuregs.io_utils import atomic_output_dir, read_json
    from structuregs.model.io import load_fit

    cfg = JointConfig(
        threshold_deg=threshold_deg, pad_fraction=pad_fraction, pad_rad=pad_rad, pad_m=pad_m,
        on_static=on_static, pivot_at=pivot_at, canonical_axis=canonical_axis,
        overrides=read_json(overrides, what="joint overrides file") if overrides else {},
    )  # fmt: skip
    fit = load_fit(fit_dir, with_gaussians=False)
    if capture is None:
        joints = estimate_joints(fit, cfg)
    else:
        from dataclasses import replace

        from structuregs.articulate.joints import refine_joints, search_kind_scores
        from structuregs.capture.io import read_capture

        cap = read_capture(capture)
        views = [([v.camera for v in st.views], [v.mask for v in st.views]) for st in cap.states]
        kinds = search_kind_scores(fit_dir, fit)
        if not refine:
            cfg = replace(cfg, refine=replace(cfg.refine, mode="off"))
        joints = estimate_joints(fit, cfg, views=views, kind_scores=kinds)
        joints = refine_joints(
            joints, fit, [st.views for st in cap.states], cfg, views=views, kind_scores=kinds
        )
    with atomic_output_dir(out, kind="articulate", inputs=[fit_dir, overrides, capture]) as tmp:
        write_joints(tmp / "joints.json", joints, cfg)
    for j in joints:
        unit = "m" if j.type == "prismatic" else "rad"
        typer.echo(
            f"{j.name}: {j.type} {j.parent} -> {j.child}, axis {[round(float(a), 4) for a in j.axis]}, "
            f"q1 {j.amount:.4f} {unit}, range [{j.lower:.4f}, {j.upper:.4f}], screw residual {j.screw_residual:.2e} m"
            + (f", {j.confidence.summary()}" if j.confidence is not None else "")
        )
        if j.refinement is not None:
            typer.echo(f"  {j.refinement.summary()}")
    typer.echo(f"joints: {Path(out) / 'joints.json'}")
