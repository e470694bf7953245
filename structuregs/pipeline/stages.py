"""The stages of a run, one function each: photos -> capture (sfm), fit, articulate, mesh,
export, check, the held-out views (nvs), eval and the HTML report.

Each reads what the previous stage made (in memory or from its folder) and writes its own
folder under OUT atomically; ``structuregs.pipeline.run_pipeline`` chains them.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import cast

import numpy as np

from structuregs.capture.types import Capture, StateCapture
from structuregs.errors import StructureGSError
from structuregs.io_utils import atomic_output_dir, check_separate, write_json
from structuregs.run_layout import CHECK_REPORT_FILE, JOINTS_FILE, JUNIT_FILE, RunLayout
from structuregs.settings.tree import PipelineConfig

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
    # one per state of the capture: two
    two = cast("tuple[StateCapture, StateCapture]", tuple(states))
    return replace(capture, states=two), held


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
    with atomic_output_dir(out_dir, kind="articulate") as tmp:
        write_joints(tmp / JOINTS_FILE, joints, jcfg)
    for j in joints:
        if j.doubtful:
            assert j.confidence is not None  # doubtful needs a confidence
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
    meshes = extract_part_meshes(
        fit,
        cams0,
        cams1,
        mcfg,
        depth_state0=[v.depth for v in capture.start.views],  # free space the depth maps see
        depth_state1=[v.depth for v in capture.end.views],
    )
    with atomic_output_dir(out_dir, kind="mesh") as tmp:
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
    overwrite: bool = True,
):
    """Build the asset and write ``out_dir``; ``inputs`` (the fit folder, the capture) may not
    overlap ``out_dir``; an existing ``out_dir`` (an asset) is replaced only with ``overwrite``."""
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
    return write_asset(asset, out_dir, overwrite=overwrite, extra_files=extra_files)


def check_stage(asset_dir: Path, out_dir: Path, cfg: PipelineConfig):
    from sim_checks.report import write_json_report, write_junit
    from sim_checks.runner import run_checks

    # our own exports are held to the house rules too (every joint limited, names, inertia)
    report = run_checks(asset_dir, cfg.check)
    with atomic_output_dir(out_dir, kind="check") as tmp:
        write_json_report(report, tmp / CHECK_REPORT_FILE)
        write_junit(report, tmp / JUNIT_FILE)
    return report


def nvs_stage(fit, capture: Capture, held: Sequence[tuple[int, int]], out_dir: Path) -> None:
    from PIL import Image

    from structuregs.report.fit_render import render_fit

    with atomic_output_dir(out_dir, kind="nvs") as tmp:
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


def _cuda(device: str) -> bool:
    if device == "cpu":
        return False
    import torch

    return torch.cuda.is_available()
