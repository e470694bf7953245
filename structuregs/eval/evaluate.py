"""Score a prediction (joints + part meshes) against a capture's ground truth.

Part matching: the predicted static part is every mesh that is no joint's child (merged); it is
scored against the union of the ground-truth parts with ``movable = False``. Predicted movable
parts are matched one-to-one to ground-truth movable parts by the Hungarian algorithm on the
Chamfer distance between their state-0 meshes (or, where a mesh is missing on either side, on a
joint cost: axis angle error in degrees + 100 x line distance + 1000 if the types differ).
Different part counts are reported in ``EvalReport.warnings``; the matched pairs are still scored
and the unmatched ones are listed and left out of the averages.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TypedDict

import numpy as np

from structuregs.articulate.joints import JointEstimate
from structuregs.capture.types import GroundTruth, GTJoint
from structuregs.errors import StructureGSError
from structuregs.eval import metrics as M


class EvalError(StructureGSError):
    """The prediction or the ground truth cannot be scored (nothing matches, unreadable files)."""


@dataclass(frozen=True)
class EvalConfig:
    """n_points: samples per mesh for Chamfer (paper: 10,000). chamfer: "paris" (squared
    distances, directions summed; the papers' tables) or "l1" (mean distance, directions
    averaged). scale: Chamfer numbers are multiplied by this (paper: 1000). match_points: samples
    per mesh for the matching cost. seed: sampling seed."""

    n_points: int = 10_000
    chamfer: M.ChamferMode = "paris"
    scale: float = 1000.0
    match_points: int = 2_000
    seed: int = 0


@dataclass
class PartMetrics:
    """Metrics of one matched movable part. Errors are None where not applicable (pivot error
    for prismatic joints) or not computable (motion error when the types differ, Chamfer
    without meshes). motion_error: degrees (revolute, geodesic) or meters (prismatic)."""

    pred_part: str
    gt_part: str
    pred_joint: str | None
    gt_joint: str | None
    pred_type: str | None
    gt_type: str | None
    type_correct: bool
    axis_error_deg: float | None = None
    pivot_error: float | None = None
    motion_error: float | None = None
    motion_error_unit: str | None = None
    cd_movable: float | None = None


def _mean(values) -> float | None:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(np.mean(v)) if v else None


@dataclass
class EvalReport:
    parts: list[PartMetrics]
    cd_whole: float | None = None
    cd_static: float | None = None
    psnr: float | None = None
    ssim: float | None = None
    n_views: int = 0
    unmatched_gt: list[str] = field(default_factory=list)
    unmatched_pred: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    config: dict = field(default_factory=dict)

    # averages over matched movable parts (None when no part has that metric)
    @property
    def cd_movable(self) -> float | None:
        return _mean(p.cd_movable for p in self.parts)

    @property
    def axis_error_deg(self) -> float | None:
        return _mean(p.axis_error_deg for p in self.parts)

    @property
    def pivot_error(self) -> float | None:
        return _mean(p.pivot_error for p in self.parts)

    @property
    def geodesic_error_deg(self) -> float | None:
        return _mean(p.motion_error for p in self.parts if p.motion_error_unit == "deg")

    @property
    def translation_error(self) -> float | None:
        return _mean(p.motion_error for p in self.parts if p.motion_error_unit == "m")

    def summary(self) -> dict:
        return {
            "axis_error_deg": self.axis_error_deg,
            "pivot_error": self.pivot_error,
            "geodesic_error_deg": self.geodesic_error_deg,
            "translation_error": self.translation_error,
            "cd_static": self.cd_static,
            "cd_movable": self.cd_movable,
            "cd_whole": self.cd_whole,
            "psnr": self.psnr,
            "ssim": self.ssim,
            "type_accuracy": _mean(float(p.type_correct) for p in self.parts),
        }

    def to_dict(self) -> dict:
        d = {
            "summary": self.summary(),
            "parts": [asdict(p) for p in self.parts],
            "n_views": self.n_views,
            "unmatched_gt": list(self.unmatched_gt),
            "unmatched_pred": list(self.unmatched_pred),
            "warnings": list(self.warnings),
            "config": dict(self.config),
        }
        return _finite_or_none(d)

    def to_json(self, path: Path | str | None = None) -> str:
        text = json.dumps(self.to_dict(), indent=2, sort_keys=True) + "\n"
        if path is not None:
            Path(path).write_text(text)
        return text

    def table(self) -> str:
        """Plain-text table in the layout of the paper's Table 2 (rows: metrics)."""
        rows = [
            ("Ang Err (deg)", self.axis_error_deg),
            ("Pos Err", self.pivot_error),
            ("Motion Err GD-r (deg)", self.geodesic_error_deg),
            ("Motion Err GD-p (m)", self.translation_error),
            ("CD-s", self.cd_static),
            ("CD-m", self.cd_movable),
            ("CD-w", self.cd_whole),
            ("PSNR", self.psnr),
            ("SSIM", self.ssim),
        ]
        lines = [f"{'metric':<24}{'value':>12}"]
        for name, v in rows:
            lines.append(f"{name:<24}{'--' if v is None else f'{v:.4f}':>12}")
        for p in self.parts:
            lines.append(
                f"  part {p.pred_part} -> {p.gt_part}: type {p.pred_type}/{p.gt_type}, "
                f"axis {_fmt(p.axis_error_deg)} deg, pivot {_fmt(p.pivot_error)}, "
                f"motion {_fmt(p.motion_error)} {p.motion_error_unit or ''}, CD-m {_fmt(p.cd_movable)}"
            )
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)


def _fmt(v: float | None) -> str:
    return "--" if v is None else f"{v:.4f}"


def _finite_or_none(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite_or_none(v) for v in obj]
    return obj


# ----------------------------------------------------------------------------- scoring


class JointErrors(TypedDict):
    """``joint_errors``: None where the joint types do not allow the error."""

    type_correct: bool
    axis_error_deg: float | None
    pivot_error: float | None
    motion_error: float | None
    motion_error_unit: str | None


def joint_errors(pred: JointEstimate, gt: GTJoint) -> JointErrors:
    """Axis, pivot and motion errors of one predicted joint against its ground truth."""
    out: JointErrors = {
        "type_correct": pred.type == gt.type,
        "axis_error_deg": None,
        "pivot_error": None,
        "motion_error": None,
        "motion_error_unit": None,
    }
    if pred.type == "fixed":
        return out
    out["axis_error_deg"] = M.axis_angle_error_deg(pred.axis, gt.axis)
    if gt.type == "revolute" and pred.type == "revolute":
        out["pivot_error"] = M.line_distance(pred.pivot, pred.axis, gt.pivot, gt.axis)
        out["motion_error"] = M.revolute_motion_error_deg(
            pred.axis, pred.amount, gt.axis, gt.amount
        )
        out["motion_error_unit"] = "deg"
    elif gt.type == "prismatic" and pred.type == "prismatic":
        out["motion_error"] = M.translation_error(pred.axis, pred.amount, gt.axis, gt.amount)
        out["motion_error_unit"] = "m"
    return out


def _merge(meshes: Sequence):
    import trimesh

    meshes = [m for m in meshes if m is not None and len(m.faces)]
    if not meshes:
        return None
    return meshes[0] if len(meshes) == 1 else trimesh.util.concatenate(meshes)


def _load_gt_meshes(gt: GroundTruth) -> dict:
    import trimesh

    from structuregs.safety import regular_file

    out = {}
    for p in gt.parts:
        if p.mesh is None:
            continue
        path = Path(p.mesh)
        if not path.is_file():
            raise EvalError(f"ground-truth mesh of part {p.name!r} not found: {path}")
        regular_file(path, f"ground-truth mesh of part {p.name!r}", EvalError)
        try:
            mesh = trimesh.load(path, force="mesh", process=False)
        except Exception as e:  # noqa: BLE001  (trimesh raises many kinds on a non-mesh file)
            raise EvalError(
                f"ground-truth mesh of part {p.name!r} ({path}) cannot be read as a mesh: {e}"
            ) from None
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise EvalError(f"ground-truth mesh of part {p.name!r} ({path}) holds no triangles")
        out[p.name] = mesh
    return out


def _joint_cost(pj: JointEstimate | None, gj: GTJoint | None) -> float:
    if pj is None or gj is None or pj.type == "fixed":
        return 1e6
    cost = M.axis_angle_error_deg(pj.axis, gj.axis)
    if pj.type == "revolute" and gj.type == "revolute":
        cost += 100.0 * M.line_distance(pj.pivot, pj.axis, gj.pivot, gj.axis)
    if pj.type != gj.type:
        cost += 1000.0
    return cost


def evaluate(
    pred_joints: Sequence[JointEstimate],
    pred_meshes: Mapping[str, object],
    gt: GroundTruth,
    *,
    gt_meshes: Mapping[str, object] | None = None,
    images: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
    cfg: EvalConfig = EvalConfig(),
) -> EvalReport:
    """Score predicted joints and part meshes (world frame, state 0) against ``gt``.

    pred_meshes: part name -> trimesh.Trimesh (may be empty: kinematics only). gt_meshes: part
    name -> mesh; loaded from ``gt.parts[i].mesh`` when None. images: (rendered, ground truth)
    pairs of held-out views, [H, W, 3] uint8 or float in [0, 1], for PSNR/SSIM.
    """
    from scipy.optimize import linear_sum_assignment

    if gt_meshes is None:
        gt_meshes = _load_gt_meshes(gt)
    warnings: list[str] = []
    pred_by_child = {j.child: j for j in pred_joints}
    dup = sorted({j.child for j in pred_joints if sum(k.child == j.child for k in pred_joints) > 1})
    if dup:
        raise EvalError(f"several predicted joints move the same part(s) {dup}; one joint per part")
    pred_movable = list(dict.fromkeys([j.child for j in pred_joints if j.type != "fixed"]))
    pred_static = [n for n in pred_meshes if n not in pred_movable]
    gt_movable = [p for p in gt.parts if p.movable]
    gt_static = [p for p in gt.parts if not p.movable]
    gt_joint_of = {}
    for p in gt_movable:
        try:
            gt_joint_of[p.name] = gt.joint(p.joint) if p.joint else None
        except KeyError:
            gt_joint_of[p.name] = None
            warnings.append(
                f"ground-truth part {p.name!r} names joint {p.joint!r}, which gt.json lacks"
            )
    if not gt_movable:
        raise EvalError("the ground truth has no movable part; nothing to score")
    if not pred_movable:
        warnings.append("the prediction has no movable part (no revolute/prismatic joint)")

    def sample(mesh, n, salt):
        return (
            M.sample_surface(mesh, n, cfg.seed + salt)
            if mesh is not None and len(mesh.faces)
            else None
        )

    # ---- matching
    use_mesh = all(pred_meshes.get(n) is not None for n in pred_movable) and all(
        gt_meshes.get(p.name) is not None for p in gt_movable
    )
    cost = np.zeros((len(pred_movable), len(gt_movable)))
    if use_mesh and pred_movable:
        ps = [sample(pred_meshes[n], cfg.match_points, 0) for n in pred_movable]
        gs = [sample(gt_meshes[p.name], cfg.match_points, 1) for p in gt_movable]
        for i, a in enumerate(ps):
            for k, b in enumerate(gs):
                cost[i, k] = M.chamfer_points(a, b, "l1")
    else:
        if pred_movable:
            warnings.append("matching parts on joint parameters: a part mesh is missing")
        for i, n in enumerate(pred_movable):
            for k, p in enumerate(gt_movable):
                cost[i, k] = _joint_cost(pred_by_child.get(n), gt_joint_of[p.name])
    rows, cols = linear_sum_assignment(cost) if pred_movable else ([], [])
    pairs = [(pred_movable[i], gt_movable[k]) for i, k in zip(rows, cols)]
    unmatched_pred = sorted(set(pred_movable) - {a for a, _ in pairs})
    unmatched_gt = sorted({p.name for p in gt_movable} - {b.name for _, b in pairs})
    if len(pred_movable) != len(gt_movable):
        warnings.append(
            f"part count differs: ground truth has {len(gt_movable)} movable part(s) "
            f"{[p.name for p in gt_movable]}, the prediction {len(pred_movable)} {pred_movable}; "
            f"scoring the {len(pairs)} matched pair(s) "
            f"{[(a, b.name) for a, b in pairs]}; unmatched ground truth {unmatched_gt}, "
            f"unmatched prediction {unmatched_pred} (left out of the averages)"
        )

    # ---- per part
    scale = cfg.scale
    parts: list[PartMetrics] = []
    for pname, gpart in pairs:
        pj, gj = pred_by_child.get(pname), gt_joint_of[gpart.name]
        pm = PartMetrics(
            pred_part=pname,
            gt_part=gpart.name,
            pred_joint=pj.name if pj else None,
            gt_joint=gj.name if gj else None,
            pred_type=pj.type if pj else None,
            gt_type=gj.type if gj else None,
            type_correct=bool(pj and gj and pj.type == gj.type),
        )
        if pj is not None and gj is not None:
            e = joint_errors(pj, gj)
            pm.axis_error_deg, pm.pivot_error = e["axis_error_deg"], e["pivot_error"]
            pm.motion_error, pm.motion_error_unit = e["motion_error"], e["motion_error_unit"]
            if not e["type_correct"]:
                warnings.append(
                    f"part {pname!r}: predicted {pj.type}, ground truth {gj.type} "
                    f"(motion and pivot errors not scored)"
                )
        a, b = pred_meshes.get(pname), gt_meshes.get(gpart.name)
        if a is not None and b is not None:
            pm.cd_movable = scale * M.chamfer_meshes(a, b, cfg.n_points, cfg.chamfer, cfg.seed)
        parts.append(pm)

    # ---- static and whole
    report = EvalReport(
        parts=parts,
        unmatched_gt=unmatched_gt,
        unmatched_pred=unmatched_pred,
        warnings=warnings,
        config=asdict(cfg),
    )
    ps_mesh = _merge([pred_meshes[n] for n in pred_static])
    gs_mesh = _merge([gt_meshes.get(p.name) for p in gt_static])
    if ps_mesh is not None and gs_mesh is not None:
        report.cd_static = scale * M.chamfer_meshes(
            ps_mesh, gs_mesh, cfg.n_points, cfg.chamfer, cfg.seed
        )
    pw = _merge(list(pred_meshes.values()))
    gw = _merge([gt_meshes.get(p.name) for p in gt.parts])
    if pw is not None and gw is not None:
        report.cd_whole = scale * M.chamfer_meshes(pw, gw, cfg.n_points, cfg.chamfer, cfg.seed)
    elif pred_meshes:
        warnings.append("no ground-truth meshes: Chamfer distances not computed")

    if images:
        report.psnr = float(np.mean([M.psnr(p, g) for p, g in images]))
        report.ssim = float(np.mean([M.ssim(p, g) for p, g in images]))
        report.n_views = len(images)
    return report
