"""One part's Gaussians rendered alone ("RGB+ED": colour, expected depth and its spread) at the
cameras that TSDF fusion integrates."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from structuregs.capture.types import Camera
from structuregs.mesh.config import MeshConfig
from structuregs.model.types import PartGaussians


@dataclass
class RenderedView:
    """One rendered view of one part: rgb [H, W, 3] float in [0, 1], depth [H, W] z-depth (m),
    alpha [H, W] in [0, 1], the camera (in the part's state-0 frame) and optionally the per-pixel
    standard deviation of the blended Gaussian depths (m)."""

    camera: Camera
    rgb: np.ndarray  # [H, W, 3]
    depth: np.ndarray  # [H, W]
    alpha: np.ndarray  # [H, W]
    depth_std: np.ndarray | None = None  # [H, W] spread of the blended depths, if known
    front_depth: np.ndarray | None = None  # [H, W] soft minimum of the blended depths, if known
    measured_depth: np.ndarray | None = None  # [H, W] the capture's z-depth there, 0 = unknown


# softness of the front depth, as a fraction of the part's size: small enough that a surface
# holding a tenth of a pixel's opacity moves it by ~2 % of the part, large enough that the part's
# far side (exp(-1 / 0.02)) stays within float32
FRONT_SOFTNESS = 0.02

RenderFn = Callable[[PartGaussians, Sequence[Camera], MeshConfig], list[RenderedView]]


# ----------------------------------------------------------------------------- rendering


def render_part_views(
    gaussians: PartGaussians, cameras: Sequence[Camera], cfg: MeshConfig
) -> list[RenderedView]:
    """Render one part's Gaussians alone at ``cameras`` with the project rasterizer.

    One call per batch renders 5 features per Gaussian, its view-dependent color (SH evaluated
    here exactly as the rasterizer does: + 0.5, clamped at 0), its camera depth z and z^2, in
    "RGB+ED" mode. The expected depth is the depth; E[z^2] - E[z]^2 gives the depth spread
    per pixel, which flags pixels that blend a front and a back surface (their expected depth
    lies inside the part); ``RenderedView.depth_std`` carries it. A sixth feature,
    exp(-(z - z0) / s) with z0 the camera's nearest Gaussian and s = ``FRONT_SOFTNESS`` x the
    part's size, gives the soft minimum z0 - s log(E[exp(-(z - z0) / s)]) of the blended
    depths (``RenderedView.front_depth``): between the nearest blended depth and the expected
    one, near the first surface that holds most of the pixel's opacity. Fusion carves the space
    in front of it where the spread keeps the expected depth out (the inside of a drawer seen
    through Gaussians spread in depth).
    """
    import torch

    from structuregs.render import rasterization
    from structuregs.render.sh import spherical_harmonics

    dev = torch.device(cfg.device)
    f32: dict[str, Any] = {"dtype": torch.float32, "device": dev}
    means = torch.as_tensor(gaussians.means, **f32)  # [N, 3]
    covars = torch.as_tensor(gaussians.covars, **f32)  # [N, 3, 3]
    opac = torch.as_tensor(gaussians.opacities, **f32)  # [N]
    sh = torch.as_tensor(gaussians.sh, **f32)  # [N, K, 3]
    extent = float(np.ptp(np.asarray(gaussians.means, float), axis=0).max()) if len(means) else 1.0
    soft = max(FRONT_SOFTNESS * extent, 1e-4)  # m; exp(-extent / soft) = e^-50 stays in float32
    out: dict[int, RenderedView] = {}
    groups: dict[tuple[int, int], list[int]] = {}
    for i, c in enumerate(cameras):
        groups.setdefault((c.width, c.height), []).append(i)
    for (w, h), ids in groups.items():
        for s in range(0, len(ids), cfg.camera_batch):
            batch = ids[s : s + cfg.camera_batch]
            V = torch.as_tensor(np.stack([cameras[i].viewmat for i in batch]), **f32)  # [C, 4, 4]
            K = torch.as_tensor(np.stack([cameras[i].K for i in batch]), **f32)  # [C, 3, 3]
            with torch.no_grad():
                centers = -torch.einsum("cji,cj->ci", V[:, :3, :3], V[:, :3, 3])  # [C, 3]
                dirs = means[None] - centers[:, None]  # [C, N, 3]
                rgb = torch.clamp_min(
                    spherical_harmonics(
                        gaussians.sh_degree, dirs, sh[None].expand(len(batch), -1, -1, -1)
                    )
                    + 0.5,
                    0.0,
                )  # [C, N, 3]
                z = torch.einsum("cj,nj->cn", V[:, 2, :3], means) + V[:, 2, 3][:, None]  # [C, N]
                visible = torch.where(z > 1e-3, z, torch.full_like(z, float("inf")))
                z0 = visible.min(dim=1, keepdim=True).values  # [C, 1] nearest Gaussian
                z0 = torch.where(torch.isfinite(z0), z0, torch.zeros_like(z0))
                front = torch.exp(-torch.clamp_min(z - z0, 0.0) / soft)  # [C, N]
                feats = torch.cat(
                    [rgb, z[..., None], (z * z)[..., None], front[..., None]], dim=-1
                )  # [C, N, 6]
                colors, alphas, _ = rasterization(
                    means, None, None, opac, feats, V, K, w, h, render_mode="RGB+ED", covars=covars,
                    backend=cfg.backend,
                )  # fmt: skip
            col, alp = colors.cpu().numpy().astype(np.float64), alphas.cpu().numpy()[..., 0]
            for k, i in enumerate(batch):
                a = np.maximum(alp[k], 1e-10)
                ez, ez2 = col[k, ..., 3] / a, col[k, ..., 4] / a
                std = np.sqrt(np.maximum(ez2 - ez * ez, 0.0))
                ef = np.maximum(col[k, ..., 5] / a, 1e-30)
                front = float(z0[k, 0]) - soft * np.log(np.minimum(ef, 1.0))
                out[i] = RenderedView(
                    cameras[i],
                    np.clip(col[k, ..., :3], 0, 1),
                    col[k, ..., 6],
                    alp[k],
                    depth_std=std,
                    front_depth=front,
                )
    return [out[i] for i in range(len(cameras))]
