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
      config.toml          every setting of the run (structuregs.config), written first
      pipeline.json        resolved config, stage timings, paths
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from structuregs.capture.types import Capture, StateCapture
from structuregs.config import CONFIG_FILE, PipelineConfig, from_options, resolve_config  # noqa: F401
from structuregs.errors import MissingDependencyError, StructureGSError
from structuregs.io_utils import atomic_output_dir, check_separate, ensure_output_dir, write_json
from structuregs.run_layout import (
    ARTICULATE_DIR,
    ASSET_DIR,
    CAPTURE_DIR,
    CHECK_DIR,
    CHECK_REPORT_FILE,
    EVAL_FILE,
    FIT_DIR,
    JOINTS_FILE,
    JUNIT_FILE,
    MESH_DIR,
    NVS_DIR,
    PARTIAL_SUFFIX,
    REPORT_FILE,
    SUMMARY_FILE,
    RunLayout,
)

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

# (module, stages needing it, install hint); each is imported before the first stage runs, so a
# missing library fails the run in seconds rather than after the fit
STAGE_DEPENDENCIES = (
    ("pycolmap", ("sfm",), "pip install pycolmap"),
    ("cv2", ("sfm",), "pip install opencv-python-headless"),
    ("torch", ("fit",), "pip install torch"),
    (
        "open3d",
        ("mesh",),
        (
            "pip install open3d==0.20.0; on Debian/Ubuntu it also needs libusb: "
            "apt-get update && apt-get install -y libusb-1.0-0 (prefix sudo when not root)"
        ),
    ),
    ("skimage", ("mesh",), "pip install scikit-image"),
    ("coacd", ("export",), "pip install coacd"),
    ("mujoco", ("export", "check"), "pip install mujoco"),
    (
        "pybullet",
        ("check",),
        "pip install pybullet (or skip its checks with skip_checks=('pybullet',))",
    ),
    ("yourdfpy", ("check",), "pip install yourdfpy"),
)

# MuJoCo picks its GL backend when it is first imported (the exporters import it before the
# report renders the asset): without a display, glfw fails and the report loses its MuJoCo
# section ("gladLoadGL error"). Headless EGL unless the user chose otherwise.
os.environ.setdefault("MUJOCO_GL", "egl")


def split_holdout(capture: Capture, every: int) -> tuple[Capture, list[tuple[int, int]]]:
    """Training capture without every ``every``-th view per state; returns the held-out
    (state, view index) pairs (indices into the original capture)."""
    if every <= 0:
        return capture, []
    held, states = [], []
    for s, st in enumerate(capture.states):
        keep = [v for i, v in enumerate(st.views) if i % every != every // 2]
        held += [(s, i) for i in range(len(st.views)) if i % every == every // 2]
        states.append(StateCapture(st.name, keep, points=st.points, point_colors=st.point_colors))
    return replace(capture, states=tuple(states)), held


def _stage_timer(timings: dict, name: str):
    class _T:
        def __enter__(self):
            self.t = time.perf_counter()
            print(f"[structuregs] stage {name} ...", flush=True)

        def __exit__(self, *exc):
            timings[name] = time.perf_counter() - self.t
            if exc[0] is None:
                print(f"[structuregs] stage {name} done in {timings[name]:.1f} s", flush=True)

    return _T()


def sfm_stage(photos: Path, out_dir: Path, cfg: PipelineConfig) -> Path:
    """Photos -> OUT/capture (``structuregs sfm``), reused while the photos, masks and options
    are unchanged (``sfm.json``'s fingerprint)."""
    from structuregs.sfm import run_sfm
    from structuregs.sfm.photos import scan_photos
    from structuregs.sfm.stage import REPORT_FILE, input_fingerprint

    scfg = cfg.sfm
    scanned = scan_photos(photos)
    fingerprint = input_fingerprint(scanned, scfg, Path(photos) / "masks")
    rep = out_dir / REPORT_FILE
    if rep.is_file():
        try:
            old = json.loads(rep.read_text()).get("fingerprint")
        except json.JSONDecodeError:
            old = None
        if old == fingerprint:
            print(f"[structuregs] sfm: reusing {out_dir} (same photos and options)", flush=True)
            return out_dir
    if out_dir.exists() and not rep.is_file():
        raise StructureGSError(
            f"{out_dir} exists and was not written by `structuregs sfm`; move "
            "it away or choose another --out"
        )
    run_sfm(photos, out_dir, scfg, overwrite=out_dir.exists(), photos=scanned)
    return out_dir


def fit_stage(capture: Capture, out: Path, cfg: PipelineConfig, resume: bool = False):
    from structuregs.train.trainer import fit_capture

    # a resumed fit keeps its saved config; train.steps only changes its length
    return fit_capture(
        capture,
        cfg.train,
        out=out,
        init=cfg.init,
        resume=resume,
        resume_steps=cfg.train.steps if resume else None,
        overwrite=True,
        progress=cfg.progress,
    )


def articulate_stage(
    fit,
    out_dir: Path,
    cfg: PipelineConfig,
    capture: Capture | None = None,
    fit_dir: Path | None = None,
):
    """Joints of ``fit`` into ``out_dir/joints.json``, each with its confidence (the capture's
    cameras and masks add the "seen" check, the fit folder's motion search the "photometric"
    one); doubtful joints are warned about."""
    from structuregs.articulate import (
        estimate_joints,
        refine_joints,
        search_kind_scores,
        write_joints,
    )

    jcfg = cfg.joints
    views = (
        None
        if capture is None
        else [([v.camera for v in st.views], [v.mask for v in st.views]) for st in capture.states]
    )
    kinds = search_kind_scores(fit_dir, fit) if fit_dir is not None else None
    joints = estimate_joints(fit, jcfg, views=views, kind_scores=kinds)
    if capture is not None:
        joints = refine_joints(
            joints,
            fit,
            [st.views for st in capture.states],
            jcfg,
            views=views,
            kind_scores=kinds,
            seed=cfg.seed,
        )
        _print_refinement(joints)
    with atomic_output_dir(out_dir) as tmp:
        write_joints(tmp / JOINTS_FILE, joints, jcfg)
    for j in joints:
        if j.doubtful:
            print(
                f"[structuregs] warning: joint {j.name!r} ({j.type}) is doubtful: "
                + "; ".join(j.confidence.reasons),
                flush=True,
            )
    return joints


def _print_refinement(joints) -> None:
    """One line per joint the depth refinement looked at."""
    for j in joints:
        if j.refinement is not None:
            print(f"[structuregs] joint {j.name!r} {j.refinement.summary()}", flush=True)


def mesh_config(cfg: PipelineConfig):
    """The ``MeshConfig`` of the mesh stage: ``cfg.mesh`` rendering on the run's device."""
    return replace(cfg.mesh, device="cuda" if _cuda(cfg.device) else "cpu")


def collision_config(cfg: PipelineConfig):
    """The CoACD settings of the export stage (``cfg.collision``)."""
    return cfg.collision


def mesh_stage(fit, capture: Capture, out_dir: Path, cfg: PipelineConfig):
    from structuregs.mesh import extract_part_meshes, write_part_meshes

    mcfg = mesh_config(cfg)
    cams0 = [v.camera for v in capture.start.views]
    cams1 = [v.camera for v in capture.end.views]
    meshes = extract_part_meshes(fit, cams0, cams1, mcfg)
    with atomic_output_dir(out_dir) as tmp:
        write_part_meshes(meshes, tmp, fmt="ply", config=mcfg.to_dict())
    return meshes


def export_stage(
    fit,
    joints,
    meshes: dict,
    out_dir: Path,
    cfg: PipelineConfig,
    name: str,
    extra_files: dict | None = None,
    inputs: Sequence[Path | str | None] = (),
):
    """Build the asset and write ``out_dir``; ``inputs`` (the fit folder, the capture) may not
    overlap ``out_dir``."""
    from exporters.build import JointSpec, PartMeshes, asset_from_parts
    from exporters.writer import write_asset

    check_separate(out_dir, inputs, what="asset folder")
    base = fit.base
    if base.name not in meshes:
        raise StructureGSError(f"no mesh was extracted for the base part {base.name!r}")
    movable, fixed = [], []
    for j in joints:
        if j.child not in meshes:
            raise StructureGSError(f"no mesh was extracted for part {j.child!r} (joint {j.name!r})")
        if j.type == "fixed":  # a part that does not move belongs to the base link
            fixed.append(meshes[j.child])
            continue
        movable.append(
            (
                PartMeshes(j.child, meshes[j.child]),
                JointSpec(
                    type=j.type,
                    axis=np.asarray(j.axis),
                    pivot=np.asarray(j.pivot),
                    lower=j.lower,
                    upper=j.upper,
                    effort=j.effort,
                    velocity=j.velocity,
                    damping=j.damping,
                    armature=j.armature,
                    name=j.name,
                ),
            )
        )
    bcfg = replace(cfg.export, name=name, collision=collision_config(cfg))
    base_mesh = meshes[base.name]
    if fixed:
        import trimesh

        base_mesh = trimesh.util.concatenate([base_mesh] + fixed)
    if not movable:
        raise StructureGSError(
            f"no movable part to export: every joint of {[j.child for j in joints]} is fixed "
            "(their motions between the two states are below the static thresholds)"
        )
    asset = asset_from_parts(PartMeshes(base.name, base_mesh), movable, bcfg)
    return write_asset(asset, out_dir, overwrite=True, extra_files=extra_files)


def check_stage(asset_dir: Path, out_dir: Path, cfg: PipelineConfig):
    from sim_checks.report import write_json_report, write_junit
    from sim_checks.runner import run_checks

    # our own exports are held to the house rules too (every joint limited, names, inertia)
    report = run_checks(asset_dir, cfg.check)
    with atomic_output_dir(out_dir) as tmp:
        write_json_report(report, tmp / CHECK_REPORT_FILE)
        write_junit(report, tmp / JUNIT_FILE)
    return report


def nvs_stage(fit, capture: Capture, held: Sequence[tuple[int, int]], out_dir: Path) -> None:
    from PIL import Image

    from structuregs.report.fit_render import render_fit

    with atomic_output_dir(out_dir) as tmp:
        for s, i in held:
            v = capture.states[s].views[i]
            pred = render_fit(fit, [v.camera], s, background=0.0)[0]
            gt = (v.rgb.astype(np.float32) * v.mask[..., None]).astype(np.uint8)
            tag = f"{capture.states[s].name}_{v.name}"
            Image.fromarray(pred).save(tmp / f"{tag}_pred.png")
            Image.fromarray(gt).save(tmp / f"{tag}_gt.png")


def eval_stage(out: Path, capture: Capture) -> dict | None:
    from structuregs.eval.evaluate import evaluate
    from structuregs.eval.io import read_prediction

    if capture.gt is None:
        return None
    joints, meshes, pairs = read_prediction(out)
    rep = evaluate(joints, meshes, capture.gt, images=pairs or None)
    data = rep.to_dict()
    write_json(RunLayout(out).eval, data)
    return data


def report_stage(out: Path, capture: Capture | None, timings: dict, title: str) -> Path:
    from structuregs.articulate import read_joints
    from structuregs.model.io import load_fit
    from structuregs.report.html import ReportInputs, build_report, load_json_if

    run = RunLayout(out)
    fit = load_fit(run.fit_dir) if run.fit.parts.is_file() else None
    joints_path = run.joints
    joints = [j.to_dict() for j in read_joints(joints_path)] if joints_path.is_file() else []
    scene = run.asset.scene
    model = scene if scene.is_file() else run.asset.mjcf
    inp = ReportInputs(
        title=title,
        capture=capture,
        fit=fit,
        joints=joints,
        losses_csv=run.fit.losses,
        asset_model=model,
        check=load_json_if(run.check_report),
        metrics=load_json_if(run.eval),
        timings=timings,
    )
    return build_report(inp, run.report)


def check_stage_dependencies(stages: Sequence[str], skip_checks: Sequence[str] = ()) -> None:
    """Import every optional library that ``stages`` need; MissingDependencyError listing all
    that are missing, each with its install hint (open3d's libusb included), else nothing."""
    import importlib
    import importlib.util

    missing = []
    for module, used_by, hint in STAGE_DEPENDENCIES:
        needed = [
            s for s in used_by if s in stages and not (s == "check" and module in skip_checks)
        ]
        if not needed:
            continue
        if module == "pybullet":  # imported in a subprocess by the check; importing prints a banner
            ok = importlib.util.find_spec(module) is not None
            reason = "not installed"
        else:
            try:
                importlib.import_module(module)
                ok, reason = True, ""
            except (ImportError, OSError) as e:  # OSError: a missing shared library (libusb)
                ok, reason = (
                    False,
                    str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__,
                )
        if not ok:
            missing.append(f"{module} (stage {', '.join(needed)}: {reason}; {hint})")
    if missing:
        raise MissingDependencyError("missing libraries, nothing was run: " + "; ".join(missing))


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


def _cuda(device: str) -> bool:
    if device == "cpu":
        return False
    import torch

    return torch.cuda.is_available()


def run_pipeline(
    capture_path: Path | str,
    out: Path | str,
    cfg: PipelineConfig | None = None,
    from_stage: str = "fit",
    resume: bool = False,
    name: str | None = None,
    changed_upstream: str = "warn",
) -> dict:
    """Run the stages from ``from_stage`` on; returns a summary (paths, timings, check status).

    ``cfg`` is written to ``OUT/config.toml`` before the first stage. On a rerun (``from_stage``
    after fit, or ``resume``), settings that differ from that file's and would change a stage
    the rerun reuses are reported: ``changed_upstream`` "warn" prints them, "error" (the CLI)
    refuses the run. ``name``: the asset name (default ``cfg.export.name``)."""
    from structuregs.capture.io import read_capture
    from structuregs.config import read_run_config, stale_changes, write_run_config
    from structuregs.model.io import load_fit
    from structuregs.threads import set_torch_threads_on_import

    set_torch_threads_on_import()  # one unless STRUCTUREGS_THREADS says otherwise (structuregs.threads)
    cfg = cfg or PipelineConfig()
    if from_stage not in STAGES:
        raise StructureGSError(f"unknown stage {from_stage!r}; choose one of {list(STAGES)}")
    from structuregs.sfm import is_photo_folder

    out = Path(out).resolve()
    capture_dir = Path(capture_path).resolve()
    first = STAGES.index(from_stage)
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
    check_stage_dependencies(("sfm",) * photos + STAGES[first:], cfg.check.skip)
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
        with _stage_timer(timings_sfm, "sfm"):
            capture_path = sfm_stage(Path(capture_path), RunLayout(out).capture_dir, cfg)
    capture_full = read_capture(capture_path)
    capture, held = split_holdout(capture_full, cfg.holdout_every)
    timings: dict[str, float] = {}
    prev = RunLayout(out).summary
    if prev.is_file() and first > 0:
        timings.update(json.loads(prev.read_text()).get("timings", {}))
    timings.update(timings_sfm)

    def todo(stage: str) -> bool:
        return STAGES.index(stage) >= first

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
        with _stage_timer(timings, "fit"):
            fit = fit_stage(capture, RunLayout(out).fit_dir, cfg, resume=resume)
        replaced("fit")
    else:
        fit = load_fit(RunLayout(out).fit_dir)
    if todo("articulate"):
        with _stage_timer(timings, "articulate"):
            joints = articulate_stage(
                fit,
                RunLayout(out).articulate_dir,
                cfg,
                capture=capture,
                fit_dir=RunLayout(out).fit_dir,
            )
        replaced("articulate")
    else:
        from structuregs.articulate import read_joints

        joints = read_joints(RunLayout(out).joints)
    if todo("mesh"):
        with _stage_timer(timings, "mesh"):
            meshes = mesh_stage(fit, capture, RunLayout(out).mesh_dir, cfg)
        replaced("mesh")
    else:
        from structuregs.mesh import read_part_meshes

        meshes = read_part_meshes(RunLayout(out).mesh_dir)
    if todo("export"):
        with _stage_timer(timings, "export"):
            export_stage(fit, joints, meshes, RunLayout(out).asset_dir, cfg, name)
        replaced("export")
    check_status = None
    if todo("check"):
        with _stage_timer(timings, "check"):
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
        with _stage_timer(timings, "eval"):
            if held:
                nvs_stage(fit, capture_full, held, RunLayout(out).nvs_dir)
            eval_stage(out, capture_full)
        replaced("eval")
    with _stage_timer(timings, "report"):
        report_path = report_stage(out, capture_full, timings, title=f"structuregs: {name}")
    summary = {
        "capture": str(Path(capture_path).resolve()),
        "config": cfg.to_dict(),
        "config_file": str(saved_path),
        "resolved": {
            "mesh": mesh_config(cfg).to_dict(),
            "collision": asdict(collision_config(cfg)),
        },
        "timings": timings,
        "urdf": str(RunLayout(out).asset.urdf.resolve()),
        "mjcf": str(RunLayout(out).asset.mjcf.resolve()),
        "report": str(report_path.resolve()),
        "check": check_status,
        "joints": [
            {
                "name": j.name,
                "type": j.type,
                "child": j.child,
                "confidence": j.confidence.to_dict() if j.confidence is not None else None,
                "refinement": j.refinement.to_dict() if j.refinement is not None else None,
            }
            for j in joints
        ],
    }
    write_json(RunLayout(out).summary, summary)
    return summary
