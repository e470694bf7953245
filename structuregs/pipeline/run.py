"""The whole job: capture -> fit -> articulate -> mesh -> export -> check -> (eval) -> report.

Each stage reads the previous stage's folder and writes its own under OUT, so any stage can be
rerun alone (``structuregs run CAPTURE --out OUT --from mesh`` reuses ``OUT/fit`` and
``OUT/articulate``):

    OUT/
      fit/                 structuregs fit (Gaussians, boxes, T1, losses.csv, config.json)
      articulate/joints.json
      mesh/                one mesh per part (world frame, state 0) + meshes.json
      asset/               model.urdf, model.xml, scene.xml, meshes/, expected_limits.json
      check/               report.json, junit.xml (structuregs check)
      nvs/                 held-out views: <view>_pred.png / <view>_gt.png (when held out)
      eval.json            metrics (when the capture has gt.json)
      report.html          self-contained visual report
      config.toml          every setting of the run (structuregs.settings), written first
      pipeline.json        resolved config, stage timings, paths

The stages themselves are in ``structuregs.pipeline.stages``, the libraries they need in
``structuregs.pipeline.dependencies``, the progress lines and ``pipeline.json`` in
``structuregs.pipeline.report``.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from structuregs.errors import StructureGSError
from structuregs.io_utils import check_separate, ensure_output_dir, write_json
from structuregs.pipeline.dependencies import check_stage_dependencies
from structuregs.pipeline.report import run_summary, stage_timer
from structuregs.pipeline.stages import (
    articulate_stage,
    check_stage,
    eval_stage,
    export_stage,
    fit_stage,
    mesh_stage,
    nvs_stage,
    report_stage,
    sfm_stage,
    split_holdout,
)
from structuregs.run_layout import (
    ARTICULATE_DIR,
    ASSET_DIR,
    CAPTURE_DIR,
    CHECK_DIR,
    EVAL_FILE,
    FIT_DIR,
    MESH_DIR,
    NVS_DIR,
    PARTIAL_SUFFIX,
    REPORT_FILE,
    SUMMARY_FILE,
    RunLayout,
)
from structuregs.safety import locks_output
from structuregs.settings.tree import CONFIG_FILE, PipelineConfig

STAGES = ("fit", "articulate", "mesh", "export", "check", "eval", "report")

STAGE_OUTPUTS = {
    "fit": (FIT_DIR,),
    "articulate": (ARTICULATE_DIR,),
    "mesh": (MESH_DIR,),
    "export": (ASSET_DIR,),
    "check": (CHECK_DIR,),
    "eval": (NVS_DIR, EVAL_FILE),
    "report": (REPORT_FILE, SUMMARY_FILE),
}
"""What each stage writes under OUT (folders or files)."""

RUN_LAYOUT = frozenset(
    {n for names in STAGE_OUTPUTS.values() for n in names}
    | {CAPTURE_DIR, FIT_DIR + PARTIAL_SUFFIX, CONFIG_FILE}
)
"""Every name a run (or the demo) writes directly under OUT."""


def _adopt_run_folder(out: Path) -> None:
    """Mark an OUT assembled from stage outputs (e.g. a fit written with ``save_fit`` into
    OUT/fit, then ``--from articulate``): every entry in it has a name of the run layout (or is
    a hidden temporary folder of one). Anything else leaves OUT unmarked, so it is refused."""
    from structuregs.io_utils import is_tool_output, mark_output_dir

    if not out.is_dir() or is_tool_output(out):
        return
    names = [p.name for p in out.iterdir()]
    ours = [
        n in RUN_LAYOUT
        or (n.startswith(".") and n[1:].split(".tmp-")[0].split(".old-")[0] in RUN_LAYOUT)
        for n in names
    ]
    if names and all(ours):
        mark_output_dir(out, "pipeline run")


def _drop_stale(out: Path, after: str) -> list[str]:
    """Remove what the stages after ``after`` wrote in an earlier run of OUT (they were made
    from the output that was just replaced); returns the names removed."""
    from structuregs.io_utils import remove_output_dir

    dropped = []
    for stage in STAGES[STAGES.index(after) + 1 :]:
        for name in STAGE_OUTPUTS[stage]:
            p = out / name
            if p.is_dir():
                remove_output_dir(p)
                dropped.append(name + "/")
            elif p.is_file():
                p.unlink()
                dropped.append(name)
    return dropped


@locks_output("out")  # one run at a time writes OUT: a second one says who holds it
def run_pipeline(
    capture_path: Path | str,
    out: Path | str,
    cfg: PipelineConfig | None = None,
    from_stage: str = "fit",
    resume: bool = False,
    name: str | None = None,
    changed_upstream: str = "warn",
    to_stage: str = "report",
) -> dict:
    """Run the stages from ``from_stage`` to ``to_stage``; returns a summary (paths, timings,
    check status).

    A run that stops before the report (``to_stage``, e.g. "articulate" on a GPU machine that
    lacks the mesh libraries) writes its summary with ``stopped_after`` and the command that
    finishes it (``--from`` the next stage), and no HTML report.

    ``cfg`` is written to ``OUT/config.toml`` before the first stage. On a rerun (``from_stage``
    after fit, or ``resume``), settings that differ from that file's and would change a stage
    the rerun reuses are reported: ``changed_upstream`` "warn" prints them, "error" (the CLI)
    refuses the run. ``name``: the asset name (default ``cfg.export.name``)."""
    from structuregs.capture.io import read_capture
    from structuregs.model.io import load_fit
    from structuregs.settings.files import read_run_config, write_run_config
    from structuregs.settings.reruns import stale_changes
    from structuregs.threads import set_torch_threads_on_import

    set_torch_threads_on_import()  # one unless STRUCTUREGS_THREADS says otherwise (structuregs.threads)
    cfg = cfg or PipelineConfig()
    for given in (from_stage, to_stage):
        if given not in STAGES:
            raise StructureGSError(f"unknown stage {given!r}; choose one of {list(STAGES)}")
    if STAGES.index(to_stage) < STAGES.index(from_stage):
        raise StructureGSError(
            f"--to {to_stage} comes before --from {from_stage}; the stages run in the order "
            f"{', '.join(STAGES)}"
        )
    from structuregs.sfm import is_photo_folder

    given_input = capture_path  # the photos or capture as given (the command that finishes a run)
    out = Path(out).resolve()
    capture_dir = Path(capture_path).resolve()
    first, last = STAGES.index(from_stage), STAGES.index(to_stage)
    photos = is_photo_folder(capture_path)
    # OUT may hold the capture (the demo renders it into OUT/capture, sfm writes it there) but no
    # stage may write over the input, and OUT may not be the input or lie inside it
    if out == capture_dir or out.is_relative_to(capture_dir):
        raise StructureGSError(
            f"the output folder {out} is inside the input {capture_dir}; choose a folder outside it"
        )
    for output in [o for outputs in STAGE_OUTPUTS.values() for o in outputs] + (
        [CAPTURE_DIR] if photos else []
    ):
        check_separate(out / output, [capture_dir], what=f"stage output {output}")
    check_stage_dependencies(("sfm",) * photos + STAGES[first : last + 1], cfg.check.skip)
    if not photos and (cfg.sfm.marker or cfg.sfm.object_height):
        raise StructureGSError(
            f"--marker and --object-height apply to a folder of photos "
            f"(start/, end/); {capture_path} is already a capture"
        )
    name = name or cfg.export.name
    cfg = replace(cfg, export=replace(cfg.export, name=name))
    saved_path = RunLayout(out).settings
    if (first > 0 or resume) and saved_path.is_file():
        stale = stale_changes(read_run_config(saved_path), cfg, from_stage, STAGES, resume)
        if stale:
            how = (
                "--resume keeps the fit's settings"
                if resume
                else f"--from {from_stage} reuses the earlier stages' outputs"
            )
            msg = f"{saved_path}: {how}, made with other settings ({'; '.join(stale)})"
            if changed_upstream == "error":
                raise StructureGSError(
                    f"{msg}; rerun from the stage they change, or leave them as the file has them"
                )
            print(f"[structuregs] warning: {msg}", flush=True)
    _adopt_run_folder(out)
    ensure_output_dir(out, kind="pipeline run")
    write_run_config(saved_path, cfg)
    timings_sfm: dict[str, float] = {}
    if photos:
        with stage_timer(timings_sfm, "sfm"):
            capture_path = sfm_stage(Path(capture_path), RunLayout(out).capture_dir, cfg)
    capture_full = read_capture(capture_path)
    capture, held = split_holdout(capture_full, cfg.holdout_every)
    timings: dict[str, float] = {}
    prev = RunLayout(out).summary
    if prev.is_file() and first > 0:
        timings.update(json.loads(prev.read_text()).get("timings", {}))
    timings.update(timings_sfm)

    def todo(stage: str) -> bool:
        return first <= STAGES.index(stage) <= last

    # a rerun from a later stage needs the earlier stages' folders: say which one is missing
    for prev_stage, need in (
        ("fit", RunLayout(out).fit.parts),
        ("articulate", RunLayout(out).joints),
        ("mesh", RunLayout(out).mesh_index),
        ("export", RunLayout(out).asset.urdf),
    ):
        used = first > STAGES.index(prev_stage) and (
            prev_stage != "export" or from_stage == "check"
        )
        if used and not need.is_file():
            raise StructureGSError(
                f"--from {from_stage} reuses the {prev_stage} stage's output, but {need} is "
                f"missing; run from {prev_stage!r} (or earlier) first"
            )

    def replaced(stage: str) -> None:
        """After ``stage`` rewrote its output, the later stages' old outputs are stale."""
        dropped = _drop_stale(out, stage)
        if dropped:
            print(
                f"[structuregs] removed the previous run's {', '.join(dropped)} (made from the "
                f"{stage} output just replaced; the stages below write them again)",
                flush=True,
            )

    if todo("fit"):
        with stage_timer(timings, "fit"):
            fit = fit_stage(capture, RunLayout(out).fit_dir, cfg, resume=resume)
        replaced("fit")
    else:
        fit = load_fit(RunLayout(out).fit_dir)
    if todo("articulate"):
        with stage_timer(timings, "articulate"):
            joints = articulate_stage(
                fit,
                RunLayout(out).articulate_dir,
                cfg,
                capture=capture,
                fit_dir=RunLayout(out).fit_dir,
            )
        replaced("articulate")
    elif last > STAGES.index("articulate") or RunLayout(out).joints.is_file():
        from structuregs.articulate import read_joints

        joints = read_joints(RunLayout(out).joints)
    else:  # `--to fit`: no joints yet
        joints = []
    if todo("mesh"):
        with stage_timer(timings, "mesh"):
            meshes = mesh_stage(fit, capture, RunLayout(out).mesh_dir, cfg)
        replaced("mesh")
    elif last >= STAGES.index("export"):
        from structuregs.mesh import read_part_meshes

        meshes = read_part_meshes(RunLayout(out).mesh_dir)
    if todo("export"):
        with stage_timer(timings, "export"):
            export_stage(fit, joints, meshes, RunLayout(out).asset_dir, cfg, name)
        replaced("export")
    check_status = None
    if todo("check"):
        with stage_timer(timings, "check"):
            report = check_stage(RunLayout(out).asset_dir, RunLayout(out).check_dir, cfg)
            check_status = "pass" if report.exit_code == 0 else "fail"
        replaced("check")
    elif RunLayout(out).check_report.is_file():  # --from eval/report: keep the last verdict
        check_status = (
            "pass"
            if json.loads(RunLayout(out).check_report.read_text()).get("exit_code") == 0
            else "fail"
        )
    if todo("eval") and capture_full.gt is not None:
        with stage_timer(timings, "eval"):
            if held:
                nvs_stage(fit, capture_full, held, RunLayout(out).nvs_dir)
            eval_stage(out, capture_full)
        replaced("eval")
    report_path = None
    if todo("report"):
        with stage_timer(timings, "report"):
            report_path = report_stage(out, capture_full, timings, title=f"structuregs: {name}")
    summary = run_summary(
        capture_path,
        cfg,
        saved_path,
        timings,
        RunLayout(out),
        report_path,
        check_status,
        joints,
    )
    if last < STAGES.index("report"):
        summary["stopped_after"] = to_stage
        summary["finish"] = f"structuregs run {given_input} --out {out} --from {STAGES[last + 1]}"
    write_json(RunLayout(out).summary, summary)
    return summary
