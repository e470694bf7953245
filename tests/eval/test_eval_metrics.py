import math

import numpy as np
import pytest
import trimesh

from structuregs.eval import metrics as M


def _rot(axis, deg):
    return M.rotation_matrix(axis, math.radians(deg))


def test_axis_angle_error_known_and_sign_invariant():
    z = np.array([0, 0, 1.0])
    assert M.axis_angle_error_deg(z, z) == 0.0
    tilted = _rot([1, 0, 0], 3.0) @ z
    assert M.axis_angle_error_deg(tilted, z) == pytest.approx(3.0, abs=1e-9)
    assert M.axis_angle_error_deg(-tilted, z) == pytest.approx(3.0, abs=1e-9)
    assert M.axis_angle_error_deg([1, 0, 0], [0, 2, 0]) == pytest.approx(90.0)
    assert M.axis_angle_error_deg(_rot([0, 1, 0], 1e-6) @ z, z) == pytest.approx(1e-6, rel=1e-6)
    with pytest.raises(ValueError, match="non-zero"):
        M.axis_angle_error_deg([0, 0, 0], z)


def test_line_distance_along_and_off_axis():
    o, d = np.array([0.2, 0.1, 0.0]), np.array([0, 0, 1.0])
    assert M.line_distance(o, d, o + 0.01 * d, d) == pytest.approx(0.0, abs=1e-12)  # moved along
    assert M.line_distance(o, d, o + [0.01, 0, 0], d) == pytest.approx(0.01, abs=1e-12)  # off
    assert M.line_distance(o, d, o + [0.01, 0, 0], -d) == pytest.approx(0.01, abs=1e-12)
    # skew lines: z axis vs the x-parallel line at y = 0.3, z = 5
    assert M.line_distance([0, 0, 0], [0, 0, 1], [0, 0.3, 5], [1, 0, 0]) == pytest.approx(0.3)
    # nearly parallel (1e-7 rad) with an offset: still the offset, not 0 or garbage
    d2 = _rot([1, 0, 0], 1e-5) @ d
    assert M.line_distance(o, d, o + [0.01, 0, 0], d2) == pytest.approx(0.01, abs=1e-6)


def test_geodesic_and_translation_errors():
    R = _rot([0.3, 0.4, 0.5], 40.0)
    assert M.geodesic_error_deg(R, R) == pytest.approx(0.0, abs=1e-7)
    assert M.geodesic_error_deg(_rot([0.3, 0.4, 0.5], 43.0), R) == pytest.approx(3.0, abs=1e-9)
    assert M.revolute_motion_error_deg([0, 0, 1], 1.0, [0, 0, -1], -1.0) == pytest.approx(
        0.0, abs=1e-7
    )
    assert M.revolute_motion_error_deg(
        [0, 0, 1], 0.5, [0, 0, 1], 0.5 + math.radians(2)
    ) == pytest.approx(2.0)
    assert M.translation_error([1, 0, 0], 0.3, [1, 0, 0], 0.3) == 0.0
    assert M.translation_error([1, 0, 0], 0.3, [-1, 0, 0], -0.32) == pytest.approx(0.02)
    assert M.translation_error([0, 1, 0], 0.3, [1, 0, 0], 0.3) == pytest.approx(0.3 * math.sqrt(2))


def _plane(size=1.0, z=0.0):
    v = np.array([[0, 0, z], [size, 0, z], [size, size, z], [0, size, z]], float)
    return trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)


def test_chamfer_shifted_plane_is_exact():
    a = _plane()
    b = a.copy()
    b.apply_translation([0, 0, 0.01])
    # same faces, same seed -> b's samples are a's shifted by exactly 1 cm along the normal
    pa, pb = M.sample_surface(a, 10_000, 3), M.sample_surface(b, 10_000, 3)
    assert np.allclose(pb - pa, [0, 0, 0.01])
    assert M.chamfer_points(pa, pb, "l1") == pytest.approx(0.01, rel=1e-9)
    assert M.chamfer_points(pa, pb, "paris") == pytest.approx(2 * 0.01**2, rel=1e-9)
    assert M.chamfer_points(pa, pa, "paris") == 0.0


def test_chamfer_mesh_against_itself_and_concentric_spheres():
    s = trimesh.creation.icosphere(subdivisions=5, radius=0.5)
    assert M.chamfer_meshes(s, s, 10_000, "l1") < 0.01  # two independent samplings only
    big = s.copy()
    big.apply_scale(0.6 / 0.5)  # concentric: every point 0.1 away
    cd = M.chamfer_meshes(s, big, 10_000, "l1")
    assert cd == pytest.approx(0.1, rel=0.03)
    cdp = M.chamfer_meshes(s, big, 10_000, "paris")
    assert cdp == pytest.approx(2 * 0.1**2, rel=0.06)
    # a box shifted by a large offset: the distance grows with the offset
    box = trimesh.creation.box([0.2, 0.2, 0.2])
    far = box.copy()
    far.apply_translation([1.0, 0, 0])
    assert M.chamfer_meshes(box, far, 5000, "l1") == pytest.approx(0.8 + 0.1, abs=0.1)


def test_sample_surface_rejects_empty():
    with pytest.raises(ValueError, match="without faces"):
        M.sample_surface(trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int)), 10)


def test_psnr_ssim_known_values():
    rng = np.random.default_rng(0)
    gt = rng.random((32, 40, 3))
    assert M.psnr(gt, gt) == pytest.approx(100.0)
    assert M.ssim(gt, gt) == pytest.approx(1.0)
    noisy = np.clip(gt + 0.1, 0, 1)
    mse = np.mean((noisy - gt) ** 2)
    assert M.psnr(noisy, gt) == pytest.approx(-10 * math.log10(mse))
    # uint8 input is scaled to [0, 1]
    assert M.psnr((gt * 255).astype(np.uint8), (gt * 255).astype(np.uint8)) == pytest.approx(100.0)
    with pytest.raises(ValueError, match="shapes differ"):
        M.psnr(gt, gt[:10])


def test_ssim_closed_form_on_flat_images_and_ordering_of_degradations():
    # Two flat images a, b: no variance, so SSIM = (2ab + C1) / (a^2 + b^2 + C1), C1 = (0.01 * 1)^2
    # with data range 1 (a wrong range or constant would move it).
    a, b, c1 = 0.6, 0.3, 0.01**2
    flat = np.full((24, 24, 3), a), np.full((24, 24, 3), b)
    assert M.ssim(*flat) == pytest.approx((2 * a * b + c1) / (a * a + b * b + c1), abs=1e-12)
    rng = np.random.default_rng(1)
    yy, xx = np.mgrid[0:48, 0:48] / 48.0
    gt = np.stack([0.5 + 0.4 * np.sin(9 * xx) * np.cos(7 * yy)] * 3, axis=-1)
    noise = rng.normal(size=gt.shape)
    scores = [M.ssim(np.clip(gt + s * noise, 0, 1), gt) for s in (0.0, 0.02, 0.05, 0.1, 0.2)]
    assert scores[0] == pytest.approx(1.0)
    assert all(x > y for x, y in zip(scores, scores[1:]))  # more noise, lower SSIM
    degraded = np.clip(gt + 0.05 * noise, 0, 1)
    assert M.ssim(degraded, gt) == pytest.approx(M.ssim(gt, degraded), abs=1e-12)  # symmetric
    # a change of contrast keeps the structure: it scores higher than a 3-pixel shift
    assert M.ssim(0.5 + 0.8 * (gt - 0.5), gt) > M.ssim(np.roll(gt, 3, axis=1), gt)
    with pytest.raises(ValueError, match="too small"):
        M.ssim(gt[:10, :10], gt[:10, :10])
