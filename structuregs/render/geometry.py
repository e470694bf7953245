"""Gaussian geometry: quaternion/scale -> covariance and EWA projection to the image plane.

Mirrors gsplat 1.5.3's pinhole projection (``fully_fused_projection``, packed=False):
world -> camera with the 4x4 world-to-camera ``viewmat`` (OpenCV: x right, y down, z forward),
covariance pushed through the Jacobian of the pinhole projection (the point clamped to 1.3x the
field of view first, as gsplat does), ``eps2d`` added to the 2D covariance's diagonal (a low-pass
filter; gsplat's "compensation" is off unless asked for), then an opacity-aware bounding radius
(3.33 sigma at most, tighter where the opacity makes alpha fall below 1/255 sooner) and culling
of Gaussians outside [near, far] or off the image. Pixel centers are at +0.5.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from structuregs.model.rotations import quat_to_rotmat

ALPHA_THRESHOLD = 1.0 / 255.0  # alphas below this are skipped (gsplat's ALPHA_THRESHOLD)
MAX_EXTEND = 3.33  # radius in standard deviations of the blurred 2D covariance (gsplat)


def quat_scale_to_covar(
    quats: Tensor,  # [N, 4] wxyz, normalized inside
    scales: Tensor,  # [N, 3] activated (positive)
) -> Tensor:
    """Covariances R diag(s)^2 R^T. Returns [N, 3, 3]."""
    if quats.shape[:-1] != scales.shape[:-1] or quats.shape[-1] != 4 or scales.shape[-1] != 3:
        raise ValueError(
            f"quats must be [..., 4] and scales [..., 3] with equal batch, got {tuple(quats.shape)} and {tuple(scales.shape)}"
        )
    m = quat_to_rotmat(quats) * scales[..., None, :]  # R S
    return (m[..., :, None, :] * m[..., None, :, :]).sum(-1)  # (R S)(R S)^T; faster than bmm on CPU


class Projection(NamedTuple):
    """Per-camera projection of N Gaussians; entries with radii == 0 are culled."""

    radii: Tensor  # [C, N, 2] int32, pixels (x, y); 0 = culled
    means2d: Tensor  # [C, N, 2] pixels (0 where culled)
    depths: Tensor  # [C, N] camera z (of every Gaussian, culled or not)
    conics: Tensor  # [C, N, 3] inverse 2D covariance (a, b, c): sigma = 0.5 a dx^2 + b dx dy + 0.5 c dy^2
    compensations: Tensor | None  # [C, N] or None


def project_gaussians(
    means: Tensor,  # [N, 3] world
    covars: Tensor,  # [N, 3, 3] world
    viewmats: Tensor,  # [C, 4, 4] world-to-camera
    Ks: Tensor,  # [C, 3, 3]
    width: int,
    height: int,
    eps2d: float = 0.3,
    near_plane: float = 0.01,
    far_plane: float = 1e10,
    radius_clip: float = 0.0,
    opacities: Tensor | None = None,  # [N] for gsplat's opacity-aware radius
    calc_compensations: bool = False,
) -> Projection:
    """EWA projection with gsplat 1.5.3's rules (pinhole camera). Differentiable except radii."""
    rot = viewmats[:, :3, :3]  # [C, 3, 3]
    trans = viewmats[:, :3, 3]  # [C, 3]
    means_c = torch.matmul(means[None], rot.transpose(-1, -2)) + trans[:, None, :]  # [C, N, 3]

    x, y, z = means_c.unbind(-1)  # [C, N]
    in_depth = (z >= near_plane) & (z <= far_plane)
    # Division by z only where z is usable: keeps NaN/inf out of the graph for culled points.
    z_safe = torch.where(in_depth, z, torch.ones_like(z))
    fx, fy = Ks[:, 0, 0, None], Ks[:, 1, 1, None]  # [C, 1]
    cx, cy = Ks[:, 0, 2, None], Ks[:, 1, 2, None]
    tan_fovx, tan_fovy = 0.5 * width / fx, 0.5 * height / fy
    lim_x_pos = (width - cx) / fx + 0.3 * tan_fovx
    lim_x_neg = cx / fx + 0.3 * tan_fovx
    lim_y_pos = (height - cy) / fy + 0.3 * tan_fovy
    lim_y_neg = cy / fy + 0.3 * tan_fovy
    rz = 1.0 / z_safe
    tx = z_safe * torch.minimum(torch.maximum(x * rz, -lim_x_neg), lim_x_pos)
    ty = z_safe * torch.minimum(torch.maximum(y * rz, -lim_y_neg), lim_y_pos)
    # T = J R maps world offsets to pixels (J: Jacobian of the pinhole projection at the mean):
    # row u = (fx/z) r0 - (fx tx/z^2) r2, row v = (fy/z) r1 - (fy ty/z^2) r2, r_i = rows of R.
    # Written with broadcasting instead of batched 3x3 matmuls, which are slow on CPU.
    j_u = (fx * rz)[..., None] * rot[:, None, 0, :] - (fx * tx * rz * rz)[..., None] * rot[
        :, None, 2, :
    ]
    j_v = (fy * rz)[..., None] * rot[:, None, 1, :] - (fy * ty * rz * rz)[..., None] * rot[
        :, None, 2, :
    ]
    sig_u = (j_u[..., :, None] * covars[None]).sum(-2)  # [C, N, 3] = j_u^T Sigma
    sig_v = (j_v[..., :, None] * covars[None]).sum(-2)
    cov_uu = (sig_u * j_u).sum(-1)
    cov_uv = (sig_u * j_v).sum(-1)  # Sigma is symmetric
    cov_vv = (sig_v * j_v).sum(-1)
    m2d = torch.stack([fx * x * rz + cx, fy * y * rz + cy], dim=-1)  # [C, N, 2]

    a, b, c = cov_uu, cov_uv, cov_vv
    det_orig = a * c - b * b
    a = a + eps2d
    c = c + eps2d
    det = a * c - b * b
    valid = in_depth & (det > 0)
    det_safe = torch.where(valid, det, torch.ones_like(det))
    conics = torch.stack([c / det_safe, -b / det_safe, a / det_safe], dim=-1)  # [C, N, 3]
    compensations = None
    if calc_compensations:
        compensations = torch.sqrt(torch.clamp(det_orig / det_safe, min=0.0))

    with torch.no_grad():
        extend = torch.full_like(z, MAX_EXTEND)
        if opacities is not None:
            opac = opacities.detach()[None, :].expand_as(z)
            if compensations is not None:
                opac = opac * compensations.detach()
            valid = valid & (opac >= ALPHA_THRESHOLD)
            extend = torch.minimum(
                extend, torch.sqrt(2.0 * torch.log(torch.clamp(opac / ALPHA_THRESHOLD, min=1.0)))
            )
        rad_x = torch.ceil(extend * torch.sqrt(torch.clamp(a.detach(), min=0.0)))
        rad_y = torch.ceil(extend * torch.sqrt(torch.clamp(c.detach(), min=0.0)))
        valid = valid & ~((rad_x <= radius_clip) & (rad_y <= radius_clip))
        mx, my = m2d.detach().unbind(-1)
        inside = (mx + rad_x > 0) & (mx - rad_x < width) & (my + rad_y > 0) & (my - rad_y < height)
        valid = valid & inside
        radii = torch.stack([rad_x, rad_y], dim=-1)
        radii = torch.where(valid[..., None], radii, torch.zeros_like(radii)).to(torch.int32)

    vmask = valid[..., None]
    means2d = torch.where(vmask, m2d, torch.zeros_like(m2d))
    conics = torch.where(vmask, conics, torch.zeros_like(conics))
    depths = z  # kept for every Gaussian (gsplat leaves culled entries undefined)
    return Projection(radii, means2d, depths, conics, compensations)


def camera_centers(viewmats: Tensor) -> Tensor:
    """World positions of the cameras of world-to-camera matrices. [C, 4, 4] -> [C, 3]"""
    rot = viewmats[:, :3, :3]
    trans = viewmats[:, :3, 3]
    return -(rot.transpose(-1, -2) @ trans[..., None])[..., 0]
