"""`structuregs fit CAPTURE --out FIT_DIR`: fit StructureGS parts to a two-state capture."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from structuregs.errors import StructureGSError
from structuregs.run_layout import FitLayout
from structuregs.settings.stage import (
    CONFIG_OPTION,
    SET_OPTION,
    STAGE_PRESET_OPTION,
    out_option,
    section_flags,
    setting_option,
    stage_config,
    write_stage_settings,
)

NUM_PARTS_OPTION = setting_option(
    "parts including the base (default: from the clusters found)", "--num-parts"
)


def fit(
    capture: str = typer.Argument(
        ..., help="capture folder (our format, PARIS or NeRF-synthetic layout)"
    ),
    out: str = out_option(
        "fit folder to write (parts.json, gaussians/, losses.csv, config.toml ...)"
    ),
    config: list[Path] = CONFIG_OPTION,
    sets: list[str] = SET_OPTION,
    preset: str | None = STAGE_PRESET_OPTION,
    num_parts: int | None = NUM_PARTS_OPTION,
    steps: int | None = setting_option(
        "train.steps: number of steps (the schedule and densification scale with it)"
    ),
    seed: int | None = setting_option("random seed (default: the preset's, 0)"),
    device: str | None = setting_option("auto (CUDA if available, default), cpu or cuda"),
    image_size: int | None = setting_option(
        "train.image_size: longest image side used for training (default: the preset's)",
        "--image-size",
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
    progress: bool | None = setting_option(
        "show a progress bar with the losses (default on)", "--progress/--no-progress"
    ),
) -> None:
    """Fit StructureGS parts (Gaussians, boxes T0, motions T1) to a two-state capture.

    Settings: the capture's run folder's config.toml (with --resume, FIT_DIR's) when there is
    one, else the preset; then --config files; then the flags and --set (later wins). The
    settings used are written to FIT_DIR/config.toml."""
    import shlex
    from dataclasses import replace

    from structuregs.capture.io import read_capture
    from structuregs.train.trainer import fit_capture

    settings = stage_config(
        [out, capture] if resume else [capture],
        preset,
        config,
        sets,
        flags={
            "num_parts": num_parts,
            "steps": steps,
            "seed": seed,
            "device": device,
            "image_size": image_size,
            "progress": progress,
        },
        rescale_steps=not resume,  # a resumed fit keeps its schedule, --steps sets its length
    )
    run_cfg = settings.config
    cfg = run_cfg.train
    resume_steps = None  # a resumed fit keeps its length unless a setting names a new one
    if resume and (
        settings.source is not None
        or cfg.steps != stage_config([out, capture], preset, [], []).config.train.steps
    ):
        resume_steps = cfg.steps
    out_p = Path(out)
    boxes = motions = None
    released: list[int] = []
    if init is not None:
        from structuregs.model.init_io import load_init

        f = load_init(init)
        boxes, motions, released = f.boxes, f.motions, f.released
        if cfg.num_parts is not None and cfg.num_parts > len(boxes):
            raise StructureGSError(
                f"--num-parts {cfg.num_parts} asked for, but {init} holds {len(boxes)} boxes"
            )
        cfg = replace(cfg, reference_state=f.moving_state)
    cap = read_capture(capture)
    typer.echo(settings.describe())
    try:
        fit_res = fit_capture(
            cap,
            cfg,
            out_p,
            boxes=boxes,
            motions=motions,
            released=released,
            resume=resume,
            resume_steps=resume_steps,
            overwrite=overwrite,
            inputs=[init] if init else (),
            progress=run_cfg.progress,
            init=run_cfg.init,
        )
    except KeyboardInterrupt:
        # the resumed run reads its config (steps, schedule, sizes) from the saved checkpoint
        typer.secho(
            f"interrupted; resume with: structuregs fit {shlex.quote(capture)} --out {shlex.quote(out)} "
            "--resume (continues with the saved config)",
            err=True,
        )
        raise typer.Exit(130) from None
    write_stage_settings(out_p, _as_trained(run_cfg, FitLayout(out_p).train_config))
    moved = ", ".join(
        f"{p.name}: |t1|={float((p.motion.t**2).sum() ** 0.5):.3f} m" for p in fit_res.movable
    )
    typer.echo(f"wrote {out_p} ({len(fit_res.parts)} parts; {moved})")


def _as_trained(run_cfg, train_config_file: Path):
    """``run_cfg`` with the training settings the fit folder records it used (a resumed fit
    continues with its checkpoint's, whatever the command line said)."""
    from dataclasses import replace

    from structuregs.io_utils import read_json
    from structuregs.train.config import TrainConfig

    used = TrainConfig.from_dict(read_json(train_config_file, what="fit config"))
    return replace(run_cfg, train=used)  # the run-wide leaves (seed, device ...) follow run_cfg


def init_cmd(
    capture: str = typer.Argument(
        ..., help="capture folder (our format, PARIS, NeRF-synthetic or COLMAP layout)"
    ),
    out: str = out_option("init file to write (init.json)"),
    num_parts: int | None = NUM_PARTS_OPTION,
    point_source: str | None = setting_option(
        "init.point_source: auto (default), hull, depth, hull+depth, sfm or hull+sfm (auto: hull+depth when every view has depth, else hull+sfm when both states have 3D points, e.g. COLMAP's, else hull)",
        "--point-source",
    ),
    motion_estimate: str | None = setting_option(
        "init.motion_estimate: measure each part's motion on the points: auto (default: with depth points or hull+sfm), on or off",
        "--motion-estimate",
    ),
    config: list[Path] = CONFIG_OPTION,
    sets: list[str] = SET_OPTION,
    overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing file"),
) -> None:
    """Initial part boxes (visual hull / depth / SfM points, motion cue, DBSCAN, oriented boxes) -> init.json for `fit --init`.

    Settings (the init section): the capture's run folder's config.toml when there is one, else
    the defaults; then --config files; then the flags and --set (later wins). The settings used
    are recorded in init.json (diagnostics.settings)."""
    from structuregs.capture.io import read_capture
    from structuregs.io_utils import check_separate
    from structuregs.model.init import POINT_SOURCES, initialize_parts
    from structuregs.model.init_io import save_init

    if point_source is not None and point_source not in POINT_SOURCES:
        raise StructureGSError(
            f"--point-source must be one of {', '.join(POINT_SOURCES)}, got {point_source!r}"
        )
    if motion_estimate is not None and motion_estimate not in ("auto", "on", "off"):
        raise StructureGSError(
            f"--motion-estimate must be auto, on or off, got {motion_estimate!r}"
        )
    out_p = Path(out)
    if out_p.exists() and not overwrite:
        raise StructureGSError(f"{out_p} exists; pass --overwrite or choose another --out")
    flags = {"num_parts": num_parts} | section_flags(
        "init", point_source=point_source, motion_estimate=motion_estimate
    )
    settings = stage_config([capture], None, config, sets, flags=flags)
    cap = read_capture(capture)
    check_separate(out_p, [capture], what="init file")
    typer.echo(settings.describe())
    res = initialize_parts(cap, settings.config.init)
    d: dict[str, Any] = dict(
        res.diagnostics,
        settings=dict(settings.config.to_dict()["init"], num_parts=settings.config.num_parts),
    )
    state = d.get("moving_state", 0)
    try:
        save_init(
            out_p,
            res.boxes,
            state if state in (0, 1) else 0,
            diagnostics=d,
            motions={k: res.motions[k] for k in res.estimated_parts},
            released=sorted(res.estimated_parts) if res.motions_from_stereo else (),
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
