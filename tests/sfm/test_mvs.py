"""Plane-sweep stereo (structuregs.sfm.mvs) on exactly known scenes: a textured floor seen by
tilted cameras, rendered by the plane's homography, with its true depth in closed form."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from structuregs.capture.types import Camera, View
from structuregs.sfm.mvs import MvsConfig, consistency_filter, depth_maps, select_neighbours

W, H, F = 160, 120, 150.0
K = np.array([[F, 0, W / 2], [0, F, H / 2], [0, 0, 1.0]])
TEX = 512  # texture pixels over the square [-1, 1]^2 of the plane z = 0


def _texture(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    noise = rng.uniform(0, 255, (TEX // 4, TEX // 4, 3)).astype(np.float32)
    tex = cv2.resize(noise, (TEX, TEX), interpolation=cv2.INTER_CUBIC)
    return np.clip(tex, 0, 255).astype(np.uint8)


def _camera(centre: np.ndarray) -> np.ndarray:
    """World-to-camera (OpenCV: x right, y down, z forward) looking at the origin."""
    z = -centre  # looking at the origin
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-6 else np.array([1.0, 0, 0])
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    V = np.eye(4)
    V[:3, :3], V[:3, 3] = R, -R @ centre
    return V


def _view(name: str, V: np.ndarray, tex: np.ndarray) -> tuple[View, np.ndarray]:
    # texture pixel (i + 0.5, j + 0.5) -> plane point (x, y, 0) -> image (K's centres at +0.5)
    T = np.array([[2.0 / TEX, 0, -1.0], [0, 2.0 / TEX, -1.0], [0, 0, 1]])
    S = np.array([[1, 0, 0.5], [0, 1, 0.5], [0, 0, 1.0]])
    Hp = K @ np.column_stack([V[:3, 0], V[:3, 1], V[:3, 3]]) @ T @ S
    Hi = np.linalg.inv(S) @ Hp  # to OpenCV's integer pixel centres
    rgb = cv2.warpPerspective(
        tex, Hi, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT
    )
    inside = (
        cv2.warpPerspective(np.ones((TEX, TEX), np.uint8), Hi, (W, H), flags=cv2.INTER_NEAREST) > 0
    )
    # true z-depth: the pixel's ray meets z = 0
    v, u = np.indices((H, W))
    rays = np.stack([u + 0.5, v + 0.5, np.ones_like(u, float)], -1) @ np.linalg.inv(K).T
    R, C = V[:3, :3], -V[:3, :3].T @ V[:3, 3]
    d_world = rays @ R  # R^T ray
    depth = (-C[2] / d_world[..., 2]).astype(np.float32)
    return View(name, rgb, inside, Camera(K=K, viewmat=V, width=W, height=H)), np.where(
        inside, depth, 0
    )


@pytest.fixture(scope="module")
def floor_scene():
    tex = _texture()
    out = []
    for i, a in enumerate(np.radians([-20, -10, 0, 10, 20])):
        centre = np.array([1.2 * np.sin(a), -1.2 * np.cos(a), 1.5])
        out.append(_view(f"{i:02d}", _camera(centre), tex))
    views, truth = zip(*out)
    return list(views), list(truth)


BOX = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-0.3, 0.3)])


def test_depth_of_a_textured_plane_is_millimetre_right(floor_scene):
    views, truth = floor_scene
    depths = depth_maps(views, BOX, MvsConfig(planes=48))
    for d, t, v in zip(depths, truth, views):
        ok = d > 0
        assert ok.sum() > 0.5 * v.mask.sum()  # most of a textured surface gets a depth
        rel = np.abs(d[ok] - t[ok]) / t[ok]
        assert np.median(rel) < 0.003 and np.mean(rel < 0.01) > 0.95
        assert not (ok & ~v.mask).any()  # nothing outside the mask


def test_untextured_surface_gets_no_depth(floor_scene):
    views, _ = floor_scene
    flat = [View(v.name, np.full_like(v.rgb, 128), v.mask, v.camera) for v in views]
    depths = depth_maps(flat, BOX, MvsConfig(planes=24))
    assert all((d > 0).sum() == 0 for d in depths)


def test_consistency_filter_drops_a_wrong_depth_map(floor_scene):
    views, truth = floor_scene
    nbrs = [[j for j in range(len(views)) if j != i] for i in range(len(views))]
    wrong = [t.copy() for t in truth]
    wrong[2] = np.where(truth[2] > 0, truth[2] * 1.1, 0).astype(np.float32)  # 10% too far
    kept = consistency_filter(views, wrong, nbrs, MvsConfig(min_consistent=2))
    assert (kept[2] > 0).sum() == 0  # no other view agrees with it
    # the others still agree among themselves
    assert (kept[0] > 0).sum() > 0.8 * (truth[0] > 0).sum()


def test_neighbours_are_within_the_angle_band(floor_scene):
    views, _ = floor_scene
    # seen from the target, 10 deg of azimuth at this elevation are 6.2 deg apart, 20 deg 12.4 deg
    nb = select_neighbours(views, np.zeros(3), 2, min_angle_deg=4, max_angle_deg=9)
    assert sorted(nb[2]) == [1, 3]
    assert nb[0] == [1]  # the only view 4-9 deg from the first


def test_too_sparse_depth_is_not_used(floor_scene):
    """A capture whose photos give stereo nothing (no texture) keeps no depth maps, so the
    initialization falls back to the visual hull instead of failing on empty depth."""
    from types import SimpleNamespace

    from structuregs.capture.types import StateCapture
    from structuregs.sfm.capture_build import add_depth
    from structuregs.sfm.config import SfmConfig

    views, _ = floor_scene
    textured = StateCapture("start", [View(v.name, v.rgb, v.mask, v.camera) for v in views])
    flat = StateCapture(
        "end", [View(v.name, np.full_like(v.rgb, 128), v.mask, v.camera) for v in views]
    )
    regions = {
        "start": SimpleNamespace(point_index=np.arange(8)),
        "end": SimpleNamespace(point_index=np.arange(8)),
    }
    rep = add_depth([textured, flat], regions, BOX, SfmConfig(progress=False))
    assert rep["mask_coverage"]["start"] > 0.5 and rep["mask_coverage"]["end"] == 0.0
    assert rep["used"] is False
    assert all(v.depth is None for st in (textured, flat) for v in st.views)
    # textured in both states: kept
    again = StateCapture("end", [View(v.name, v.rgb, v.mask, v.camera) for v in views])
    first = StateCapture("start", [View(v.name, v.rgb, v.mask, v.camera) for v in views])
    rep = add_depth([first, again], regions, BOX, SfmConfig(progress=False))
    assert rep["used"] is True and all(v.depth is not None for v in again.views)
