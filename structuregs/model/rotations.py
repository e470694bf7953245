"""Rotations in torch for the differentiable code (quaternions wxyz), the twin of
:mod:`structuregs.geometry` (numpy, scipy). Same conventions: wxyz quaternions (Hamilton),
matrices acting on column vectors, radians."""

from __future__ import annotations

import math

import torch


def _quat_product_map() -> torch.Tensor:
    """[16, 9]: the rotation matrix of a unit quaternion q (wxyz) as a linear map of the entries
    of its outer product q q^T (flattened row-major, index 4 i + j)."""
    W = torch.zeros(4, 4, 3, 3, dtype=torch.float64)
    w, x, y, z = range(4)

    def put(i: int, j: int, r: int, c: int, v: float) -> None:  # v * q_i q_j into R[r, c]
        W[i, j, r, c] += v / 2
        W[j, i, r, c] += v / 2

    for i, sign in zip((w, x, y, z), (1, 1, -1, -1)):
        put(i, i, 0, 0, sign)
    for i, sign in zip((w, x, y, z), (1, -1, 1, -1)):
        put(i, i, 1, 1, sign)
    for i, sign in zip((w, x, y, z), (1, -1, -1, 1)):
        put(i, i, 2, 2, sign)
    for (i, j), (r, c), v in [
        ((x, y), (0, 1), 2), ((w, z), (0, 1), -2), ((x, z), (0, 2), 2), ((w, y), (0, 2), 2),
        ((x, y), (1, 0), 2), ((w, z), (1, 0), 2), ((y, z), (1, 2), 2), ((w, x), (1, 2), -2),
        ((x, z), (2, 0), 2), ((w, y), (2, 0), -2), ((y, z), (2, 1), 2), ((w, x), (2, 1), 2),
    ]:  # fmt: skip
        put(i, j, r, c, v)
    return W.reshape(16, 9)


_QUAT_MAP = _quat_product_map()
_QUAT_MAPS: dict[tuple[torch.dtype, torch.device], torch.Tensor] = {}


def quat_to_rotmat(q: torch.Tensor) -> torch.Tensor:
    """Quaternions [..., 4] (wxyz, normalized here) -> rotation matrices [..., 3, 3].

    Written as one matrix product of the outer product q q^T with a constant [16, 9] map: a
    handful of kernels forward and backward where the entry-by-entry formula takes about 35 on
    a GPU (each a launch on the host: the paper step is bound by them).
    """
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    key = (q.dtype, q.device)
    W = _QUAT_MAPS.get(key)
    if W is None:
        W = _QUAT_MAPS[key] = _QUAT_MAP.to(dtype=q.dtype, device=q.device)
    outer = (q.unsqueeze(-1) * q.unsqueeze(-2)).reshape(*q.shape[:-1], 16)
    return (outer @ W).reshape(*q.shape[:-1], 3, 3)


def rotmat_to_quat(R: torch.Tensor) -> torch.Tensor:
    """Rotation matrices [..., 3, 3] -> unit quaternions [..., 4] (wxyz, w >= 0), in R's dtype
    and device. Not differentiated through (it goes through :func:`structuregs.geometry.matrix_to_quat`)."""
    from structuregs.geometry import matrix_to_quat

    q = matrix_to_quat(R.detach().cpu().double().numpy())
    return torch.as_tensor(q, dtype=R.dtype, device=R.device)


def axis_angle_matrix(axis: torch.Tensor, angle: float) -> torch.Tensor:  # [3] -> [3, 3]
    """Rodrigues: rotation by ``angle`` (rad) about ``axis`` [3] (normalized here), in axis's dtype."""
    a = axis / axis.norm()
    K = torch.zeros(3, 3, dtype=a.dtype, device=a.device)
    K[0, 1], K[0, 2], K[1, 0], K[1, 2], K[2, 0], K[2, 1] = -a[2], a[1], a[2], -a[0], -a[1], a[0]
    eye = torch.eye(3, dtype=a.dtype, device=a.device)
    return eye + math.sin(angle) * K + (1 - math.cos(angle)) * (K @ K)
