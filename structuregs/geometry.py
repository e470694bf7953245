"""Rotations and rigid transforms (numpy), the one home of this maths for the whole tree.

Built on ``scipy.spatial.transform.Rotation``. Conventions:

- Quaternions are **wxyz** (scalar first, Hamilton product) everywhere in this project;
  scipy's and PyBullet's are xyzw and are converted here only (``quat_xyzw_to_wxyz``).
  Quaternions returned here are unit length with w >= 0.
- Rotation matrices act on column vectors (x' = R x); a pose is a 4x4 ``[[R, t], [0, 1]]``.
- URDF rpy is extrinsic X, then Y, then Z: R = Rz(yaw) @ Ry(pitch) @ Rx(roll).
- Cameras are OpenCV (x right, y down, z forward); ``look_at`` returns world-to-camera.
- Angles are radians.

The torch twin for differentiable code is :mod:`structuregs.model.rotations`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

# Below this norm an axis or a rotation vector counts as zero.
ZERO_NORM = 1e-12


# ----------------------------------------------------------------------------- quaternions


def quat_wxyz_to_xyzw(q) -> np.ndarray:  # [..., 4] -> [..., 4]
    return np.roll(np.asarray(q, dtype=np.float64), -1, axis=-1)


def quat_xyzw_to_wxyz(q) -> np.ndarray:  # [..., 4] -> [..., 4]
    return np.roll(np.asarray(q, dtype=np.float64), 1, axis=-1)


def quat_to_matrix(q) -> np.ndarray:
    """Quaternions [..., 4] (wxyz, normalized here) -> rotation matrices [..., 3, 3]."""
    q = np.asarray(q, dtype=np.float64)
    flat = quat_wxyz_to_xyzw(q.reshape(-1, 4))
    return Rotation.from_quat(flat).as_matrix().reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(R) -> np.ndarray:
    """Rotation matrices [..., 3, 3] -> unit quaternions [..., 4] (wxyz, w >= 0).

    A matrix that is not exactly orthonormal is projected onto the rotations first (scipy)."""
    R = np.asarray(R, dtype=np.float64)
    q = quat_xyzw_to_wxyz(Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat())
    q = np.where(q[:, :1] < 0, -q, q)
    return q.reshape(R.shape[:-2] + (4,))


# ----------------------------------------------------------------------------- Euler (URDF rpy)


def rpy_to_matrix(rpy) -> np.ndarray:  # [3] -> [3, 3]
    """URDF roll-pitch-yaw (extrinsic x, y, z) -> rotation matrix."""
    return Rotation.from_euler("xyz", np.asarray(rpy, dtype=np.float64).reshape(3)).as_matrix()


def matrix_to_rpy(R) -> np.ndarray:  # [3, 3] -> [3]
    """Rotation matrix -> URDF roll-pitch-yaw. At gimbal lock (pitch = +-pi/2) only roll -+ yaw
    is defined: all of it goes to roll and yaw is 0."""
    with warnings.catch_warnings():  # scipy warns at gimbal lock and sets the third angle to 0
        warnings.simplefilter("ignore", UserWarning)
        return Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_euler("xyz")


# ----------------------------------------------------------------------------- axis-angle


def _unit_axis(axis) -> np.ndarray:
    k = np.asarray(axis, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(k))
    if not np.isfinite(n) or n < ZERO_NORM:
        raise ValueError(f"rotation axis must be a finite nonzero 3-vector, got {k.tolist()}")
    return k / n


def axis_angle_matrix(axis, angle: float) -> np.ndarray:
    """Rotation [3, 3] by ``angle`` (rad, right-handed) about ``axis`` [3] (normalized here)."""
    return Rotation.from_rotvec(_unit_axis(axis) * float(angle)).as_matrix()


def project_to_rotation(R) -> np.ndarray:
    """Closest proper rotation (Frobenius) to 3x3 matrices [..., 3, 3]: SVD with det fixed to +1.
    Fixes the drift of a fitted matrix and turns a reflection into a rotation."""
    R = np.asarray(R, dtype=np.float64)
    U, _, Vt = np.linalg.svd(R)
    d = np.sign(np.linalg.det(U @ Vt))
    d = np.where(d == 0, 1.0, d)
    D = np.zeros(R.shape[:-2] + (3, 3))
    D[..., 0, 0], D[..., 1, 1], D[..., 2, 2] = 1.0, 1.0, d
    return U @ D @ Vt


def rotation_axis_angle(R) -> tuple[np.ndarray, float]:
    """Axis (unit [3]) and angle in [0, pi] of a rotation matrix, accurate near 0 and pi.

    Goes through the quaternion of R (scipy), whose vector part keeps full precision near pi
    where (R - R^T) / 2 sin(theta) does not. R is projected onto the rotations first. At
    theta = 0 the axis is +z.
    """
    rotvec = Rotation.from_matrix(project_to_rotation(R)).as_rotvec()
    theta = float(np.linalg.norm(rotvec))
    if theta < ZERO_NORM:
        return np.array([0.0, 0.0, 1.0]), 0.0
    axis = rotvec / theta
    if theta > math.pi:  # scipy keeps |rotvec| <= pi; guard rounding
        theta, axis = 2 * math.pi - theta, -axis
    return axis, theta


def rotation_angle(R) -> float:
    """Rotation angle of R in [0, pi] (radians), without acos's loss of precision near 0."""
    return rotation_axis_angle(R)[1]


def geodesic_angle(Ra, Rb) -> float:
    """Geodesic distance on SO(3) between two rotations: the angle of Ra Rb^T, radians."""
    return rotation_angle(np.asarray(Ra, dtype=np.float64) @ np.asarray(Rb, dtype=np.float64).T)


def rotation_between(u, v) -> np.ndarray:
    """The smallest rotation [3, 3] taking direction ``u`` to direction ``v`` (a half turn about
    an axis perpendicular to both when they are opposite)."""
    u, v = _unit_axis(u), _unit_axis(v)
    if u @ v < -1 + ZERO_NORM:  # opposite: half turn about the world axis least along u
        a = np.eye(3)[int(np.argmin(np.abs(u)))]
        a = a - (a @ u) * u
        return axis_angle_matrix(a, math.pi)
    rot, _ = Rotation.align_vectors(v[None], u[None])
    return rot.as_matrix()


# ----------------------------------------------------------------------------- poses, cameras


def pose(R: np.ndarray | None = None, t=None) -> np.ndarray:  # -> [4, 4]
    """4x4 rigid transform from a rotation [3, 3] and a translation [3] (identity if left out)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if t is not None:
        T[:3, 3] = t
    return T


def look_at(eye, target, up: Sequence[float] = (0.0, 0.0, 1.0)) -> np.ndarray:
    """OpenCV world-to-camera [4, 4] (x right, y down, z toward ``target``) for a camera at ``eye``."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    up_v = np.asarray(up, float)
    if abs(z @ up_v) > 0.999 * np.linalg.norm(up_v):  # looking straight up/down: any other up works
        up_v = np.array([0.0, 1.0, 0.0])
    x = np.cross(z, up_v)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])  # rows: camera axes in world
    V = np.eye(4)
    V[:3, :3], V[:3, 3] = R, -R @ eye
    return V


__all__ = [
    "ZERO_NORM",
    "axis_angle_matrix",
    "geodesic_angle",
    "look_at",
    "matrix_to_quat",
    "matrix_to_rpy",
    "pose",
    "project_to_rotation",
    "quat_to_matrix",
    "quat_wxyz_to_xyzw",
    "quat_xyzw_to_wxyz",
    "rotation_angle",
    "rotation_axis_angle",
    "rotation_between",
    "rpy_to_matrix",
]
