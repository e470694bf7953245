"""The floor and wall planes: open3d's RANSAC, then a reweighted least-squares refit that gives
the same plane whichever of its tying samples RANSAC returned."""

import numpy as np

from structuregs.sfm.frame import _largest_plane, refit_plane


def _floor_and_clutter(seed: int = 0):
    rng = np.random.default_rng(seed)
    tilt = np.array([0.02, -0.01, 1.0]) / np.linalg.norm([0.02, -0.01, 1.0])
    a = np.cross(tilt, [1.0, 0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(tilt, a)
    uv = rng.uniform(-1, 1, (3000, 2))
    floor = uv[:, :1] * a + uv[:, 1:] * b + 0.3 * tilt + rng.normal(0, 0.004, (3000, 1)) * tilt
    clutter = rng.uniform(-1, 1, (1500, 3))
    return np.concatenate([floor, clutter]), tilt, -0.3


def test_the_plane_is_the_same_whatever_the_seed_and_near_the_truth():
    import open3d as o3d

    pts, n_true, d_true = _floor_and_clutter()
    cams = np.array([[0.0, 0.0, 3.0]])
    planes = []
    for seed in (0, 1, 2, 0):
        o3d.utility.random.seed(seed)
        n, d, inl = _largest_plane(pts, 0.01, cams)
        planes.append((n, d, len(inl)))
    for n, d, k in planes[1:]:
        assert np.allclose(n, planes[0][0], atol=1e-9) and abs(d - planes[0][1]) < 1e-9
        assert k == planes[0][2]
    n, d, k = planes[0]
    assert np.degrees(np.arccos(min(1.0, n @ n_true))) < 0.1 and abs(d - d_true) < 1e-3
    assert 2800 < k < 3100  # the floor's points (a few clutter points lie on it by chance)


def test_refit_from_a_rough_sample_reaches_the_plane_and_keeps_its_side():
    pts, n_true, d_true = _floor_and_clutter(1)
    off = np.array([0.05, 0.0, 1.0]) / np.linalg.norm([0.05, 0.0, 1.0])  # 2.9 deg off
    n, d, inl = refit_plane(pts, off, -0.3, 0.01)
    assert n @ n_true > np.cos(np.radians(0.1)) and abs(d - d_true) < 1e-3
    assert np.all(np.abs(pts[inl] @ n + d) < 0.01)
    n, d, _ = refit_plane(pts, -off, 0.3, 0.01)  # the caller's side of the plane is kept
    assert n @ n_true < -np.cos(np.radians(0.1))
