"""Synthetic two-state captures made of boxes, with exact masks (convex hull of the projected
corners of each box, unioned) and exact z-depth (ray/box slab intersection)."""

from __future__ import annotations

import numpy as np

from structuregs.capture.types import Camera, Capture, StateCapture, View
from structuregs.geometry import look_at
from structuregs.model.types import OrientedBox
from structuregs.model.visual_hull import convex_silhouette, pixel_rays


def sphere_cameras(
    n: int,
    target,
    radius: float,
    width: int = 64,
    height: int = 64,
    fov_deg: float = 45.0,
    seed: int = 0,
    polar_deg=(20.0, 85.0),
) -> list[Camera]:
    """n cameras on the upper part of a sphere (polar angles in ``polar_deg``, golden-angle spiral)."""
    f = 0.5 * width / np.tan(np.radians(fov_deg) / 2)
    K = np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1.0]])
    cams = []
    for i in range(n):
        polar = np.radians(polar_deg[0] + (polar_deg[1] - polar_deg[0]) * (i + 0.5) / n)
        az = i * 2.399963 + seed
        d = np.array([np.sin(polar) * np.cos(az), np.sin(polar) * np.sin(az), np.cos(polar)])
        cams.append(
            Camera(
                K=K,
                viewmat=look_at(np.asarray(target) + radius * d, target),
                width=width,
                height=height,
            )
        )
    return cams


def box_depth(boxes: list[OrientedBox], cam: Camera) -> np.ndarray:
    """Exact z-depth [H, W] of the union of boxes (0 = background)."""
    H, W = cam.height, cam.width
    ys, xs = np.mgrid[0:H, 0:W]
    pix = np.stack([xs.ravel() + 0.5, ys.ravel() + 0.5], 1)
    o, d = pixel_rays(cam, pix)
    best = np.full(len(pix), np.inf)
    for b in boxes:
        lo_ = (o - b.center) @ b.rotation  # ray in box frame
        dl = d @ b.rotation
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-b.half_extents - lo_) / dl
            t2 = (b.half_extents - lo_) / dl
        tn = np.nanmax(np.minimum(t1, t2), axis=1)
        tf = np.nanmin(np.maximum(t1, t2), axis=1)
        hit = (tn <= tf) & (tf > 0)
        best = np.where(hit & (tn < best), tn, best)
    z = best * (d @ cam.viewmat[2, :3])  # distance along the ray -> camera z
    z[~np.isfinite(z)] = 0.0
    return z.reshape(H, W).astype(np.float32)


def box_state(
    name: str, boxes: list[OrientedBox], cams: list[Camera], depth: bool = False
) -> StateCapture:
    views = []
    for i, cam in enumerate(cams):
        mask = np.zeros((cam.height, cam.width), bool)
        for b in boxes:
            mask |= convex_silhouette(b.corners(), cam)
        views.append(
            View(
                name=f"{i:04d}",
                rgb=np.zeros((cam.height, cam.width, 3), np.uint8),
                mask=mask,
                camera=cam,
                depth=box_depth(boxes, cam) if depth else None,
            )
        )
    return StateCapture(name=name, views=views)


def box_capture(
    state0: list[OrientedBox],
    state1: list[OrientedBox],
    n_views: int = 16,
    size: int = 64,
    depth: bool = False,
    seed: int = 0,
) -> Capture:
    pts = np.concatenate([b.corners() for b in state0 + state1])
    center = 0.5 * (pts.min(0) + pts.max(0))
    radius = 3.0 * np.linalg.norm(pts.max(0) - pts.min(0)) / 2
    cams0 = sphere_cameras(n_views, center, radius, size, size, seed=seed)
    cams1 = sphere_cameras(n_views, center, radius, size, size, seed=seed + 1)  # other photos
    return Capture(
        states=(box_state("start", state0, cams0, depth), box_state("end", state1, cams1, depth))
    )


def aabb(lo, hi) -> OrientedBox:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return OrientedBox(center=(lo + hi) / 2, rotation=np.eye(3), half_extents=(hi - lo) / 2)


def moved(box: OrientedBox, R: np.ndarray, t: np.ndarray) -> OrientedBox:
    return OrientedBox(
        center=R @ box.center + t, rotation=R @ box.rotation, half_extents=box.half_extents.copy()
    )


# a cabinet with a drawer hidden inside at state 0 and pulled out by 0.2 m along -y at state 1
CABINET = aabb((-0.2, -0.175, 0.0), (0.2, 0.175, 0.3))
DRAWER = aabb((-0.18, -0.175, 0.02), (0.18, 0.15, 0.27))
DRAWER_TRAVEL = np.array([0.0, -0.2, 0.0])


def drawer_capture(**kw) -> Capture:
    return box_capture([CABINET, DRAWER], [CABINET, moved(DRAWER, np.eye(3), DRAWER_TRAVEL)], **kw)
