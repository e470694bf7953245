"""Oriented boxes fitted to point clusters: minimum-volume, gravity-aligned or principal axes."""

from __future__ import annotations

import itertools

import numpy as np

from structuregs.errors import FitError
from structuregs.model.types import OrientedBox


def _signed_permutations() -> list[np.ndarray]:
    mats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((-1.0, 1.0), repeat=3):
            P = np.zeros((3, 3))
            P[list(perm), range(3)] = signs
            if np.linalg.det(P) > 0:
                mats.append(P)
    return mats


_PROPER_PERMS = _signed_permutations()  # the 24 rotations of the cube


def canonicalize_box(box: OrientedBox) -> OrientedBox:
    """Same box, axes relabelled/flipped (one of the cube's 24 rotations) to be closest to the
    world axes (max trace of the rotation); makes fitted boxes deterministic and readable."""
    best = max(_PROPER_PERMS, key=lambda P: np.trace(box.rotation @ P))
    R = box.rotation @ best
    h = np.abs(best.T) @ box.half_extents
    return OrientedBox(center=box.center.copy(), rotation=R, half_extents=h)


def _trimesh_rotation(points: np.ndarray, normal=None) -> np.ndarray | None:
    """Axes of trimesh's minimum-volume oriented box ([3, 3], columns), None on degenerate input."""
    if len(points) < 4:
        return None
    try:
        import trimesh

        to_origin, _ = trimesh.bounds.oriented_bounds(points, normal=normal)
    except Exception:  # noqa: BLE001 - qhull on coplanar/collinear input
        return None
    return np.linalg.inv(to_origin)[:3, :3]


def _pca_rotation(points: np.ndarray) -> np.ndarray:
    if len(points) < 2:
        return np.eye(3)
    _, _, Vt = np.linalg.svd(points - points.mean(0), full_matrices=False)
    R = np.eye(3)
    R[:, : Vt.shape[0]] = Vt.T
    return R


def _box_with_axes(points: np.ndarray, R: np.ndarray, pad: float) -> OrientedBox:
    U, _, Vt = np.linalg.svd(R)
    R = U @ Vt
    if np.linalg.det(R) < 0:
        R[:, 2] *= -1
    local = points @ R
    lo, hi = local.min(0), local.max(0)
    return OrientedBox(
        center=R @ (0.5 * (lo + hi)),
        rotation=R,
        half_extents=np.maximum(0.5 * (hi - lo) + pad, 1e-6),
    )


def _volume(box: OrientedBox) -> float:
    return float(np.prod(2 * box.half_extents))


UPRIGHT_RATIO = (
    1.25  # "auto" prefers a gravity-aligned box unless a tilted one is this much tighter
)


def fit_box(points: np.ndarray, pad: float = 0.0, method: str = "auto") -> OrientedBox:
    """Oriented box enclosing points [N, 3], half-extents grown by ``pad`` (e.g. half a voxel, since
    hull points are voxel centers).

    ``method``: "obb" (trimesh's minimum-volume oriented bounds, PCA on degenerate input);
    "upright" (one box axis along world z, minimum-area rectangle in x-y); "pca" (principal axes);
    "auto" (default): the upright box unless the free one has less than 1 / UPRIGHT_RATIO of its
    volume. Visual hulls from upper-hemisphere cameras grow skewed "shadow" volume under
    overhangs (e.g. below a pulled-out drawer), which tilts a free minimum-volume box; world z-up
    objects have mostly gravity-aligned parts, while a genuinely tilted part (an opened lid) is
    much tighter in its own frame and still gets a tilted box.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise FitError(f"cannot fit a box to points of shape {points.shape}")
    if method not in ("auto", "obb", "upright", "pca"):
        raise ValueError(
            f"box fit method must be 'auto', 'obb', 'upright' or 'pca', got {method!r}"
        )
    candidates = []
    if method in ("auto", "obb"):
        R = _trimesh_rotation(points)
        candidates.append(_box_with_axes(points, _pca_rotation(points) if R is None else R, pad))
    if method in ("auto", "upright"):
        R = _trimesh_rotation(points, normal=[0.0, 0.0, 1.0])
        if R is None:
            R = np.eye(3)
        up = _box_with_axes(points, R, pad)
        if method == "upright" or _volume(up) <= UPRIGHT_RATIO * _volume(candidates[0]):
            candidates = [up]
    if method == "pca":
        candidates.append(_box_with_axes(points, _pca_rotation(points), pad))
    return canonicalize_box(candidates[0])


def boxes_to_tensors(boxes: list[OrientedBox], dtype=None, device=None):
    """Boxes -> (scale [K, 3] half-extents, R0 [K, 3, 3], t0 [K, 3]) torch tensors (T0 of each part)."""
    import torch

    dtype = dtype or torch.float32
    s = torch.tensor(np.stack([b.half_extents for b in boxes]), dtype=dtype, device=device)
    R = torch.tensor(np.stack([b.rotation for b in boxes]), dtype=dtype, device=device)
    t = torch.tensor(np.stack([b.center for b in boxes]), dtype=dtype, device=device)
    return s, R, t
