"""Test helpers for tests/losses: cameras and a dense reference rasterizer (alpha only).

The rasterizer follows gsplat's rules where they matter for alphas: EWA projection with a 0.3 px^2
dilation, alpha = min(0.999, o exp(-sigma)), splats with alpha < 1/255 skipped; the accumulated
alpha 1 - prod(1 - alpha_i) does not depend on depth order (the early stop at T < 1e-4 is not
modelled). Dense over all pixels: for small images and a few thousand splats only.
"""

from __future__ import annotations

import numpy as np
import torch

from structuregs.capture.types import Camera
from structuregs.geometry import look_at


def orbit_cameras(
    n: int,
    radius: float = 3.0,
    width: int = 64,
    height: int = 64,
    fov_deg: float = 40.0,
    elevations=(0.5, -0.3),
    target=(0.0, 0.0, 0.0),
) -> list[Camera]:
    f = 0.5 * width / np.tan(np.radians(fov_deg) / 2)
    K = np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1.0]])
    cams = []
    for i in range(n):
        az = 2 * np.pi * i / n + 0.3
        el = elevations[i % len(elevations)]
        eye = np.asarray(target) + radius * np.array(
            [np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.sin(el)]
        )
        cams.append(Camera(K=K, viewmat=look_at(eye, target), width=width, height=height))
    return cams


def cams_to_torch(cams, dtype=torch.float64):
    V = torch.tensor(np.stack([c.viewmat for c in cams]), dtype=dtype)
    K = torch.tensor(np.stack([c.K for c in cams]), dtype=dtype)
    return V, K


def dense_rasterization(
    means,
    quats,
    scales,
    opacities,
    colors,
    viewmats,
    Ks,
    width,
    height,
    covars=None,
    near_plane=0.01,
    eps2d=0.3,
    packed=False,
    **_,
):
    """Alpha-only reference with gsplat's signature; returns (colors, alphas [C, H, W, 1], meta)."""
    assert covars is not None
    C = viewmats.shape[0]
    ys, xs = torch.meshgrid(
        torch.arange(height, dtype=means.dtype) + 0.5,
        torch.arange(width, dtype=means.dtype) + 0.5,
        indexing="ij",
    )
    pix = torch.stack([xs, ys], -1).reshape(-1, 2)  # [P, 2]
    alphas = []
    for c in range(C):
        R, t = viewmats[c, :3, :3], viewmats[c, :3, 3]
        fx, fy, cx, cy = Ks[c, 0, 0], Ks[c, 1, 1], Ks[c, 0, 2], Ks[c, 1, 2]
        pc = means @ R.T + t
        x, y, z = pc.unbind(-1)
        keep = z > near_plane
        x, y, z = x[keep], y[keep], z[keep]
        cov_c = R @ covars[keep] @ R.T
        zero = torch.zeros_like(z)
        J = torch.stack(
            [
                torch.stack([fx / z, zero, -fx * x / z**2], -1),
                torch.stack([zero, fy / z, -fy * y / z**2], -1),
            ],
            -2,
        )  # [N, 2, 3]
        cov2d = J @ cov_c @ J.transpose(-1, -2) + eps2d * torch.eye(2, dtype=means.dtype)
        inv = torch.linalg.inv(cov2d)
        m2d = torch.stack([fx * x / z + cx, fy * y / z + cy], -1)  # [N, 2]
        d = pix[None] - m2d[:, None]  # [N, P, 2]
        sigma = 0.5 * torch.einsum("npi,nij,npj->np", d, inv, d)
        a = torch.clamp(opacities[keep][:, None] * torch.exp(-sigma), max=0.999)
        a = torch.where(a < 1.0 / 255.0, torch.zeros_like(a), a)
        T = torch.exp(torch.log1p(-a).sum(0))
        alphas.append((1.0 - T).reshape(height, width, 1))
    alphas = torch.stack(alphas, 0)
    return alphas.expand(-1, -1, -1, colors.shape[-1]), alphas, {}
