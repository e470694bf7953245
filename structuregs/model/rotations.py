"""Rotations in torch for the differentiable code (quaternions wxyz), the twin of
:mod:`structuregs.geometry` (numpy, scipy). Same conventions: wxyz quaternions (Hamilton),
matrices acting on column vectors, radians."""

from __future__ import annotations

import math

import torch


def quat_to_rotmat(q: torch.Tensor) -> torch.Tensor:
    """Quaternions [..., 4] (wxyz, normalized here) -> rotation matrices [..., 3, 3]."""
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(q.shape[:-1] + (3, 3))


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
