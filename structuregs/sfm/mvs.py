"""Depth maps from posed photos: plane-sweep multi-view stereo on the CPU.

The visual hull of a few dozen photos fills every concavity the masks cannot see into (the
wedge between an opened door and the cabinet, the space under a pulled-out drawer), which merges
neighbouring moving parts in the initialization. Depth maps of the real surfaces do not, and with
them the initialization uses the ``hull+depth`` point source that rendered captures use.

For each photo (the reference) the stage takes a few neighbours of the same state whose viewing
directions onto the object differ by a few to a few tens of degrees, and sweeps fronto-parallel
planes through the object's depth range (uniform in inverse depth). For every plane each neighbour
is warped onto the reference by the plane's homography ``K_n (R + t n^T / d) K_r^-1``, and the
zero-mean normalized cross-correlation (NCC) of a small window scores the match; the cost of a
depth is the mean of the best half of the neighbours' costs, so a neighbour that does not see the
point (occlusion) does not veto it. The best plane, refined by a parabola through its neighbours,
is kept where the match is good (NCC), the window is textured and the minimum is unique.

Then a geometric consistency filter (as in COLMAP's fusion): a reference depth survives only where
at least ``min_consistent`` neighbours' depth maps put the same surface point within
``consistency_rel`` of the depth. What is left is sparse on untextured surfaces and dense on
textured ones; 0 marks "unknown", as in our depth maps.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from structuregs.capture.types import View

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MvsConfig:
    """Settings of the plane sweep (defaults measured on 480x360 test-bed photos)."""

    neighbours: int = 4
    """neighbour photos per reference photo (same state)"""
    planes: int = 64
    """depth planes through the object's depth range (uniform in inverse depth)"""
    window: int = 7
    """NCC window side (pixels)"""
    min_angle_deg: float = 4.0
    max_angle_deg: float = 45.0
    """neighbours see the object's centre from directions this far from the reference's"""
    min_ncc: float = 0.5
    """best plane's aggregated NCC at least this"""
    min_texture: float = 2.0
    """grey-level standard deviation in the window at least this (0-255 scale)"""
    uniqueness: float = 0.9
    """best cost below this fraction of the best cost two or more planes away"""
    consistency_rel: float = 0.01
    """neighbour's depth agrees within this fraction of the depth"""
    min_consistent: int = 2
    """neighbours whose depth must agree"""
    mask_erode: int = 2
    """pixels: depth only well inside the mask (silhouette edges mix object and background)"""


def _centre(view: View) -> np.ndarray:
    V = view.camera.viewmat
    return -V[:3, :3].T @ V[:3, 3]


def select_neighbours(
    views: Sequence[View], target: np.ndarray, k: int, min_angle_deg: float, max_angle_deg: float
) -> list[list[int]]:
    """For each view, up to ``k`` other views whose direction to ``target`` is between the two
    angles from its own, closest to a moderate baseline first (a quarter of the way from the
    smallest to the largest angle allowed)."""
    dirs = np.array([_centre(v) - target for v in views])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    ang = np.degrees(np.arccos(np.clip(dirs @ dirs.T, -1.0, 1.0)))
    ideal = min_angle_deg + 0.25 * (max_angle_deg - min_angle_deg)
    out = []
    for i in range(len(views)):
        ok = [
            j for j in range(len(views)) if j != i and min_angle_deg <= ang[i, j] <= max_angle_deg
        ]
        ok.sort(key=lambda j: (abs(ang[i, j] - ideal), j))
        out.append(ok[:k])
    return out


def _depth_range(view: View, points: np.ndarray) -> tuple[float, float] | None:
    """The sweep's depth range for one view: the z-depths of the object's points that project into
    its mask (all points in front of it if fewer than 8 do), widened by 15 %."""
    V, K = view.camera.viewmat, view.camera.K
    c = points @ V[:3, :3].T + V[:3, 3]
    front = c[:, 2] > 1e-6
    if front.sum() < 2:
        return None
    c = c[front]
    uv = (c @ K.T)[:, :2] / c[:, 2:3]
    u, v = np.floor(uv[:, 0]).astype(int), np.floor(uv[:, 1]).astype(int)
    h, w = view.mask.shape
    inside = (u >= 0) & (v >= 0) & (u < w) & (v < h)
    inside[inside] = view.mask[v[inside], u[inside]]
    z = c[inside, 2] if inside.sum() >= 8 else c[:, 2]
    near, far = np.percentile(z, [2, 98])
    return float(near) * 0.85, max(float(far) * 1.15, float(near) * 0.85 * 1.01)


def _gray(view: View) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(view.rgb), cv2.COLOR_RGB2GRAY).astype(np.float32)


def _stats(img: np.ndarray, win: int) -> tuple[np.ndarray, np.ndarray]:
    m = cv2.boxFilter(img, -1, (win, win))
    v = cv2.boxFilter(cv2.multiply(img, img), -1, (win, win)) - cv2.multiply(m, m)
    return m, cv2.sqrt(cv2.max(v, 0.0))


def plane_sweep(
    ref: View, nbrs: Sequence[View], near: float, far: float, cfg: MvsConfig = MvsConfig()
) -> tuple[np.ndarray, np.ndarray]:
    """Depth [H, W] (0 = no reliable match) and the aggregated NCC [H, W] of one reference view.

    Only the mask's bounding box (plus the window) is swept."""
    H, W = ref.rgb.shape[:2]
    depth_full = np.zeros((H, W), np.float32)
    score_full = np.zeros((H, W), np.float32)
    mask: np.ndarray = ref.mask.astype(np.uint8)
    if cfg.mask_erode > 0:
        mask = cv2.erode(mask, np.ones((2 * cfg.mask_erode + 1,) * 2, np.uint8))
    if not mask.any():
        return depth_full, score_full
    win = cfg.window
    x0, y0, bw, bh = cv2.boundingRect(mask)
    x0, y0 = max(x0 - win, 0), max(y0 - win, 0)
    x1, y1 = min(x0 + bw + 2 * win, W), min(y0 + bh + 2 * win, H)
    w, h = x1 - x0, y1 - y0
    g_ref = _gray(ref)[y0:y1, x0:x1].copy()
    m_r, s_r = _stats(g_ref, win)
    Kr_inv = np.linalg.inv(ref.camera.K)
    Vr = ref.camera.viewmat
    inv_d = np.linspace(1.0 / near, 1.0 / far, cfg.planes)
    n_half = max(1, (len(nbrs) + 1) // 2)
    cost = np.empty((cfg.planes, h, w), np.float32)
    # K puts pixel centres at +0.5, OpenCV's warps at integer indices; the crop shifts the reference
    S_ref, S_inv = np.eye(3), np.eye(3)
    S_ref[:2, 2], S_inv[:2, 2] = (x0 + 0.5, y0 + 0.5), -0.5
    warped = []
    for nb in nbrs:
        rel = nb.camera.viewmat @ np.linalg.inv(Vr)
        warped.append((_gray(nb), nb.camera.K, rel[:3, :3], rel[:3, 3]))
    normal = np.array([0.0, 0.0, 1.0])
    per = np.empty((len(nbrs), h, w), np.float32)
    ones = np.ones((H, W), np.uint8)
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    box = (win, win)
    for p, idp in enumerate(inv_d):
        for n, (g_n, Kn, R, t) in enumerate(warped):
            Hm = S_inv @ Kn @ (R + np.outer(t, normal) * idp) @ Kr_inv @ S_ref
            wn = cv2.warpPerspective(
                g_n, Hm, (w, h), flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=0
            )
            valid = cv2.warpPerspective(
                ones,
                Hm,
                (w, h),
                flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=0,
            )
            m_n = cv2.boxFilter(wn, -1, box)
            s_n = cv2.sqrt(
                cv2.max(cv2.boxFilter(cv2.multiply(wn, wn), -1, box) - cv2.multiply(m_n, m_n), 0.0)
            )
            cov = cv2.boxFilter(cv2.multiply(g_ref, wn), -1, box) - cv2.multiply(m_r, m_n)
            c = 1.0 - cv2.divide(cov, cv2.max(cv2.multiply(s_r, s_n), 1e-3))
            bad = (valid == 0) | (s_n < cfg.min_texture)
            c[bad] = 2.0
            per[n] = c
        if n_half == 1:
            cost[p] = per.min(0)
        else:
            cost[p] = np.partition(per, n_half - 1, axis=0)[:n_half].mean(0)
    np.clip(cost, 0.0, 2.0, out=cost)
    best = np.argmin(cost, axis=0)
    rows, cols = np.indices((h, w))
    c0 = cost[best, rows, cols]
    # uniqueness: the best cost two or more planes away
    lo_i, hi_i = np.maximum(best - 1, 0), np.minimum(best + 1, cfg.planes - 1)
    masked = cost.copy()
    masked[lo_i, rows, cols] = np.inf
    masked[best, rows, cols] = np.inf
    masked[hi_i, rows, cols] = np.inf
    far_cost = masked.min(0)
    # parabola through the neighbours of the best plane, in inverse depth
    b = np.clip(best, 1, cfg.planes - 2)
    cm, cc, cp = cost[b - 1, rows, cols], cost[b, rows, cols], cost[b + 1, rows, cols]
    den = cm - 2 * cc + cp
    off = np.clip(np.where(den > 1e-6, 0.5 * (cm - cp) / np.maximum(den, 1e-6), 0.0), -0.5, 0.5)
    idp = inv_d[b] + off * (inv_d[1] - inv_d[0])
    depth = np.where(idp > 0, 1.0 / np.maximum(idp, 1e-9), 0.0).astype(np.float32)
    good = (mask[y0:y1, x0:x1] > 0) & (s_r >= cfg.min_texture) & (1.0 - c0 >= cfg.min_ncc)
    good &= (c0 <= cfg.uniqueness * far_cost) & (best > 0) & (best < cfg.planes - 1)
    depth[~good] = 0.0
    depth_full[y0:y1, x0:x1] = depth
    score_full[y0:y1, x0:x1] = 1.0 - c0
    return depth_full, score_full


def _backproject(view: View, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    v, u = np.nonzero(depth > 0)
    z = depth[v, u].astype(np.float64)
    pix = np.stack([u + 0.5, v + 0.5, np.ones_like(z)], 1)  # K's pixel centres are at +0.5
    cam = (pix @ np.linalg.inv(view.camera.K).T) * z[:, None]
    V = view.camera.viewmat
    world = (cam - V[:3, 3]) @ V[:3, :3]
    return np.stack([v, u], 1), world


def consistency_filter(
    views: Sequence[View],
    depths: list[np.ndarray],
    nbrs: list[list[int]],
    cfg: MvsConfig = MvsConfig(),
) -> list[np.ndarray]:
    """Keep a depth where at least ``cfg.min_consistent`` neighbours' depth maps agree."""
    out = []
    for i, view in enumerate(views):
        d = depths[i]
        vu, X = _backproject(view, d)
        agree = np.zeros(len(X), np.int32)
        for j in nbrs[i]:
            nb, dn = views[j], depths[j]
            V = nb.camera.viewmat
            c = X @ V[:3, :3].T + V[:3, 3]
            z = c[:, 2]
            p = c @ nb.camera.K.T
            with np.errstate(divide="ignore", invalid="ignore"):
                u = np.floor(p[:, 0] / z).astype(np.int64, copy=False)
                v = np.floor(p[:, 1] / z).astype(np.int64, copy=False)
            inside = (z > 0) & (u >= 0) & (v >= 0) & (u < dn.shape[1]) & (v < dn.shape[0])
            zn = np.zeros(len(X))
            zn[inside] = dn[v[inside], u[inside]]
            agree += (zn > 0) & (np.abs(zn - z) <= cfg.consistency_rel * z)
        keep = np.zeros_like(d)
        ok = agree >= min(cfg.min_consistent, len(nbrs[i]))
        keep[vu[ok, 0], vu[ok, 1]] = d[vu[ok, 0], vu[ok, 1]]
        out.append(keep)
    return out


def depth_maps(
    views: Sequence[View],
    points: np.ndarray,
    cfg: MvsConfig = MvsConfig(),
    tick: Callable[[int, int], None] | None = None,
) -> list[np.ndarray]:
    """Depth maps (float32, meters, 0 = unknown) for the views of one state, inside their masks.

    ``points``: [N, 3] points of the object in the world frame (its SfM points, or its box's
    corners): they set each view's depth range and the centre the neighbours are chosen around.
    ``tick(done, total)`` is called after each view's sweep (progress).
    """
    points = np.asarray(points, float).reshape(-1, 3)
    nbrs = select_neighbours(
        views, np.median(points, axis=0), cfg.neighbours, cfg.min_angle_deg, cfg.max_angle_deg
    )
    raw = []
    for i, view in enumerate(views):
        rng = _depth_range(view, points) if nbrs[i] and view.mask.any() else None
        if rng is None:
            raw.append(np.zeros(view.rgb.shape[:2], np.float32))
        else:
            raw.append(plane_sweep(view, [views[j] for j in nbrs[i]], rng[0], rng[1], cfg)[0])
        if tick is not None:
            tick(i + 1, len(views))
    return consistency_filter(views, raw, nbrs, cfg)
