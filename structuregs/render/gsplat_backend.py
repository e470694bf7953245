"""The gsplat backend: gsplat 1.5.3's CUDA kernels (CUDA only).

Imported lazily by ``structuregs.render.api`` so that CPU-only use never touches gsplat's CUDA
extension (which would start a JIT compile wherever an nvcc is found).

``rasterization_gsplat`` runs gsplat's own stages (``fully_fused_projection``, ``isect_tiles``,
``isect_offset_encode``, ``spherical_harmonics``, ``rasterize_to_pixels``) in the order and
with the arguments ``gsplat.rasterization`` gives them for what this package uses (pinhole
cameras, ``packed=False``, one device). It differs in two places only, both of which make the
host wait for the device in ``gsplat.rasterization`` at every call:

- the covariances' upper triangle is taken with an index tensor kept on the device, where
  ``gsplat.rasterization`` indexes with Python lists (two uploads from pageable memory);
- the camera centres for the SH directions are ``-R^T t`` of the view matrices, where
  ``gsplat.rasterization`` inverts them with ``torch.inverse`` (a solver call that checks its
  result on the host).

A training step renders two batches (the images and the structure images), so these were four
of its six waits. ``gsplat_call`` gives the arguments of the equivalent ``gsplat.rasterization``
call, which the GPU parity tests compare against.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import Tensor

_TRIU = (0, 1, 2, 4, 5, 8)  # (0,0) (0,1) (0,2) (1,1) (1,2) (2,2) of a flattened 3x3
_TRIU_INDEX: dict[torch.device, Tensor] = {}

# gsplat 1.5.3's rasterize_to_pixels takes at most this many channels per launch (its default
# channel_chunk); wider colours go through gsplat.rasterization, which splits them
_MAX_CHANNELS = 32


def gsplat_call(
    means: Tensor,  # [N, 3]
    quats: Tensor | None,  # [N, 4]
    scales: Tensor | None,  # [N, 3]
    opacities: Tensor,  # [N]
    colors: Tensor,  # [(C,) N, D] or [(C,) N, K, 3]
    viewmats: Tensor,  # [C, 4, 4]
    Ks: Tensor,  # [C, 3, 3]
    width: int,
    height: int,
    *,
    near_plane: float,
    far_plane: float,
    eps2d: float,
    radius_clip: float,
    sh_degree: int | None,
    backgrounds: Tensor | None,  # [C, D]
    render_mode: str,
    covars: Tensor | None,  # [N, 3, 3]
    absgrad: bool,
    tile_size: int,
    rasterize_mode: str,
) -> tuple[tuple, dict[str, Any]]:
    """Positional and keyword arguments of the ``gsplat.rasterization`` call (no device check)."""
    if covars is not None:
        quats, scales = None, None
    args = (means, quats, scales, opacities, colors, viewmats, Ks, width, height)
    kwargs = {
        "near_plane": near_plane,
        "far_plane": far_plane,
        "radius_clip": radius_clip,
        "eps2d": eps2d,
        "sh_degree": sh_degree,
        "packed": False,
        "tile_size": tile_size,
        "backgrounds": backgrounds,
        "render_mode": render_mode,
        "absgrad": absgrad,
        "rasterize_mode": rasterize_mode,
        "covars": covars,
    }
    return args, kwargs


def covariance_triu(covars: Tensor) -> Tensor:
    """[..., 3, 3] symmetric -> [..., 6] upper triangle (xx, xy, xz, yy, yz, zz), gsplat's layout;
    the index lives on the covariances' device, uploaded once per device."""
    index = _TRIU_INDEX.get(covars.device)
    if index is None:
        index = torch.tensor(_TRIU, device=covars.device)
        _TRIU_INDEX[covars.device] = index
    return covars.flatten(-2).index_select(-1, index)


def camera_centres(viewmats: Tensor) -> Tensor:
    """World positions [..., C, 3] of world-to-camera rigid transforms [..., C, 4, 4]: -R^T t."""
    R, t = viewmats[..., :3, :3], viewmats[..., :3, 3:]
    return -(R.transpose(-1, -2) @ t).squeeze(-1)


def rasterization_gsplat(*args: Any, **kwargs: Any) -> tuple[Tensor, Tensor, dict[str, Any]]:
    """gsplat's rasterization with this package's arguments (see the module docstring)."""
    call_args, call_kwargs = gsplat_call(*args, **kwargs)
    means = call_args[0]
    if means.device.type != "cuda":  # the dispatcher checks this too; never hand gsplat CPU tensors
        raise ValueError(f"gsplat backend got tensors on {means.device}; it needs CUDA tensors")
    colors, covars = call_args[4], call_kwargs["covars"]
    channels = 3 if call_kwargs["sh_degree"] is not None else colors.shape[-1]
    depth = call_kwargs["render_mode"] in ("D", "ED", "RGB+D", "RGB+ED")
    if covars is None or channels + depth > _MAX_CHANNELS:
        import gsplat

        return gsplat.rasterization(*call_args, **call_kwargs)
    return _rasterize(*call_args, **call_kwargs)


def _rasterize(
    means: Tensor,  # [..., N, 3]
    quats: None,
    scales: None,
    opacities: Tensor,  # [..., N]
    colors: Tensor,  # [..., (C,) N, D] or [..., (C,) N, K, 3]
    viewmats: Tensor,  # [..., C, 4, 4]
    Ks: Tensor,  # [..., C, 3, 3]
    width: int,
    height: int,
    *,
    near_plane: float,
    far_plane: float,
    radius_clip: float,
    eps2d: float,
    sh_degree: int | None,
    packed: bool,
    tile_size: int,
    backgrounds: Tensor | None,
    render_mode: str,
    absgrad: bool,
    rasterize_mode: str,
    covars: Tensor,  # [..., N, 3, 3]
) -> tuple[Tensor, Tensor, dict[str, Any]]:
    from gsplat.cuda._wrapper import (
        fully_fused_projection,
        isect_offset_encode,
        isect_tiles,
        rasterize_to_pixels,
        spherical_harmonics,
    )

    batch_dims = means.shape[:-2]
    nb = len(batch_dims)
    N, C = means.shape[-2], viewmats.shape[-3]
    images = math.prod(batch_dims) * C
    radii, means2d, depths, conics, compensations = fully_fused_projection(
        means,
        covariance_triu(covars),
        None,
        None,
        viewmats,
        Ks,
        width,
        height,
        eps2d=eps2d,
        packed=False,
        near_plane=near_plane,
        far_plane=far_plane,
        radius_clip=radius_clip,
        calc_compensations=rasterize_mode == "antialiased",
        camera_model="pinhole",
        opacities=opacities,
    )
    opacities = torch.broadcast_to(opacities[..., None, :], batch_dims + (C, N))
    if compensations is not None:
        opacities = opacities * compensations
    meta: dict[str, Any] = {
        "batch_ids": None,
        "camera_ids": None,
        "gaussian_ids": None,
        "radii": radii,
        "means2d": means2d,
        "depths": depths,
        "conics": conics,
        "opacities": opacities,
    }
    if sh_degree is None:
        if colors.dim() == nb + 2:
            colors = torch.broadcast_to(colors[..., None, :, :], batch_dims + (C, N, -1))
    else:
        dirs = means[..., None, :, :] - camera_centres(viewmats)[..., None, :]  # [..., C, N, 3]
        shs = colors
        if colors.dim() == nb + 3:
            shs = torch.broadcast_to(colors[..., None, :, :, :], batch_dims + (C, N, -1, 3))
        colors = spherical_harmonics(sh_degree, dirs, shs, masks=(radii > 0).all(dim=-1))
        colors = torch.clamp_min(colors + 0.5, 0.0)
    if render_mode in ("RGB+D", "RGB+ED"):
        colors = torch.cat((colors, depths[..., None]), dim=-1)
        if backgrounds is not None:
            zero = backgrounds.new_zeros(batch_dims + (C, 1))
            backgrounds = torch.cat([backgrounds, zero], dim=-1)
    elif render_mode in ("D", "ED"):
        colors = depths[..., None]
        if backgrounds is not None:
            backgrounds = backgrounds.new_zeros(batch_dims + (C, 1))
    tile_width = math.ceil(width / float(tile_size))
    tile_height = math.ceil(height / float(tile_size))
    tiles_per_gauss, isect_ids, flatten_ids = isect_tiles(
        means2d, radii, depths, tile_size, tile_width, tile_height, packed=False, n_images=images
    )
    isect_offsets = isect_offset_encode(isect_ids, images, tile_width, tile_height)
    isect_offsets = isect_offsets.reshape(batch_dims + (C, tile_height, tile_width))
    meta.update(
        {
            "tile_width": tile_width,
            "tile_height": tile_height,
            "tiles_per_gauss": tiles_per_gauss,
            "isect_ids": isect_ids,
            "flatten_ids": flatten_ids,
            "isect_offsets": isect_offsets,
            "width": width,
            "height": height,
            "tile_size": tile_size,
            "n_batches": math.prod(batch_dims),
            "n_cameras": C,
        }
    )
    render_colors, render_alphas = rasterize_to_pixels(
        means2d,
        conics,
        colors,
        opacities,
        width,
        height,
        tile_size,
        isect_offsets,
        flatten_ids,
        backgrounds=backgrounds,
        packed=False,
        absgrad=absgrad,
    )
    if render_mode in ("ED", "RGB+ED"):
        expected = render_colors[..., -1:] / render_alphas.clamp(min=1e-10)
        render_colors = torch.cat([render_colors[..., :-1], expected], dim=-1)
    return render_colors, render_alphas, meta
