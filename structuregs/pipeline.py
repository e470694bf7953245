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
      pipeline.json        resolved config, stage timings, paths
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from structuregs.capture.types import Camera, Capture, StateCapture
from structuregs.errors import StructureGSError
from structuregs.io_utils import atomic_output_dir, write_json

STAGES = ("fit", "articulate", "mesh", "export", "check", "eval", "report")

# MuJoCo picks its GL backend when it is first imported (the exporters import it before the
# report renders the asset): without a display, glfw fails and the report loses its MuJoCo
# section ("gladLoadGL error"). Headless EGL unless the user chose otherwise.
os.environ.setdefault("MUJOCO_GL", "egl")


@dataclass(frozen=True)
class PipelineConfig:
    preset: str = "quick"
    """training preset: quick (CPU, minutes) or paper (the paper's settings; GPU)"""
    steps: Optional[int] = None
    """override the preset's number of training steps"""
    num_parts: Optional[int] = None
    """total parts including the base (default: from the initialization's clusters)"""
    seed: int = 0
    device: str = "auto"
    holdout_every: int = 0
    """hold out every k-th view of each state from training for PSNR/SSIM (0 = none)"""
    pivot_at: str = "box"
    """joint origin: 'box' (the axis point nearest the part's box) or 'min_norm' (paper)"""
    limit_pad_fraction: float = 0.0
    """widen each joint range on both ends by this fraction of the observed motion"""
    density: float = 500.0
    """kg/m^3 for the parts' mass"""
    mesh_image_size: Optional[int] = None
    """longest image side used to render depth for TSDF fusion (default: the mesh preset's,
    ``structuregs.mesh.mesh_preset(preset)``: quick 128, paper 512)"""
    face_budget: Optional[int] = None
    """triangles of each visual mesh (default: the mesh preset's: quick 5000, paper 20000)"""
    max_hulls: Optional[int] = None
    """most CoACD hulls per link (default: the collision preset's: quick 6, paper 16)"""
    check_duration: float = 2.0
    """seconds of the MuJoCo stability run in the sim check"""
    skip_checks: tuple[str, ...] = ()
    progress: bool = True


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


def fit_stage(capture: Capture, out: Path, cfg: PipelineConfig, resume: bool = False):
    from structuregs.train.config import preset, with_steps
    from structuregs.train.trainer import fit_capture

    tcfg = preset(cfg.preset)
    if cfg.steps is not None:
        tcfg = with_steps(tcfg, cfg.steps)
    tcfg = replace(tcfg, seed=cfg.seed, device=cfg.device, num_parts=cfg.num_parts)
    return fit_capture(capture, tcfg, out=out, resume=resume, overwrite=True,
                       progress=cfg.progress)


def articulate_stage(fit, out_dir: Path, cfg: PipelineConfig):
    from structuregs.articulate import JointConfig, estimate_joints, write_joints

    jcfg = JointConfig(pivot_at=cfg.pivot_at, pad_fraction=cfg.limit_pad_fraction)
    joints = estimate_joints(fit, jcfg)
    with atomic_output_dir(out_dir) as tmp:
        write_joints(tmp / "joints.json", joints, jcfg)
    return joints


def mesh_config(cfg: PipelineConfig):
    """The ``MeshConfig`` of the mesh stage: the mesh preset named like the training preset
    (quick/paper), with ``mesh_image_size``/``face_budget`` overriding it when given."""
    from structuregs.mesh import MESH_PRESETS, mesh_preset

    mcfg = mesh_preset(cfg.preset if cfg.preset in MESH_PRESETS else "paper")
    changes: dict = {"device": "cuda" if _cuda(cfg.device) else "cpu"}
    if cfg.mesh_image_size is not None:
        changes["max_image_size"] = int(cfg.mesh_image_size)
    if cfg.face_budget is not None:
        changes["face_budget"] = int(cfg.face_budget)
    return replace(mcfg, **changes)


def collision_config(cfg: PipelineConfig):
    """The CoACD settings of the export stage: ``exporters.collision.PRESETS['quick']`` for the
    quick preset (a few hulls per link in seconds), ``'default'`` otherwise; ``max_hulls``
    overrides the hull cap when given."""
    from exporters.collision import PRESETS

    ccfg = PRESETS["quick" if cfg.preset == "quick" else "default"]
    if cfg.max_hulls is not None:
        ccfg = replace(ccfg, max_convex_hull=int(cfg.max_hulls))
    return ccfg


def mesh_stage(fit, capture: Capture, out_dir: Path, cfg: PipelineConfig):
    from structuregs.mesh import extract_part_meshes, write_part_meshes

    mcfg = mesh_config(cfg)
    cams0 = [v.camera for v in capture.start.views]
    cams1 = [v.camera for v in capture.end.views]
    meshes = extract_part_meshes(fit, cams0, cams1, mcfg)
    with atomic_output_dir(out_dir) as tmp:
        write_part_meshes(meshes, tmp, fmt="ply", config=mcfg.to_dict())
    return meshes


def export_stage(fit, joints, meshes: dict, out_dir: Path, cfg: PipelineConfig, name: str,
                 extra_files: Optional[dict] = None):
    from exporters.build import BuildConfig, JointSpec, PartMeshes, asset_from_parts
    from exporters.writer import write_asset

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
        movable.append((PartMeshes(j.child, meshes[j.child]),
                        JointSpec(type=j.type, axis=np.asarray(j.axis), pivot=np.asarray(j.pivot),
                                  lower=j.lower, upper=j.upper, effort=j.effort,
                                  velocity=j.velocity, damping=j.damping, armature=j.armature,
                                  name=j.name)))
    bcfg = BuildConfig(name=name, density=cfg.density, collision=collision_config(cfg))
    base_mesh = meshes[base.name]
    if fixed:
        import trimesh

        base_mesh = trimesh.util.concatenate([base_mesh] + fixed)
    if not movable:
        raise StructureGSError(
            f"no movable part to export: every joint of {[j.child for j in joints]} is fixed "
            "(their motions between the two states are below the static thresholds)")
    asset = asset_from_parts(PartMeshes(base.name, base_mesh), movable, bcfg)
    return write_asset(asset, out_dir, overwrite=True, extra_files=extra_files)


def check_stage(asset_dir: Path, out_dir: Path, cfg: PipelineConfig):
    from sim_checks.config import CheckConfig
    from sim_checks.report import write_json_report, write_junit
    from sim_checks.runner import run_checks

    # our own exports are held to the house rules too (every joint limited, names, inertia)
    report = run_checks(asset_dir, CheckConfig(duration=cfg.check_duration, seed=cfg.seed,
                                               skip=tuple(cfg.skip_checks), strict=True))
    with atomic_output_dir(out_dir) as tmp:
        write_json_report(report, tmp / "report.json")
        write_junit(report, tmp / "junit.xml")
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


def eval_stage(out: Path, capture: Capture) -> Optional[dict]:
    from structuregs.eval.evaluate import evaluate
    from structuregs.eval.io import read_prediction

    if capture.gt is None:
        return None
    joints, meshes, pairs = read_prediction(out)
    rep = evaluate(joints, meshes, capture.gt, images=pairs or None)
    data = rep.to_dict()
    write_json(out / "eval.json", data)
    return data


def report_stage(out: Path, capture: Optional[Capture], timings: dict, title: str) -> Path:
    from structuregs.articulate import read_joints
    from structuregs.model.io import load_fit
    from structuregs.report.html import ReportInputs, build_report, load_json_if

    fit = load_fit(out / "fit") if (out / "fit" / "parts.json").is_file() else None
    joints_path = out / "articulate" / "joints.json"
    joints = [j.to_dict() for j in read_joints(joints_path)] if joints_path.is_file() else []
    scene = out / "asset" / "scene.xml"
    model = scene if scene.is_file() else out / "asset" / "model.xml"
    inp = ReportInputs(title=title, capture=capture, fit=fit, joints=joints,
                       losses_csv=out / "fit" / "losses.csv", asset_model=model,
                       check=load_json_if(out / "check" / "report.json"),
                       metrics=load_json_if(out / "eval.json"), timings=timings)
    return build_report(inp, out / "report.html")


def _cuda(device: str) -> bool:
    if device == "cpu":
        return False
    import torch

    return torch.cuda.is_available()


def run_pipeline(capture_path: Path | str, out: Path | str, cfg: PipelineConfig = PipelineConfig(),
                 from_stage: str = "fit", resume: bool = False, name: str = "object") -> dict:
    """Run the stages from ``from_stage`` on; returns a summary (paths, timings, check status)."""
    from structuregs.capture.io import read_capture
    from structuregs.model.io import load_fit

    if from_stage not in STAGES:
        raise StructureGSError(f"unknown stage {from_stage!r}; choose one of {list(STAGES)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    capture_full = read_capture(capture_path)
    capture, held = split_holdout(capture_full, cfg.holdout_every)
    first = STAGES.index(from_stage)
    timings: dict[str, float] = {}
    prev = out / "pipeline.json"
    if prev.is_file() and first > 0:
        timings.update(json.loads(prev.read_text()).get("timings", {}))

    def todo(stage: str) -> bool:
        return STAGES.index(stage) >= first

    # a rerun from a later stage needs the earlier stages' folders: say which one is missing
    for prev_stage, need in (("fit", out / "fit" / "parts.json"),
                             ("articulate", out / "articulate" / "joints.json"),
                             ("mesh", out / "mesh" / "meshes.json"),
                             ("export", out / "asset" / "model.urdf")):
        used = first > STAGES.index(prev_stage) and (prev_stage != "export" or from_stage == "check")
        if used and not need.is_file():
            raise StructureGSError(
                f"--from {from_stage} reuses the {prev_stage} stage's output, but {need} is "
                f"missing; run from {prev_stage!r} (or earlier) first")

    if todo("fit"):
        with _stage_timer(timings, "fit"):
            fit = fit_stage(capture, out / "fit", cfg, resume=resume)
    else:
        fit = load_fit(out / "fit")
    if todo("articulate"):
        with _stage_timer(timings, "articulate"):
            joints = articulate_stage(fit, out / "articulate", cfg)
    else:
        from structuregs.articulate import read_joints

        joints = read_joints(out / "articulate" / "joints.json")
    if todo("mesh"):
        with _stage_timer(timings, "mesh"):
            meshes = mesh_stage(fit, capture, out / "mesh", cfg)
    else:
        from structuregs.mesh import read_part_meshes

        meshes = read_part_meshes(out / "mesh")
    if todo("export"):
        with _stage_timer(timings, "export"):
            export_stage(fit, joints, meshes, out / "asset", cfg, name)
    check_status = None
    if todo("check"):
        with _stage_timer(timings, "check"):
            report = check_stage(out / "asset", out / "check", cfg)
            check_status = "pass" if report.exit_code == 0 else "fail"
    elif (out / "check" / "report.json").is_file():  # --from eval/report: keep the last verdict
        check_status = "pass" if json.loads(
            (out / "check" / "report.json").read_text()).get("exit_code") == 0 else "fail"
    if todo("eval") and capture_full.gt is not None:
        with _stage_timer(timings, "eval"):
            if held:
                nvs_stage(fit, capture_full, held, out / "nvs")
            eval_stage(out, capture_full)
    with _stage_timer(timings, "report"):
        report_path = report_stage(out, capture_full, timings, title=f"structuregs: {name}")
    summary = {
        "capture": str(Path(capture_path).resolve()),
        "config": asdict(cfg),
        "resolved": {"mesh": mesh_config(cfg).to_dict(),
                     "collision": asdict(collision_config(cfg))},
        "timings": timings,
        "urdf": str((out / "asset" / "model.urdf").resolve()),
        "mjcf": str((out / "asset" / "model.xml").resolve()),
        "report": str(report_path.resolve()),
        "check": check_status,
    }
    write_json(out / "pipeline.json", summary)
    return summary
