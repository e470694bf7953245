"""SfM-like points for rendered captures: depth samples of each state (subsampled, with noise),
then the depth maps dropped, so the init sees what a COLMAP capture without depth gives it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import trimesh

from structuregs.capture.types import Capture, StateCapture
from structuregs.model.types import OrientedBox
from structuregs.model.visual_hull import backproject_depth


def with_sfm_points(cap: Capture, n: int = 3000, noise: float = 0.002, seed: int = 0) -> Capture:
    """``cap`` (views with depth) -> the same capture without depth maps, each state with ``n``
    points sampled from its depth maps plus Gaussian noise of ``noise`` m, coloured from the
    images."""
    rng = np.random.default_rng(seed)
    states = []
    for st in cap.states:
        p, c = zip(*(backproject_depth(v, with_colors=True) for v in st.views))
        p, c = np.concatenate(p), np.concatenate(c)
        sel = rng.choice(len(p), size=min(n, len(p)), replace=False)
        pts = p[sel] + rng.normal(0.0, noise, size=(len(sel), 3))
        views = [replace(v, depth=None) for v in st.views]
        states.append(
            StateCapture(
                st.name, views, points=pts, point_colors=np.round(c[sel] * 255).astype(np.uint8)
            )
        )
    return replace(cap, states=(states[0], states[1]))


def gt_part_state1(cap: Capture, name: str, samples: int = 4000) -> np.ndarray:
    """Surface samples of GT part ``name`` moved to state 1 [samples, 3]."""
    from scipy.spatial.transform import Rotation

    part = next(p for p in cap.gt.parts if p.name == name)
    joint = cap.gt.joint(part.joint)
    v = np.asarray(
        trimesh.sample.sample_surface(trimesh.load(part.mesh, force="mesh"), samples, seed=0)[0]
    )
    if joint.type == "prismatic":
        return v + joint.amount * joint.axis
    R = Rotation.from_rotvec(joint.amount * joint.axis).as_matrix()
    return (v - joint.pivot) @ R.T + joint.pivot


def box_iou(a: OrientedBox, b: OrientedBox, n: int = 20000, seed: int = 0) -> float:
    """Monte-Carlo IoU of two oriented boxes (uniform samples in each)."""
    rng = np.random.default_rng(seed)

    def samples(box):
        u = rng.uniform(-1, 1, size=(n, 3)) * box.half_extents
        return u @ box.rotation.T + box.center

    va, vb = (float(np.prod(2 * x.half_extents)) for x in (a, b))
    inter = 0.5 * (va * b.contains(samples(a)).mean() + vb * a.contains(samples(b)).mean())
    return float(inter / (va + vb - inter))


def aabb_box(points: np.ndarray) -> OrientedBox:
    lo, hi = points.min(0), points.max(0)
    return OrientedBox(center=(lo + hi) / 2, rotation=np.eye(3), half_extents=(hi - lo) / 2)
