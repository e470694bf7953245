"""Bring a prediction into the ground truth's frame before scoring it.

A capture posed by structure-from-motion has its own frame: the marker's, when the photos show
one (the ground truth of ``structuregs render --scene room --marker`` is written in that same
frame, so no alignment is needed and none is done), or the support plane's, in SfM units
without ``--object-height``. Then the similarity that maps the SfM camera centres onto the true
ones (photos matched by state and name) is applied to the predicted joints and meshes, and the
report says so.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from structuregs.capture.types import STATE_NAMES
from structuregs.errors import StructureGSError
from structuregs.run_layout import CaptureLayout, RunLayout


@dataclass(frozen=True)
class Alignment:
    """x_gt = scale * R @ x_pred + t; ``mode``: "none" (same frame), "marker" or "cameras"."""

    mode: str
    scale: float = 1.0
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))
    camera_rmse: float | None = None  # after alignment, meters (mode "cameras")
    cameras: int = 0

    def to_dict(self) -> dict:
        return {
            "mode": self.mode,
            "scale": self.scale,
            "R": self.R.tolist(),
            "t": self.t.tolist(),
            "camera_rmse": self.camera_rmse,
            "cameras": self.cameras,
        }

    def apply_points(self, X: np.ndarray) -> np.ndarray:
        return self.scale * np.asarray(X, float) @ self.R.T + self.t

    def apply_joint(self, j):
        if self.mode in ("none", "marker"):
            return j
        amount = j.amount * self.scale if j.type == "prismatic" else j.amount
        lower = j.lower * self.scale if j.type == "prismatic" else j.lower
        upper = j.upper * self.scale if j.type == "prismatic" else j.upper
        return replace(
            j,
            axis=self.R @ np.asarray(j.axis, float),
            pivot=self.apply_points(np.asarray(j.pivot, float)[None])[0],
            amount=amount,
            lower=lower,
            upper=upper,
        )

    def apply_mesh(self, mesh):
        if self.mode in ("none", "marker"):
            return mesh
        m = mesh.copy()
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.scale * self.R, self.t
        m.apply_transform(T)
        return m


def _cameras(capture_dir: Path) -> dict[str, np.ndarray]:
    """{"state/stem": camera centre [3]} from a capture in our format."""
    out = {}
    for s in STATE_NAMES:
        f = capture_dir / s / "cameras.json"
        if not f.is_file():
            continue
        recs = json.loads(f.read_text())
        recs = recs["views"] if isinstance(recs, dict) else recs
        for r in recs:
            V = np.asarray(r["world_to_camera"], float)
            out[f"{s}/{Path(r['file']).stem}"] = -V[:3, :3].T @ V[:3, 3]
    return out


def _pred_capture(out_dir: Path) -> Path | None:
    run = RunLayout(out_dir)
    pj = run.summary
    if pj.is_file():
        cap = json.loads(pj.read_text()).get("capture")
        if cap and Path(cap).is_dir():
            return Path(cap)
    if run.capture_dir.is_dir():
        return run.capture_dir
    return None


def alignment_for(out_dir: Path | str, gt_path: Path | str, mode: str = "auto") -> Alignment:
    """The alignment of a pipeline output to its ground truth.

    mode "auto": none for captures that are not posed by SfM; the marker's frame when the SfM
    capture has a marker; else the camera similarity. "none" and "cameras" force one.
    """
    from structuregs.sfm.frame import similarity

    if mode not in ("auto", "none", "cameras"):
        raise StructureGSError(f"--align must be auto, none or cameras, got {mode!r}")
    out_dir, gt_path = Path(out_dir), Path(gt_path)
    cap = _pred_capture(out_dir)
    frame = None
    if cap is not None and CaptureLayout(cap).sfm_report.is_file():
        frame = json.loads(CaptureLayout(cap).sfm_report.read_text()).get("frame", {}).get("source")
    if mode == "none" or (mode == "auto" and frame is None):
        return Alignment("none")
    if mode == "auto" and frame == "marker":
        return Alignment("marker")
    gt_dir = gt_path.parent if gt_path.is_file() else gt_path
    if cap is None:
        raise StructureGSError(
            f"{out_dir}: the capture of this run is not found (pipeline.json "
            "or OUT/capture), so its cameras cannot be aligned to the truth"
        )
    pred, true = _cameras(cap), _cameras(gt_dir)
    common = sorted(set(pred) & set(true))
    if len(common) < 3:
        raise StructureGSError(
            f"only {len(common)} photos of {cap} match cameras in {gt_dir} by state and name; "
            "the similarity alignment needs 3 (give the capture the truth was rendered with)"
        )
    P, Q = np.stack([pred[k] for k in common]), np.stack([true[k] for k in common])
    s, R, t = similarity(P, Q)
    rmse = float(np.sqrt(np.mean(np.sum((s * P @ R.T + t - Q) ** 2, axis=1))))
    return Alignment("cameras", s, R, t, rmse, len(common))
