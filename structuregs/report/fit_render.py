"""Render a FitResult's Gaussians (all parts, either state) at capture cameras, for the report."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from structuregs.capture.types import Camera
from structuregs.model.types import FitResult


def fit_gaussians_at_state(fit: FitResult, state: int):
    """Concatenate all parts' Gaussians in the world frame at ``state`` (0 or 1).

    Returns numpy arrays (means [N,3], covars [N,3,3], opacities [N], sh [N,K,3], part ids [N]).
    """
    means, covars, opac, sh, ids = [], [], [], [], []
    for part in fit.parts:
        g = part.gaussians
        if g is None or len(g) == 0:
            continue
        m, c = g.means, g.covars
        if state == 1:
            R, t = part.motion.R, part.motion.t
            m = m @ R.T + t
            c = R @ c @ R.T
        means.append(m)
        covars.append(c)
        opac.append(g.opacities)
        sh.append(g.sh)
        ids.append(np.full(len(g), part.id))
    if not means:
        raise ValueError("the fit has no Gaussians to render")
    kmax = max(s.shape[1] for s in sh)
    sh = [np.pad(s, ((0, 0), (0, kmax - s.shape[1]), (0, 0))) for s in sh]
    return (
        np.concatenate(means),
        np.concatenate(covars),
        np.concatenate(opac),
        np.concatenate(sh),
        np.concatenate(ids),
    )


def render_fit(
    fit: FitResult, cameras: Sequence[Camera], state: int, background: float = 1.0
) -> np.ndarray:
    """[C, H, W, 3] uint8 renders of the whole fitted object (all cameras must share a size)."""
    import torch

    from structuregs.render import rasterization

    means, covars, opac, sh, _ = fit_gaussians_at_state(fit, state)
    dev = "cuda" if torch.cuda.is_available() else "cpu"
    f32: dict[str, Any] = dict(dtype=torch.float32, device=dev)
    W, H = cameras[0].width, cameras[0].height
    out = []
    with torch.no_grad():
        for cam in cameras:
            colors, _, _ = rasterization(
                torch.as_tensor(means, **f32),
                None,
                None,
                torch.as_tensor(opac, **f32),
                torch.as_tensor(sh, **f32),
                torch.as_tensor(cam.viewmat, **f32)[None],
                torch.as_tensor(cam.K, **f32)[None],
                W,
                H,
                sh_degree=int(round(np.sqrt(sh.shape[1]))) - 1,
                covars=torch.as_tensor(covars, **f32),
                backgrounds=torch.full((1, 3), background, **f32),
            )
            out.append((colors[0, ..., :3].clamp(0, 1).cpu().numpy() * 255 + 0.5).astype(np.uint8))
    return np.stack(out)
