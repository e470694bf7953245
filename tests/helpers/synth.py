"""Tiny synthetic two-state captures rendered with the project's rasterizer (no assets needed)."""

from __future__ import annotations

import math

import numpy as np
import torch

from structuregs.capture.types import (
    Camera,
    Capture,
    GroundTruth,
    GTJoint,
    GTPart,
    StateCapture,
    View,
)
from structuregs.geometry import look_at
from structuregs.model.types import OrientedBox


def ring_cameras(
    n: int, radius: float, size: int, fov_deg: float = 40.0, seed: int = 0
) -> list[Camera]:
    rng = np.random.default_rng(seed)
    f = 0.5 * size / math.tan(math.radians(fov_deg) / 2)
    K = np.array([[f, 0, size / 2], [0, f, size / 2], [0, 0, 1.0]])
    cams = []
    for i in range(n):
        az = 2 * math.pi * (i + rng.uniform(-0.3, 0.3)) / n
        el = math.radians(rng.uniform(15, 55))
        c = radius * np.array(
            [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)]
        )
        cams.append(Camera(K=K, viewmat=look_at(c, np.zeros(3)), width=size, height=size))
    return cams


def box_gaussians(box: OrientedBox, color, n: int, gen: torch.Generator):
    """Gaussians on the surface of a box (solid color), world frame."""
    u = torch.rand(n, 3, generator=gen) * 2 - 1
    face = torch.randint(0, 3, (n,), generator=gen)
    sign = torch.randint(0, 2, (n,), generator=gen).float() * 2 - 1
    u[torch.arange(n), face] = sign
    h = torch.tensor(box.half_extents, dtype=torch.float32)
    R = torch.tensor(box.rotation, dtype=torch.float32)
    c = torch.tensor(box.center, dtype=torch.float32)
    pts = (u * h) @ R.T + c
    area = 8 * (h[0] * h[1] + h[1] * h[2] + h[0] * h[2])
    sigma = float(0.7 * torch.sqrt(area / n))
    col = torch.tensor(color, dtype=torch.float32).expand(n, 3)
    return pts, sigma, col


def render_views(parts, cams, background=(0.0, 0.0, 0.0)):
    from structuregs.render import rasterization

    rast = rasterization
    means = torch.cat([p[0] for p in parts])
    covs = torch.cat([torch.eye(3).expand(len(p[0]), 3, 3) * p[1] ** 2 for p in parts])
    cols = torch.cat([p[2] for p in parts])
    vm = torch.tensor(np.stack([c.viewmat for c in cams]), dtype=torch.float32)
    Ks = torch.tensor(np.stack([c.K for c in cams]), dtype=torch.float32)
    W, H = cams[0].width, cams[0].height
    with torch.no_grad():
        img, alpha, _ = rast(
            means,
            None,
            None,
            torch.full((len(means),), 0.95),
            cols,
            vm,
            Ks,
            W,
            H,
            covars=covs,
            backgrounds=torch.tensor(background).expand(len(cams), 3),
        )
    views = []
    for i, c in enumerate(cams):
        rgb = (img[i].clamp(0, 1).numpy() * 255).round().astype(np.uint8)
        views.append(View(name=f"v{i:03d}", rgb=rgb, mask=alpha[i, ..., 0].numpy() > 0.5, camera=c))
    return views


def drawer_capture(
    n_views: int = 16, size: int = 48, travel: float = 0.25, seed: int = 0, n_gauss: int = 3000
) -> tuple[Capture, list[OrientedBox]]:
    """A cabinet body (base) and a drawer sliding along +x by ``travel``; returns (capture, gt boxes)."""
    gen = torch.Generator().manual_seed(seed)
    base = OrientedBox(
        center=np.array([0.0, 0.0, 0.0]),
        rotation=np.eye(3),
        half_extents=np.array([0.3, 0.35, 0.3]),
    )
    drawer = OrientedBox(
        center=np.array([0.25, 0.0, 0.1]),
        rotation=np.eye(3),
        half_extents=np.array([0.1, 0.25, 0.08]),
    )
    b = box_gaussians(base, (0.8, 0.5, 0.2), n_gauss, gen)
    d0 = box_gaussians(drawer, (0.2, 0.4, 0.9), n_gauss // 2, gen)
    d1 = (d0[0] + torch.tensor([travel, 0.0, 0.0]), d0[1], d0[2])
    cams0 = ring_cameras(n_views, 2.2, size, seed=seed)
    cams1 = ring_cameras(n_views, 2.2, size, seed=seed + 1)
    s0 = StateCapture("start", render_views([b, d0], cams0))
    s1 = StateCapture("end", render_views([b, d1], cams1))
    gt = GroundTruth(
        joints=[
            GTJoint(
                "drawer_joint", "prismatic", np.array([1.0, 0, 0]), drawer.center, travel, "drawer"
            )
        ],
        parts=[GTPart("base", None, False), GTPart("drawer", None, True, "drawer_joint")],
    )
    cap = Capture(states=(s0, s1), gt=gt, meta={"gaussians": [b, d0]})
    return cap, [base, drawer]
