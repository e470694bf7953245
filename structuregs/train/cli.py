"""`structuregs fit CAPTURE --out FIT_DIR`: fit StructureGS parts to a two-state capture."""

from __future__ import annotations

import typer

from structuregs.errors import StructureGSError


def fit(
    capture: str = typer.Argument(
        ..., help="capture folder (our format, PARIS or NeRF-synthetic layout)"
    ),
    out: str = typer.Option(
        ..., "--out", "-o", help="fit folder to write (parts.json, gaussians/, losses.csv ...)"
    ),
    preset: str = typer.Option(
        "quick", help="training preset: quick (CPU, small images) or paper (the paper's settings)"
    ),
    num_parts: int | None = typer.Option(
        None, "--num-parts", help="parts including the base (default: from the clusters found)"
    ),
    steps: int | None = typer.Option(
        None, help="number of steps (the schedule and densification scale with it)"
    ),
    seed: int | None = typer.Option(None, help="random seed (default: the preset's, 0)"),
    device: str = typer.Option("auto", help="auto (CUDA if available), cpu or cuda"),
    image_size: int | None = typer.Option(
        None, "--image-size", help="longest image side used for training (default: the preset's)"
    ),
    init: str | None = typer.Option(
        None,
        "--init",
        help="start from the boxes of an init.json (from `structuregs init`) instead of initializing",
    ),
    resume: bool = typer.Option(
        False,
        "--resume",
        help="continue from FIT_DIR.partial/checkpoint.pt (or FIT_DIR/checkpoint.pt) with its saved config; --steps sets a new length",
    ),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing FIT_DIR"),
    progress: bool = typer.Option(
        True, "--progress/--no-progress", help="show a progress bar with the losses"
    ),
) -> None:
    """Fit StructureGS parts (Gaussians, boxes T0, motions T1) to a two-state capture."""
    import shlex
    from dataclasses import replace
    from pathlib import Path

    from structuregs.capture.io import read_capture
    from structuregs.train.config import preset as get_preset
    from structuregs.train.config import with_steps
    from structuregs.train.trainer import fit_capture

    cfg = get_preset(preset)
    if steps is not None and steps != cfg.steps and not resume:
        cfg = with_steps(cfg, steps)
    kw: dict = {"device": device}
    if num_parts is not None:
        kw["num_parts"] = num_parts
    if seed is not None:
        kw["seed"] = seed
    if image_size is not None:
        kw["image_size"] = image_size
    cfg = replace(cfg, **kw)
    out_p = Path(out)
    boxes = motions = None
    if init is not None:
        from structuregs.model.init_io import load_init

        f = load_init(init)
        boxes, motions = f.boxes, f.motions
        if cfg.num_parts is not None and cfg.num_parts > len(boxes):
            raise StructureGSError(
                f"--num-parts {cfg.num_parts} asked for, but {init} holds {len(boxes)} boxes"
            )
        cfg = replace(cfg, reference_state=f.moving_state)
    cap = read_capture(capture)
    try:
        fit_res = fit_capture(
            cap,
            cfg,
            out_p,
            boxes=boxes,
            motions=motions,
            resume=resume,
            resume_steps=steps if resume else None,
            overwrite=overwrite,
            inputs=[init] if init else (),
            progress=progress,
        )
    except KeyboardInterrupt:
        # the resumed run reads its config (steps, schedule, sizes) from the saved checkpoint
        typer.secho(
            f"interrupted; resume with: structuregs fit {shlex.quote(capture)} --out {shlex.quote(out)} "
            "--resume (continues with the saved config)",
            err=True,
        )
        raise typer.Exit(130) from None
    moved = ", ".join(
        f"{p.name}: |t1|={float((p.motion.t**2).sum() ** 0.5):.3f} m" for p in fit_res.movable
    )
    typer.echo(f"wrote {out_p} ({len(fit_res.parts)} parts; {moved})")


def init_cmd(
    capture: str = typer.Argument(
        ..., help="capture folder (our format, PARIS, NeRF-synthetic or COLMAP layout)"
    ),
    out: str = typer.Option(..., "--out", "-o", help="init file to write (init.json)"),
    num_parts: int | None = typer.Option(
        None, "--num-parts", help="parts including the base (default: from the clusters found)"
    ),
    point_source: str = typer.Option(
        "auto",
        "--point-source",
        help="auto, hull, depth, hull+depth, sfm or hull+sfm (auto: hull+depth when every view has depth, else hull+sfm when both states have 3D points, e.g. COLMAP's, else hull)",
    ),
    motion_estimate: str = typer.Option(
        "auto",
        "--motion-estimate",
        help="measure each part's motion on the points: auto (with depth points or hull+sfm), on or off",
    ),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing file"),
) -> None:
    """Initial part boxes (visual hull / depth / SfM points, motion cue, DBSCAN, oriented boxes) -> init.json for `fit --init`."""
    from pathlib import Path

    from structuregs.capture.io import read_capture
    from structuregs.io_utils import check_separate
    from structuregs.model.init import POINT_SOURCES, InitConfig, initialize_parts
    from structuregs.model.init_io import save_init

    if point_source not in POINT_SOURCES:
        raise StructureGSError(
            f"--point-source must be one of {', '.join(POINT_SOURCES)}, got {point_source!r}"
        )
    if motion_estimate not in ("auto", "on", "off"):
        raise StructureGSError(
            f"--motion-estimate must be auto, on or off, got {motion_estimate!r}"
        )
    out_p = Path(out)
    if out_p.exists() and not overwrite:
        raise StructureGSError(f"{out_p} exists; pass --overwrite or choose another --out")
    cap = read_capture(capture)
    check_separate(out_p, [capture], what="init file")
    res = initialize_parts(
        cap,
        InitConfig(num_parts=num_parts, point_source=point_source, motion_estimate=motion_estimate),
    )
    d = res.diagnostics
    state = d.get("moving_state", 0)
    try:
        save_init(
            out_p,
            res.boxes,
            state if state in (0, 1) else 0,
            diagnostics=d,
            motions={k: res.motions[k] for k in res.estimated_parts},
        )
    except OSError as e:
        raise StructureGSError(
            f"cannot write {out_p}: {e.strerror or e}; choose a writable --out"
        ) from e
    sizes = ", ".join(str(n) for n in d.get("cluster_sizes", []))
    est = ", ".join(
        f"part {r['part']}: {r['rotation_deg']:.1f} deg, |t| {sum(x * x for x in r['translation']) ** 0.5:.3f} m "
        f"(score {r['score']:.2f}{'' if r['accepted'] else ', not used'})"
        for r in d.get("motion_estimate", [])
        if "score" in r
    )
    typer.echo(
        f"wrote {out_p}: base + {len(res.boxes) - 1} movable box(es) at state {state} "
        f"(points: {d.get('point_source')}; cluster sizes {sizes}; {d.get('seconds', 0):.1f} s)"
        + (f"; motions from the points: {est}" if est else "")
    )
