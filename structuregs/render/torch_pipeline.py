"""The torch backend of ``rasterization``: project the Gaussians (:mod:`.geometry`), evaluate
their colours (SH, as gsplat does: + 0.5, clamped at 0) or depths for the render mode, and
composite them with the pure-PyTorch rasterizer (:mod:`.torch_backend`). Arguments are the
checked ones of :func:`structuregs.render.api.rasterization`."""

from __future__ import annotations

import torch

from .geometry import camera_centers, project_gaussians, quat_scale_to_covar
from .sh import spherical_harmonics
from .torch_backend import rasterize_to_pixels


def _features(means, colors, viewmats, sh_degree, render_mode, proj, backgrounds):
    """What is composited per camera and Gaussian for ``render_mode`` -> (features [C, N, X],
    backgrounds [C, X] or None): colours (SH evaluated towards each camera), depth appended or
    alone."""
    n_cam = viewmats.shape[0]
    if sh_degree is None:
        feats = colors if colors.dim() == 3 else colors[None].expand(n_cam, -1, -1)
    else:
        dirs = means[None, :, :] - camera_centers(viewmats)[:, None, :]  # [C, N, 3]
        shs = colors if colors.dim() == 4 else colors[None].expand(n_cam, -1, -1, -1)
        feats = torch.clamp_min(spherical_harmonics(sh_degree, dirs, shs) + 0.5, 0.0)

    bgs = backgrounds
    if render_mode in ("RGB+D", "RGB+ED"):
        feats = torch.cat([feats, proj.depths[..., None]], dim=-1)
        if bgs is not None:
            bgs = torch.cat([bgs, torch.zeros_like(bgs[:, :1])], dim=-1)
    elif render_mode in ("D", "ED"):
        feats = proj.depths[..., None]
        if bgs is not None:
            bgs = torch.zeros_like(bgs[:, :1])
    return feats, bgs


def rasterization_torch(
    means,
    quats,
    scales,
    opacities,
    colors,
    viewmats,
    Ks,
    width,
    height,
    near_plane,
    far_plane,
    eps2d,
    radius_clip,
    sh_degree,
    backgrounds,
    render_mode,
    covars,
    tile_size,
    rasterize_mode,
    max_pairs,
):
    n = means.shape[0]
    n_cam = viewmats.shape[0]
    if covars is None:
        covars = quat_scale_to_covar(quats, scales)
    else:
        # gsplat reads only the upper triangle (gradients land there too); do the same
        covars = torch.triu(covars) + torch.triu(covars, diagonal=1).transpose(-1, -2)
    proj = project_gaussians(
        means,
        covars,
        viewmats,
        Ks,
        width,
        height,
        eps2d=eps2d,
        near_plane=near_plane,
        far_plane=far_plane,
        radius_clip=radius_clip,
        opacities=opacities,
        calc_compensations=(rasterize_mode == "antialiased"),
    )
    opac = opacities[None, :].expand(n_cam, n)
    if proj.compensations is not None:
        opac = opac * proj.compensations

    feats, bgs = _features(means, colors, viewmats, sh_degree, render_mode, proj, backgrounds)
    render_colors, render_alphas = rasterize_to_pixels(
        proj.means2d,
        proj.conics,
        feats,
        opac,
        proj.radii,
        proj.depths,
        width,
        height,
        backgrounds=bgs,
        max_pairs=max_pairs,
    )
    if render_mode in ("ED", "RGB+ED"):
        render_colors = torch.cat(
            [render_colors[..., :-1], render_colors[..., -1:] / render_alphas.clamp(min=1e-10)],
            dim=-1,
        )
    meta = {
        "radii": proj.radii,
        "means2d": proj.means2d,
        "depths": proj.depths,
        "conics": proj.conics,
        "opacities": opac,
        "width": width,
        "height": height,
        "tile_size": tile_size,
        "n_cameras": n_cam,
        "n_batches": 1,
        "camera_ids": None,
        "gaussian_ids": None,
        "backend": "torch",
    }
    return render_colors, render_alphas, meta
