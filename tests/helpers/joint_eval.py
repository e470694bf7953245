"""Compare fitted part motions with a capture's ground-truth joints (test helper).

Uses ``structuregs.articulate.estimate_joint`` (type from the rotation angle of T1, prismatic
axis t/|t|, revolute axis-angle and minimum-norm pivot).
"""

from __future__ import annotations

import numpy as np

from structuregs.capture.types import GroundTruth
from structuregs.model.types import FitResult


def _line_distance(p: np.ndarray, a: np.ndarray, q: np.ndarray) -> float:
    """Distance from point q to the line through p with unit direction a."""
    d = q - p
    return float(np.linalg.norm(d - (d @ a) * a))


def _line_line_distance(p1, a1, p2, a2) -> float:
    n = np.cross(a1, a2)
    if np.linalg.norm(n) < 1e-6:
        return _line_distance(p1, a1, p2)
    return float(abs((p2 - p1) @ n) / np.linalg.norm(n))


def joint_errors(fit: FitResult, gt: GroundTruth) -> list[dict]:
    """One dict per gt joint, matched to the movable part whose motion predicts it best.

    Matching: each gt joint takes the fitted movable part with the smallest combined error
    (axis error in degrees + 100 x relative amount error); parts are used once.
    """
    from structuregs.articulate import JointConfig, estimate_joint

    est = []
    for p in fit.movable:
        est.append(
            estimate_joint(p.motion, JointConfig(on_static="fixed"), child=p.name, box=p.box)
        )
    return estimate_errors(est, gt)


def estimate_errors(est: list, gt: GroundTruth) -> list[dict]:
    """``joint_errors`` of joint estimates (e.g. a run's ``articulate/joints.json``)."""
    rows = []
    used: set[int] = set()
    for j in gt.joints:
        a_gt = np.asarray(j.axis, float) / np.linalg.norm(j.axis)
        best = None
        for i, e in enumerate(est):
            if i in used:
                continue
            a = np.asarray(e.axis, float)
            amount = float(e.amount)
            if a @ a_gt < 0:
                a, amount = -a, -amount
            axis_err = float(np.degrees(np.arccos(np.clip(a @ a_gt, -1, 1))))
            rel = abs(amount - j.amount) / max(abs(j.amount), 1e-9)
            row = {
                "joint": j.name,
                "part": e.child,
                "gt_type": j.type,
                "type": e.type,
                "type_ok": e.type == j.type,
                "axis_err_deg": axis_err,
                "amount": amount,
                "gt_amount": float(j.amount),
                "amount_rel_err": float(rel),
                "rotation_deg": float(e.rotation_deg),
            }
            if j.type == "revolute" and e.type == "revolute":
                row["pivot_err_m"] = _line_line_distance(
                    np.asarray(j.pivot, float), a_gt, np.asarray(e.pivot, float), a
                )
                # the skew lines' distance vanishes for axes a hundredth of a degree apart that
                # cross far from the part: the distance at the true pivot does not
                row["pivot_at_gt_m"] = _line_distance(
                    np.asarray(e.pivot, float), a, np.asarray(j.pivot, float)
                )
            score = axis_err + 100 * rel + (0 if row["type_ok"] else 1000)
            if best is None or score < best[0]:
                best = (score, i, row)
        if best is None:
            rows.append({"joint": j.name, "type_ok": False, "missing": True})
            continue
        used.add(best[1])
        rows.append(best[2])
    return rows


def joints_ok(
    rows: list[dict], axis_deg: float = 2.0, pivot_m: float = 0.02, rel: float = 0.05
) -> bool:
    for r in rows:
        if not r.get("type_ok") or r["axis_err_deg"] >= axis_deg or r["amount_rel_err"] >= rel:
            return False
        if r["gt_type"] == "revolute" and r.get("pivot_err_m", 1.0) >= pivot_m:
            return False
    return True
