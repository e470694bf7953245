"""Oracle fits: a FitResult built from a rendered capture's ground truth (no training).

Per ground-truth part (gt.json parts -> gt_meshes, world frame, state 0): Gaussians sampled on
the mesh surface (flat discs in the face plane, opacity 0.95, SH degree 0 colors read from the
rendered images where the part is visible, else a constant), the box = the oriented bounding
box of the mesh, T1 = the GT joint's motion (``structuregs.articulate.joint_motion``). The base
part comes first and the names are the GT part names, so everything after ``fit`` can be
checked against the ground truth with training quality out of the picture.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from structuregs.articulate import joint_motion
from structuregs.capture.types import Capture
from structuregs.mesh.synthetic import SH_C0, gaussians_on_mesh
from structuregs.model.types import FitResult, FittedPart, OrientedBox, RigidMotion

OPACITY = 0.95


def obb_of(mesh: trimesh.Trimesh) -> OrientedBox:
    """Oriented bounding box of ``mesh`` (trimesh's minimum-volume OBB)."""
    to_origin, extents = trimesh.bounds.oriented_bounds(mesh)
    pose = np.linalg.inv(to_origin)
    R = pose[:3, :3]
    if np.linalg.det(R) < 0:  # keep a proper rotation (flip one axis; the box is symmetric)
        R = R.copy()
        R[:, 2] *= -1
    return OrientedBox(center=pose[:3, 3].copy(), rotation=R, half_extents=np.asarray(extents) / 2)


def _colors_from_images(
    capture: Capture, means: np.ndarray, label: int, fallback: np.ndarray
) -> np.ndarray:  # [N, 3] in [0, 1]
    """Mean color of each point over the state-0 views whose GT part label at its pixel is the
    point's part (a cheap visibility test); ``fallback`` where no view sees it."""
    acc = np.zeros((len(means), 3))
    cnt = np.zeros(len(means))
    for v in capture.start.views:
        if v.part_labels is None:
            continue
        pix, z = v.camera.project(means)
        ij = np.floor(pix).astype(int)
        ok = (
            (z > 0)
            & (ij[:, 0] >= 0)
            & (ij[:, 1] >= 0)
            & (ij[:, 0] < v.width)
            & (ij[:, 1] < v.height)
        )
        idx = np.nonzero(ok)[0]
        lab = v.part_labels[ij[idx, 1], ij[idx, 0]]
        idx = idx[lab == label]
        acc[idx] += v.rgb[ij[idx, 1], ij[idx, 0]].astype(np.float64) / 255.0
        cnt[idx] += 1
    out = np.tile(np.asarray(fallback, float), (len(means), 1))
    seen = cnt > 0
    out[seen] = acc[seen] / cnt[seen, None]
    return out


def oracle_fit(
    capture: Capture, gaussians_per_part: int = 3000, seed: int = 0, tangent_scale: float = 0.6
) -> FitResult:
    """FitResult from ``capture.gt`` (see module doc). Part ids follow gt.json's part order
    (the renderer puts the base first); label k + 1 in the part-label images is part k."""
    gt = capture.gt
    assert gt is not None, "the capture has no gt.json"
    parts = []
    order = sorted(range(len(gt.parts)), key=lambda k: gt.parts[k].movable)  # base first
    for pid, k in enumerate(order):
        p = gt.parts[k]
        mesh = trimesh.load(p.mesh, force="mesh", process=True)
        g = gaussians_on_mesh(
            mesh, gaussians_per_part, seed=seed + pid, opacity=OPACITY, tangent_scale=tangent_scale
        )
        rgb = _colors_from_images(capture, g.means, k + 1, fallback=np.array([0.6, 0.6, 0.6]))
        g.sh[:, 0] = (rgb - 0.5) / SH_C0
        if p.movable:
            j = gt.joint(p.joint)
            motion = joint_motion(j.type, j.axis, j.pivot, j.amount)
        else:
            motion = RigidMotion.identity()
        parts.append(
            FittedPart(
                id=pid,
                name=p.name,
                is_base=not p.movable,
                box=obb_of(mesh),
                motion=motion,
                gaussians=g,
            )
        )
    root = str(Path(capture.root).resolve()) if capture.root is not None else None
    return FitResult(parts=parts, capture_path=root)
