"""Tiny scenes for renderer tests (imported by the test modules of this folder): a few Gaussians in front of an OpenCV pinhole camera."""

from __future__ import annotations

import math

import torch

from structuregs.geometry import look_at


def intrinsics(width: int, height: int, fov_deg: float = 60.0, dtype=torch.float32) -> torch.Tensor:
    f = 0.5 * width / math.tan(math.radians(fov_deg) / 2)
    return torch.tensor([[f, 0.0, width / 2], [0.0, f, height / 2], [0.0, 0.0, 1.0]], dtype=dtype)


def random_scene(
    n: int,
    n_cam: int = 2,
    width: int = 16,
    height: int = 16,
    seed: int = 0,
    dtype=torch.float32,
    log_scale=(-3.5, -2.0),
):
    """n Gaussians in [-0.5, 0.5]^3 seen by n_cam cameras on a circle of radius 2.5."""
    g = torch.Generator().manual_seed(seed)
    means = torch.rand(n, 3, generator=g, dtype=dtype) - 0.5
    quats = torch.randn(n, 4, generator=g, dtype=dtype)
    scales = torch.exp(torch.empty(n, 3, dtype=dtype).uniform_(*log_scale, generator=g))
    opacities = torch.rand(n, generator=g, dtype=dtype) * 0.85 + 0.1
    colors = torch.rand(n, 3, generator=g, dtype=dtype)
    vms, ks = [], []
    for c in range(n_cam):
        ang = 2 * math.pi * c / max(n_cam, 1) + 0.3
        eye = (2.5 * math.cos(ang), 2.5 * math.sin(ang), 0.8)
        vms.append(torch.as_tensor(look_at(eye, (0.0, 0.0, 0.0))).to(dtype))
        ks.append(intrinsics(width, height, dtype=dtype))
    return {
        "means": means,
        "quats": quats,
        "scales": scales,
        "opacities": opacities,
        "colors": colors,
        "viewmats": torch.stack(vms),
        "Ks": torch.stack(ks),
        "width": width,
        "height": height,
    }
