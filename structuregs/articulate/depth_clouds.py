"""The capture's depth maps as point clouds: both states' depth pixels back-projected, merged
per state, thinned on a voxel grid and given normals and search trees (``DepthClouds``), with
the tests of which points a state's cameras see and which surfaces moved between the states.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from structuregs.model.init_points import unexplained

# the clouds' default voxel size, as a fraction of the object's diagonal
VOXEL_FRACTION = 1.0 / 250.0


@dataclass
class DepthClouds:
    """Both states' merged depth clouds, thinned, with normals and search trees."""

    points: tuple[np.ndarray, np.ndarray]  # [N_s, 3]
    normals: tuple[np.ndarray, np.ndarray]  # [N_s, 3]
    trees: tuple[cKDTree, cKDTree]
    voxel: float
    # per state, (K, world-to-camera, depth map) of the views the visibility test uses
    depth_views: tuple[list, list] | None = None
    # the normals face the cameras that saw their points (a thin plate's two faces have
    # opposite normals); else their signs are arbitrary
    oriented: bool = False
    _moved: tuple | None = None

    def normals_of(self, points: np.ndarray, state: int) -> np.ndarray:
        """[N, 3] the normals of the cloud points of ``state`` nearest ``points`` (the points
        themselves, for points taken from the cloud)."""
        if len(points) == 0:
            return np.zeros((0, 3))
        _, idx = self.trees[state].query(np.asarray(points, float), k=1)
        return self.normals[state][idx]

    def moved_surface(
        self, state: int, moved_voxels: float
    ) -> tuple[np.ndarray, np.ndarray, cKDTree]:
        """The points of ``state`` that the other state's cloud does not explain (farther than
        ``moved_voxels`` voxels from it), their normals and a search tree: what a moving part
        can land on. A surface present in both states is static, and a moved point carried onto
        it (a drawer's side wall pushed into the cabinet's own wall) is not a match."""
        if self._moved is None or self._moved[0] != moved_voxels:
            out = []
            for s in (0, 1):
                keep = unexplained(self.points[s], self.trees[1 - s], moved_voxels * self.voxel)
                pts = self.points[s][keep] if keep.any() else self.points[s][:1]
                nrm = self.normals[s][keep] if keep.any() else self.normals[s][:1]
                out.append((pts, nrm, cKDTree(pts)))
            self._moved = (moved_voxels, tuple(out))
        return self._moved[1][state]

    def seen(self, points: np.ndarray, state: int, tol: float) -> np.ndarray:
        """[N] bool: the points match a depth pixel (within ``tol`` along the ray) in at least
        one view of ``state``. A point hidden behind that state's surfaces in every view that
        sees its pixel is not seen, and cannot be matched against that state's cloud: the
        inside of a drawer carried back into its closed cabinet. All True without views."""
        return self._test(points, state, tol, hidden=False)

    def exposed(self, points: np.ndarray, state: int, tol: float) -> np.ndarray:
        """[N] bool: in at least one view of ``state`` the points are not behind the observed
        surface (in front of it, on it, or where the depth is unknown): a camera of that state
        would have seen them. All True without views."""
        return self._test(points, state, tol, hidden=True)

    def _test(self, points: np.ndarray, state: int, tol: float, hidden: bool) -> np.ndarray:
        if self.depth_views is None:
            return np.ones(len(points), dtype=bool)
        ok = np.zeros(len(points), dtype=bool)
        for K, w2c, depth in self.depth_views[state]:
            cam = points @ w2c[:3, :3].T + w2c[:3, 3]
            z = cam[:, 2]
            front = z > 1e-6
            pix = np.zeros((len(points), 2))
            pix[front] = (cam[front] @ K.T)[:, :2] / z[front, None]
            u = np.floor(pix[:, 0]).astype(np.int64)
            v = np.floor(pix[:, 1]).astype(np.int64)
            h, w = depth.shape
            inside = front & (u >= 0) & (u < w) & (v >= 0) & (v < h)
            d = np.zeros(len(points))
            d[inside] = depth[v[inside], u[inside]]
            if hidden:
                ok |= inside & ((d <= 0) | (z < d + tol))
            else:
                ok |= inside & (d > 0) & (np.abs(z - d) < tol)
        return ok


def has_depth(states: Sequence[Sequence]) -> bool:
    """Whether every view of every state has a depth map."""
    return all(len(views) > 0 and all(v.depth is not None for v in views) for views in states)


def _voxel_thin(points: np.ndarray, voxel: float, extra: np.ndarray | None = None):
    """One point (the mean) per occupied voxel; with ``extra`` [N, C] (per point values), the
    points and the voxels' mean of ``extra``."""
    keys = np.floor(points / voxel).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    values = points if extra is None else np.concatenate([points, extra], axis=1)
    sums = np.zeros((counts.size, values.shape[1]))
    np.add.at(sums, inverse, values)
    mean = sums / counts[:, None]
    return mean if extra is None else (mean[:, :3], mean[:, 3:])


def _pca_normals(points: np.ndarray, tree: cKDTree, k: int = 12) -> np.ndarray:
    """Unit normals from the smallest principal direction of each point's k neighbours."""
    k = min(k, len(points))
    _, idx = tree.query(points, k=k)
    nb = points[idx] - points[idx].mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    _, vecs = np.linalg.eigh(cov)
    return vecs[:, :, 0]


def depth_clouds(
    states: Sequence[Sequence],
    *,
    points_per_view: int,
    voxel_fraction: float,
    visibility_views: int,
    seed: int = 0,
) -> DepthClouds | None:
    """The two states' clouds from their views' depth maps (``None`` when a state has no depth
    pixel at all): at most ``points_per_view`` depth pixels per view, thinned on voxels of
    ``voxel_fraction`` of the object's diagonal, with ``visibility_views`` views per state
    (evenly spread) kept for the visibility test."""
    from structuregs.model.visual_hull import backproject_depth

    rng = np.random.default_rng(seed)
    raw, toward = [], []
    for views in states:
        chunks, dirs = [], []
        for v in views:
            p = backproject_depth(v)
            if len(p) > points_per_view:
                p = p[rng.choice(len(p), points_per_view, replace=False)]
            R, t = v.camera.viewmat[:3, :3], v.camera.viewmat[:3, 3]
            d = -R.T @ t - p  # towards the camera's center
            chunks.append(p)
            dirs.append(d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12))
        pts = np.concatenate(chunks) if chunks else np.zeros((0, 3))
        if len(pts) < 3:
            return None
        raw.append(pts)
        toward.append(np.concatenate(dirs))
    clouds = clouds_from_points(raw[0], raw[1], voxel_fraction, viewing=(toward[0], toward[1]))
    clouds.depth_views = tuple(  # type: ignore[assignment]
        [
            (v.camera.K, v.camera.viewmat, np.where(v.mask, v.depth, 0.0).astype(np.float32))
            for v in _spread(views, visibility_views)
        ]
        for views in states
    )
    return clouds


def _spread(items: Sequence, n: int) -> list:
    """At most ``n`` of ``items``, evenly spaced."""
    if len(items) <= n:
        return list(items)
    return [items[i] for i in np.linspace(0, len(items) - 1, n).round().astype(int)]


def _facing(normals: np.ndarray, toward: np.ndarray) -> np.ndarray:
    """``normals`` [N, 3] with their signs turned towards ``toward`` [N, 3]."""
    return normals * np.where(np.einsum("ij,ij->i", normals, toward) < 0, -1.0, 1.0)[:, None]


def clouds_from_points(
    points0: np.ndarray,
    points1: np.ndarray,
    voxel_fraction: float = VOXEL_FRACTION,
    viewing: tuple[np.ndarray, np.ndarray] | None = None,
) -> DepthClouds:
    """``DepthClouds`` of two states' raw points [N, 3] (voxel size: ``voxel_fraction`` of
    their joint extent's diagonal). ``viewing``: per state, each point's unit direction
    towards the camera that saw it [N, 3]; the normals are then turned to face it (on a voxel,
    the mean direction of its points), else their signs are arbitrary."""
    raw = (np.asarray(points0, float).reshape(-1, 3), np.asarray(points1, float).reshape(-1, 3))
    both = np.concatenate(raw)
    lo, hi = np.percentile(both, 1, axis=0), np.percentile(both, 99, axis=0)
    voxel = float(np.linalg.norm(hi - lo)) * voxel_fraction
    if viewing is None:
        pts = (_voxel_thin(raw[0], voxel), _voxel_thin(raw[1], voxel))
    else:
        thinned = [
            _voxel_thin(p, voxel, np.asarray(d, float).reshape(-1, 3))
            for p, d in zip(raw, viewing, strict=True)
        ]
        pts = (thinned[0][0], thinned[1][0])
    trees = (cKDTree(pts[0]), cKDTree(pts[1]))
    normals = (_pca_normals(pts[0], trees[0]), _pca_normals(pts[1], trees[1]))
    if viewing is not None:
        # each normal turned to the side its points were seen from
        normals = (_facing(normals[0], thinned[0][1]), _facing(normals[1], thinned[1][1]))
    return DepthClouds(
        points=pts,
        normals=normals,
        trees=trees,
        voxel=voxel,
        oriented=viewing is not None,
    )
