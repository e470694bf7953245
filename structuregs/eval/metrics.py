"""The paper's metrics as plain functions (definitions in docs/metrics.md).

Kinematics follow PARIS's code (3dlg-hcvc/paris, ``systems/criterions.py``): axis angle error
is sign-invariant, pivot error is the distance between the two axis lines, revolute motion
error is the geodesic distance between the two rotations, prismatic motion error is the norm of
the difference of the two translation vectors. Chamfer follows PARIS's ``utils/chamfer.py``
(pytorch3d ``chamfer_distance`` defaults: squared Euclidean nearest-neighbour distances, mean
per direction, the two directions summed) unless ``mode="l1"`` is asked for.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from structuregs.geometry import axis_angle_matrix, geodesic_angle

ChamferMode = Literal["paris", "l1"]
# Two axis directions closer than this (|d1 x d2| for unit vectors, i.e. ~1e-4 deg) are
# treated as parallel; the skew-line formula divides by |d1 x d2| and loses all precision there.
PARALLEL_EPS = 2e-6
# SSIM's Gaussian window reaches this many sigmas (11 taps at sigma 1.5; scikit-image's default).
SSIM_TRUNCATE = 3.5


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(v))
    if not (math.isfinite(n) and n > 0):
        raise ValueError(f"{what} must be a finite non-zero 3-vector, got {v.tolist()}")
    return v / n


def axis_angle_error_deg(pred_axis: np.ndarray, gt_axis: np.ndarray) -> float:
    """Angle between the two axis directions in degrees, sign-invariant: in [0, 90].

    PARIS: ``rad2deg(acos(|<a, b>| / (|a| |b|)))``.
    """
    a, b = _unit(pred_axis, "predicted axis"), _unit(gt_axis, "ground-truth axis")
    c = min(1.0, abs(float(a @ b)))
    # acos is ill-conditioned near 1; atan2 of |cross| and |dot| is exact for tiny angles
    return math.degrees(math.atan2(float(np.linalg.norm(np.cross(a, b))), c))


def line_distance(o1: np.ndarray, d1: np.ndarray, o2: np.ndarray, d2: np.ndarray) -> float:
    """Shortest distance between the lines o1 + s d1 and o2 + s d2 (meters).

    Skew lines: ``|<o2 - o1, d1 x d2>| / |d1 x d2|`` (PARIS). Parallel lines: the distance of
    o2 from the first line, ``|(o2 - o1) x d1|``. (PARIS returns 0 for exactly parallel axes,
    which would hide a pivot offset; we do not.)
    """
    a, b = _unit(d1, "axis"), _unit(d2, "axis")
    w = np.asarray(o2, dtype=np.float64).reshape(3) - np.asarray(o1, dtype=np.float64).reshape(3)
    n = np.cross(a, b)
    nn = float(np.linalg.norm(n))
    if nn < PARALLEL_EPS:
        return float(np.linalg.norm(np.cross(w, a)))
    return float(abs(w @ n) / nn)


def rotation_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation matrix about ``axis`` by ``angle`` radians."""
    return axis_angle_matrix(_unit(axis, "axis"), angle)


def geodesic_error_deg(pred_R: np.ndarray, gt_R: np.ndarray) -> float:
    """Geodesic distance on SO(3) in degrees: angle of pred_R gt_R^T, in [0, 180].

    PARIS: ``rad2deg(acos(clip((tr(pred_R gt_R^T) - 1) / 2, -1, 1)))``; computed here through the
    rotation vector, which is the same number without acos's loss of precision near 0.
    """
    return math.degrees(geodesic_angle(pred_R, gt_R))


def revolute_motion_error_deg(pred_axis, pred_angle: float, gt_axis, gt_angle: float) -> float:
    """Geodesic error between R(pred_axis, pred_angle) and R(gt_axis, gt_angle), degrees."""
    return geodesic_error_deg(
        rotation_matrix(pred_axis, pred_angle), rotation_matrix(gt_axis, gt_angle)
    )


def translation_error(pred_axis, pred_travel: float, gt_axis, gt_travel: float) -> float:
    """|pred_travel * pred_axis - gt_travel * gt_axis| in meters (PARIS ``translational_error``)."""
    a, b = _unit(pred_axis, "predicted axis"), _unit(gt_axis, "ground-truth axis")
    return float(np.linalg.norm(pred_travel * a - gt_travel * b))


# ----------------------------------------------------------------------------- geometry


def sample_surface(mesh, n: int = 10_000, seed: int = 0) -> np.ndarray:  # -> [n, 3]
    """``n`` points uniformly by area on a triangle mesh (seeded; same mesh -> same points)."""
    V = np.asarray(mesh.vertices, dtype=np.float64)
    F = np.asarray(mesh.faces, dtype=np.int64)
    if len(F) == 0:
        raise ValueError("cannot sample points on a mesh without faces")
    tri = V[F]  # [F, 3, 3]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    total = float(area.sum())
    if not (math.isfinite(total) and total > 0):
        raise ValueError("cannot sample points on a mesh of zero or non-finite area")
    rng = np.random.default_rng(seed)
    face = rng.choice(len(F), size=n, p=area / total)
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = tri[face]
    return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])


def chamfer_points(a: np.ndarray, b: np.ndarray, mode: ChamferMode = "paris") -> float:
    """Symmetric Chamfer distance between point sets a [N, 3] and b [M, 3].

    mode "paris": mean_a min_b |a - b|^2 + mean_b min_a |a - b|^2 (pytorch3d defaults, as PARIS
    computes "Chamfer-L1"). mode "l1": (mean_a min_b |a - b| + mean_b min_a |a - b|) / 2.
    """
    from scipy.spatial import cKDTree

    a = np.asarray(a, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 3)
    if len(a) == 0 or len(b) == 0:
        raise ValueError("Chamfer distance needs two non-empty point sets")
    dab, _ = cKDTree(b).query(a, k=1)
    dba, _ = cKDTree(a).query(b, k=1)
    if mode == "paris":
        return float(np.mean(dab**2) + np.mean(dba**2))
    if mode == "l1":
        return float(0.5 * (np.mean(dab) + np.mean(dba)))
    raise ValueError(f"unknown Chamfer mode {mode!r}; valid: 'paris', 'l1'")


def chamfer_meshes(
    mesh_a, mesh_b, n: int = 10_000, mode: ChamferMode = "paris", seed: int = 0
) -> float:
    """Chamfer distance between two meshes from ``n`` area-uniform samples on each.

    Both meshes are sampled with the same seed, so a mesh against an identical copy (same
    vertices and face order) scores exactly 0; otherwise the two samplings are unrelated and
    even equal surfaces score the sampling floor (about (area / n) per direction, squared).
    """
    return chamfer_points(sample_surface(mesh_a, n, seed), sample_surface(mesh_b, n, seed), mode)


# ----------------------------------------------------------------------------- images


def _as_float_image(img: np.ndarray, what: str) -> np.ndarray:
    a = np.asarray(img)
    if a.dtype == np.uint8:
        a = a.astype(np.float64) / 255.0
    else:
        a = a.astype(np.float64)
    if a.ndim == 2:
        a = a[..., None]
    if a.ndim != 3:
        raise ValueError(f"{what} must be [H, W] or [H, W, C], got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{what} contains NaN/inf")
    return a


def psnr(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None) -> float:
    """PSNR in dB for images in [0, 1] (uint8 images are divided by 255): -10 log10(MSE).

    MSE over all pixels and channels (PARIS), or over ``mask`` [H, W] pixels when given.
    The MSE is floored at 1e-10, so identical images give 100 dB rather than +inf.
    """
    p, g = _as_float_image(pred, "predicted image"), _as_float_image(gt, "ground-truth image")
    if p.shape != g.shape:
        raise ValueError(f"image shapes differ: predicted {p.shape}, ground truth {g.shape}")
    err = (p - g) ** 2
    if mask is not None:
        err = err[np.asarray(mask, dtype=bool)]
    mse = max(float(err.mean()), 1e-10)
    return -10.0 * math.log10(mse)


def ssim(
    pred: np.ndarray, gt: np.ndarray, sigma: float = 1.5, k1: float = 0.01, k2: float = 0.03
) -> float:
    """Mean SSIM (Wang et al. 2004), Gaussian window sigma 1.5 (11 taps), data range 1.

    scikit-image's ``structural_similarity`` with ``gaussian_weights=True``,
    ``use_sample_covariance=False`` (population statistics, as in the paper and PARIS): per
    channel, reflect padding, mean over the image without the window's 5-pixel border, then
    over channels.
    """
    from skimage.metrics import structural_similarity

    p, g = _as_float_image(pred, "predicted image"), _as_float_image(gt, "ground-truth image")
    if p.shape != g.shape:
        raise ValueError(f"image shapes differ: predicted {p.shape}, ground truth {g.shape}")
    pad = int(SSIM_TRUNCATE * sigma + 0.5)
    if min(p.shape[:2]) <= 2 * pad:
        raise ValueError(f"images of {p.shape[:2]} are too small for SSIM (need > {2 * pad} px)")
    return float(
        structural_similarity(
            p,
            g,
            data_range=1.0,
            channel_axis=-1,
            gaussian_weights=True,
            sigma=sigma,
            truncate=SSIM_TRUNCATE,
            use_sample_covariance=False,
            K1=k1,
            K2=k2,
        )
    )
