"""Photometric image loss of 3D Gaussian Splatting: (1 - l) L1 + l (1 - SSIM).

Images are channel-last, as the rasterizer returns them: ``[C, H, W, 3]`` (a batch of C
cameras) or ``[H, W, 3]``; values in [0, 1]. SSIM follows the graphdeco 3DGS implementation:
an 11x11 Gaussian window (sigma 1.5), applied per channel with zero padding ("same" size),
C1 = 0.01^2, C2 = 0.03^2, averaged over all pixels, channels and cameras.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

SSIM_WINDOW = 11
SSIM_SIGMA = 1.5
SSIM_C1 = 0.01**2
SSIM_C2 = 0.03**2


def _as_batch(img: torch.Tensor, name: str) -> torch.Tensor:
    """[H, W, D] or [C, H, W, D] -> [C, H, W, D]."""
    if img.dim() == 3:
        img = img.unsqueeze(0)
    if img.dim() != 4:
        raise ValueError(f"{name} must be [C, H, W, D] or [H, W, D], got shape {tuple(img.shape)}")
    return img


def _check_pair(pred: torch.Tensor, gt: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    pred = _as_batch(pred, "pred")
    gt = _as_batch(gt, "gt")
    if pred.shape != gt.shape:
        raise ValueError(f"pred {tuple(pred.shape)} and gt {tuple(gt.shape)} differ in shape")
    return pred, gt.to(dtype=pred.dtype, device=pred.device)


def l1_loss(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """Mean absolute error. pred, gt: [C, H, W, D] or [H, W, D]. Returns a scalar."""
    pred, gt = _check_pair(pred, gt)
    return (pred - gt).abs().mean()


def _gaussian_kernel_1d(size: int, sigma: float, like: torch.Tensor) -> torch.Tensor:
    x = torch.arange(size, dtype=like.dtype, device=like.device) - (size - 1) / 2.0
    g = torch.exp(-(x**2) / (2.0 * sigma**2))
    return g / g.sum()


SSIM_BLURS = ("conv", "shifts")


def _blur_shifts(m: torch.Tensor, g: torch.Tensor, dim: int) -> torch.Tensor:
    """1D filter ``g`` along ``dim`` of ``m`` (zero padding) as a weighted sum of shifted slices:
    elementwise work that ``torch.compile`` fuses into one kernel per pass, forward and backward."""
    pad = g.shape[0] // 2
    n = m.shape[dim]
    widths = [0, 0] * (m.dim() - 1 - dim % m.dim()) + [pad, pad]
    padded = F.pad(m, widths)
    out = g[0] * padded.narrow(dim, 0, n)
    for i in range(1, g.shape[0]):
        out = out + g[i] * padded.narrow(dim, i, n)
    return out


def ssim_map(
    pred: torch.Tensor,
    gt: torch.Tensor,
    window_size: int = SSIM_WINDOW,
    sigma: float = SSIM_SIGMA,
    blur: str = "conv",
) -> torch.Tensor:
    """Per-pixel SSIM. pred, gt: [C, H, W, D] or [H, W, D] -> [C, H, W, D].

    The Gaussian window is separable, so the 2D filter (zero padding) is applied as a vertical
    then a horizontal 1D pass to all five local moments: the same values as the 2D window up to
    float rounding, with 2 / 11 of its multiply-adds. ``blur="conv"``: each pass is one grouped
    convolution (fastest eager); ``"shifts"``: a weighted sum of shifted slices, for compiled
    use (``train.fuse``), where it becomes one fused kernel per pass instead of a grouped
    convolution that runs far below the memory bandwidth at 800 px."""
    if blur not in SSIM_BLURS:
        raise ValueError(f"blur must be one of {SSIM_BLURS}, got {blur!r}")
    pred, gt = _check_pair(pred, gt)
    D = pred.shape[-1]
    x = pred.permute(0, 3, 1, 2)  # [C, D, H, W]
    y = gt.permute(0, 3, 1, 2)
    g = _gaussian_kernel_1d(window_size, sigma, x)
    G = 5 * D
    pad = window_size // 2
    moments = torch.cat([x, y, x * x, y * y, x * y], dim=1)  # [C, 5D, H, W]
    if blur == "shifts":
        f = _blur_shifts(_blur_shifts(moments, g, 2), g, 3)
    else:
        f = F.conv2d(moments, g.view(1, 1, -1, 1).expand(G, 1, -1, 1), padding=(pad, 0), groups=G)
        f = F.conv2d(f, g.view(1, 1, 1, -1).expand(G, 1, 1, -1), padding=(0, pad), groups=G)
    mu_x, mu_y, e_xx, e_yy, e_xy = f.split(D, dim=1)
    mu_x2, mu_y2, mu_xy = mu_x * mu_x, mu_y * mu_y, mu_x * mu_y
    sig_x = e_xx - mu_x2
    sig_y = e_yy - mu_y2
    sig_xy = e_xy - mu_xy
    num = (2 * mu_xy + SSIM_C1) * (2 * sig_xy + SSIM_C2)
    den = (mu_x2 + mu_y2 + SSIM_C1) * (sig_x + sig_y + SSIM_C2)
    return (num / den).permute(0, 2, 3, 1)


def ssim(pred: torch.Tensor, gt: torch.Tensor, blur: str = "conv") -> torch.Tensor:
    """Mean SSIM (1 for identical images). pred, gt: [C, H, W, D] or [H, W, D]."""
    return ssim_map(pred, gt, blur=blur).mean()


def image_loss(
    pred: torch.Tensor, gt: torch.Tensor, lambda_ssim: float = 0.2, blur: str = "conv"
) -> torch.Tensor:
    """3DGS photometric loss (1 - lambda_ssim) * L1 + lambda_ssim * (1 - SSIM).

    pred, gt: [C, H, W, 3] (or [H, W, 3]), values in [0, 1]. Returns a scalar; the paper's
    weight lambda_image = 10 is applied by the trainer, not here. ``blur``: see ``ssim_map``.
    """
    if not (0.0 <= lambda_ssim <= 1.0) or not math.isfinite(lambda_ssim):
        raise ValueError(f"lambda_ssim must be in [0, 1], got {lambda_ssim}")
    return (1.0 - lambda_ssim) * l1_loss(pred, gt) + lambda_ssim * (1.0 - ssim(pred, gt, blur))
