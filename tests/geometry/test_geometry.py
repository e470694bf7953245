"""structuregs.geometry (numpy) and its torch twin structuregs.model.rotations: conventions
(wxyz quaternions, URDF rpy, OpenCV look_at) and agreement between the two."""

import math
import warnings

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from structuregs import geometry as G
from structuregs.model import rotations as TR

ROTS = Rotation.random(64, random_state=3).as_matrix()  # [64, 3, 3]


def test_quaternions_are_wxyz_with_nonnegative_w():
    # a quarter turn about +z: w = cos(pi/4), z = sin(pi/4)
    q = G.matrix_to_quat(G.axis_angle_matrix([0, 0, 1], math.pi / 2))
    np.testing.assert_allclose(q, [math.sqrt(0.5), 0, 0, math.sqrt(0.5)], atol=1e-15)
    qs = G.matrix_to_quat(ROTS)
    assert qs.shape == (64, 4) and np.all(qs[:, 0] >= 0)
    np.testing.assert_allclose(np.linalg.norm(qs, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(G.quat_to_matrix(qs), ROTS, atol=1e-14)
    # -q is the same rotation, and quat_to_matrix normalizes
    np.testing.assert_allclose(G.quat_to_matrix(-3.0 * qs[0]), ROTS[0], atol=1e-14)
    np.testing.assert_allclose(G.quat_xyzw_to_wxyz(G.quat_wxyz_to_xyzw(qs)), qs, atol=0)


def test_rpy_is_extrinsic_xyz_and_round_trips():
    r, p, y = 0.3, -0.4, 1.1
    Rx = G.axis_angle_matrix([1, 0, 0], r)
    Ry = G.axis_angle_matrix([0, 1, 0], p)
    Rz = G.axis_angle_matrix([0, 0, 1], y)
    np.testing.assert_allclose(G.rpy_to_matrix([r, p, y]), Rz @ Ry @ Rx, atol=1e-15)
    for R in ROTS:
        np.testing.assert_allclose(G.rpy_to_matrix(G.matrix_to_rpy(R)), R, atol=1e-13)
    # gimbal lock: yaw is 0 and the whole in-plane turn goes to roll (no warning escapes)
    R = G.rpy_to_matrix([0.5, math.pi / 2, 0.2])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rpy = G.matrix_to_rpy(R)
    assert rpy[2] == 0.0
    np.testing.assert_allclose(G.rpy_to_matrix(rpy), R, atol=1e-12)


def test_axis_angle_near_zero_and_pi():
    for angle in (1e-9, 0.3, math.pi - 1e-9, math.pi):
        axis = np.array([0.2, -0.5, 0.8]) / np.linalg.norm([0.2, -0.5, 0.8])
        a, theta = G.rotation_axis_angle(G.axis_angle_matrix(axis, angle))
        assert theta == pytest.approx(angle, abs=1e-12)
        if angle < math.pi:  # at pi the axis sign is arbitrary
            np.testing.assert_allclose(a, axis, atol=1e-6)
        else:
            assert abs(a @ axis) == pytest.approx(1.0, abs=1e-12)
    a, theta = G.rotation_axis_angle(np.eye(3))
    assert theta == 0.0 and a.tolist() == [0.0, 0.0, 1.0]
    with pytest.raises(ValueError, match="axis"):
        G.axis_angle_matrix([0, 0, 0], 1.0)


def test_geodesic_angle_is_the_angle_between_rotations():
    R = G.axis_angle_matrix([1, 2, 3], 0.7)
    assert G.geodesic_angle(R, R) == pytest.approx(0.0, abs=1e-12)
    assert G.geodesic_angle(G.axis_angle_matrix([1, 2, 3], 0.75), R) == pytest.approx(
        0.05, abs=1e-12
    )
    assert G.rotation_angle(np.diag([1.0, -1.0, -1.0])) == pytest.approx(math.pi)


def test_projection_to_rotation_fixes_drift_and_reflections():
    rng = np.random.default_rng(0)
    noisy = ROTS + 1e-3 * rng.normal(size=ROTS.shape)
    P = G.project_to_rotation(noisy)
    np.testing.assert_allclose(
        P @ np.swapaxes(P, -1, -2), np.broadcast_to(np.eye(3), P.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(P), 1.0, atol=1e-12)
    assert np.abs(P - ROTS).max() < 5e-3
    reflected = ROTS[0] @ np.diag([1.0, 1.0, -1.0])
    assert np.linalg.det(G.project_to_rotation(reflected)) == pytest.approx(1.0)
    np.testing.assert_allclose(G.project_to_rotation(ROTS[5]), ROTS[5], atol=1e-14)


@pytest.mark.parametrize(
    "u", [[0.3, -0.2, 0.9], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]
)
def test_rotation_between_takes_u_to_v_by_the_smallest_angle(u):
    u = np.asarray(u) / np.linalg.norm(u)
    z = np.array([0.0, 0.0, 1.0])
    R = G.rotation_between(u, z)
    np.testing.assert_allclose(R @ u, z, atol=1e-12)
    assert G.rotation_angle(R) == pytest.approx(math.acos(np.clip(u @ z, -1, 1)), abs=1e-9)
    if u @ z < -0.5:
        np.testing.assert_allclose(R, np.diag([1.0, -1.0, -1.0]), atol=1e-12)  # half turn about x


def test_look_at_is_an_opencv_world_to_camera():
    eye, target = np.array([2.0, -1.0, 1.5]), np.array([0.1, 0.2, 0.3])
    V = G.look_at(eye, target)
    np.testing.assert_allclose(V[:3, :3] @ V[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(V[:3, :3]) == pytest.approx(1.0)
    cam = V[:3, :3] @ target + V[:3, 3]  # target straight ahead on +z
    np.testing.assert_allclose(cam[:2], 0.0, atol=1e-12)
    assert cam[2] == pytest.approx(np.linalg.norm(target - eye))
    above = V[:3, :3] @ (target + [0, 0, 0.1]) + V[:3, 3]
    assert above[1] < 0  # world up is image up (-y)
    Vdown = G.look_at([0.0, 0.0, 3.0], [0.0, 0.0, 0.0])  # straight down: still a rotation
    assert np.linalg.det(Vdown[:3, :3]) == pytest.approx(1.0)


def test_torch_twin_agrees_with_numpy():
    q = torch.randn(32, 4, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    np.testing.assert_allclose(
        TR.quat_to_rotmat(q).numpy(), G.quat_to_matrix(q.numpy()), atol=1e-14
    )
    R = torch.tensor(ROTS)
    np.testing.assert_allclose(TR.rotmat_to_quat(R).numpy(), G.matrix_to_quat(ROTS), atol=0)
    assert TR.rotmat_to_quat(R.float()).dtype == torch.float32
    axis = torch.tensor([0.1, 0.7, -0.3], dtype=torch.float64)
    np.testing.assert_allclose(
        TR.axis_angle_matrix(axis, 1.3).numpy(), G.axis_angle_matrix(axis.numpy(), 1.3), atol=1e-15
    )


def test_torch_quat_to_rotmat_is_differentiable():
    q = torch.tensor([0.9, 0.1, -0.2, 0.3], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(TR.quat_to_rotmat, (q,))
