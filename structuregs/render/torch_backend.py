"""Pure-PyTorch rasterizer of projected Gaussians, following gsplat 1.5.3's compositing rules.

Per pixel, Gaussians are composited front to back in depth order (stable for ties):
``alpha = min(0.999, opacity * exp(-sigma))``; a Gaussian with ``sigma < 0`` or
``alpha < 1/255`` is skipped; the pixel stops, exclusively, at the first Gaussian after which the
transmittance would drop to 1e-4 or below; ``color = sum(alpha_i T_i c_i) + T * background`` and
``render_alpha = 1 - T``.

How it is made fast without a custom kernel: instead of looping over Gaussians, the rasterizer
enumerates, row by row, the pixels inside each Gaussian's alpha >= 1/255 ellipse (gsplat's tiles
and opacity-aware boxes are supersets of it, so no pixel gsplat would shade is missed),
drops the pairs below the alpha threshold, sorts the rest by (image, pixel, depth), and turns the
front-to-back product of (1 - alpha) into a segmented prefix sum of log(1 - alpha) (in float64).
The backward pass is analytic (like gsplat's kernel), so autograd stores no per-pair graph.
Pairs are processed in bands of image rows so memory stays bounded for large images
(``max_pairs`` candidates at a time); when everything fits in one band, the forward's pairs are
reused by the backward pass instead of being rebuilt.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import Tensor

from .geometry import ALPHA_THRESHOLD

MAX_ALPHA = 0.999  # gsplat clamps alpha here so that T never reaches exactly 0
T_STOP = 1e-4  # a pixel is done before its transmittance would reach this (gsplat)
LOG_T_STOP = math.log(T_STOP)
SIGMA_MARGIN = 1e-3  # candidate ellipses are this much (in sigma) larger than the alpha cut-off
DEFAULT_MAX_PAIRS = 1 << 22  # candidate (pixel, Gaussian) pairs held at once (~300 MB peak)


class _Table(NamedTuple):
    """Visible Gaussians of all images, ordered by (image, depth), as contiguous columns."""

    ids: Tensor  # [G] int64, index into the flattened [I * N] Gaussians
    mx: Tensor  # [G] mean2d x
    my: Tensor  # [G] mean2d y
    ca: Tensor  # [G] conic a
    cb: Tensor  # [G] conic b
    cc: Tensor  # [G] conic c
    op: Tensor  # [G] opacity
    img: Tensor  # [G] int64 image index
    rx: Tensor  # [G] radius x (float)
    ry: Tensor  # [G] radius y


class _Pairs(NamedTuple):
    lid: Tensor  # [M] index into the table (in (image, depth) order)
    pix: Tensor  # [M] index into the flattened [I * H * W] pixels; sorted
    first: Tensor  # [M] position of the first pair of the same pixel
    last: Tensor  # [M] position of the last pair of the same pixel


def _table(
    means2d: Tensor, conics: Tensor, opacities: Tensor, radii: Tensor, depths: Tensor
) -> _Table:
    n_img, n = depths.shape
    visible = (radii > 0).all(dim=-1)  # [I, N]
    key = torch.where(visible, depths, torch.full_like(depths, float("inf")))
    order = torch.sort(key, dim=-1, stable=True).indices  # [I, N]; ties keep index order (gsplat)
    flat = order + torch.arange(n_img, device=depths.device)[:, None] * n
    ids = flat[torch.gather(visible, 1, order)]  # image-major, then depth
    m2d = means2d.reshape(-1, 2).index_select(0, ids)
    con = conics.reshape(-1, 3).index_select(0, ids)
    rad = radii.reshape(-1, 2).index_select(0, ids).to(means2d.dtype)
    mx, my, ca, cb, cc = (
        t.contiguous() for t in (m2d[:, 0], m2d[:, 1], con[:, 0], con[:, 1], con[:, 2])
    )
    op = opacities.reshape(-1).index_select(0, ids)
    img = torch.div(ids, n, rounding_mode="floor")
    return _Table(ids, mx, my, ca, cb, cc, op, img, rad[:, 0].contiguous(), rad[:, 1].contiguous())


def _index_add_rows(dst: Tensor, index: Tensor, src: Tensor) -> None:
    """dst[index[k]] += src[k] for a 2D dst [R, D], src [M, D].

    On CPU, index_add_ of 2D rows is ~10x slower than D 1D index_adds on column views.
    """
    if dst.device.type != "cpu":
        dst.index_add_(0, index, src)
        return
    for d in range(dst.shape[1]):
        dst[:, d].index_add_(0, index, src[:, d])


def _index_add_columns(dst: Tensor, index: Tensor, columns: list[Tensor]) -> None:
    """dst[index[k], j] += columns[j][k] for a 2D dst [R, J] and J vectors [M]."""
    if dst.device.type != "cpu":
        dst.index_add_(0, index, torch.stack(columns, dim=-1))
        return
    for j, col in enumerate(columns):
        dst[:, j].index_add_(0, index, col)


def _index_dtype(n: int) -> torch.dtype:
    return torch.int32 if n < 2**31 - 1 else torch.int64


def _build_pairs(
    tab: _Table, n_img: int, width: int, height: int, row0: int, row1: int
) -> _Pairs | None:
    """(pixel, Gaussian) pairs with alpha >= 1/255 in rows [row0, row1), sorted by (pixel, depth)."""
    dev = tab.mx.device
    dt = tab.mx.dtype
    # Candidates: pixel centers inside the ellipse sigma <= ln(opacity * 255) (+ a margin for
    # float error), i.e. where alpha >= 1/255; enumerated row by row, so far fewer than the
    # bounding box's pixels. The exact alpha test below decides.
    s_max = torch.log(torch.clamp(tab.op / ALPHA_THRESHOLD, min=1.0)) + SIGMA_MARGIN
    det = torch.clamp(tab.ca * tab.cc - tab.cb * tab.cb, min=1e-30)
    half_y = torch.minimum(
        torch.sqrt(2.0 * s_max * tab.ca / det), tab.ry
    )  # |dy| bound (Sigma_yy = a / det)
    y0 = torch.ceil(tab.my - half_y - 0.5).clamp(min=row0)
    y1 = torch.floor(tab.my + half_y - 0.5).clamp(max=row1 - 1)
    n_rows = (y1 - y0 + 1).clamp(min=0).long()
    total_rows = int(n_rows.sum())
    if total_rows == 0:
        return None
    r_lid = torch.repeat_interleave(n_rows, output_size=total_rows)  # [R] table index per row
    r_start = torch.cumsum(n_rows, 0) - n_rows
    r_py = y0.long().index_select(0, r_lid) + (
        torch.arange(total_rows, device=dev) - r_start.index_select(0, r_lid)
    )
    # Row's x-interval: 0.5 a dx^2 + b dx dy + 0.5 c dy^2 <= s with dx = mx - px, dy = my - py.
    ca, cb, cc = (t.index_select(0, r_lid) for t in (tab.ca, tab.cb, tab.cc))
    s_row = s_max.index_select(0, r_lid)
    dy = tab.my.index_select(0, r_lid) - (r_py.to(dt) + 0.5)
    disc = cb * cb * dy * dy - ca * (cc * dy * dy - 2.0 * s_row)
    root = torch.sqrt(torch.clamp(disc, min=0.0))
    mx = tab.mx.index_select(0, r_lid)
    x0 = torch.ceil(mx - (-cb * dy + root) / ca - 0.5).clamp(min=0)
    x1 = torch.floor(mx - (-cb * dy - root) / ca - 0.5).clamp(max=width - 1)
    n_px = torch.where(disc >= 0, (x1 - x0 + 1).clamp(min=0), torch.zeros_like(x0)).long()
    del ca, cb, cc, s_row, dy, disc, root, mx, x1
    total = int(n_px.sum())
    if total == 0:
        return None
    idx = _index_dtype(max(total, n_img * height * width))
    rid = torch.repeat_interleave(n_px.to(idx), output_size=total)  # [M] row entry per candidate
    start = (torch.cumsum(n_px, 0) - n_px).to(idx)
    px = x0.to(idx).index_select(0, rid) + (
        torch.arange(total, device=dev, dtype=idx) - start.index_select(0, rid)
    )
    py = r_py.to(idx).index_select(0, rid)
    lid = r_lid.to(idx).index_select(0, rid)
    del rid, start
    dx = tab.mx.index_select(0, lid) - (px.to(tab.mx.dtype) + 0.5)
    dy = tab.my.index_select(0, lid) - (py.to(tab.mx.dtype) + 0.5)
    sigma = 0.5 * (tab.ca.index_select(0, lid) * dx * dx + tab.cc.index_select(0, lid) * dy * dy)
    sigma += tab.cb.index_select(0, lid) * dx * dy
    alpha = tab.op.index_select(0, lid) * torch.exp(-sigma)  # clamping at 0.999 cannot drop a pair
    keep = torch.nonzero((sigma >= 0) & (alpha >= ALPHA_THRESHOLD)).squeeze(1)
    del dx, dy, sigma, alpha
    if keep.numel() == 0:
        return None
    pix = (tab.img.to(idx).index_select(0, lid) * height + py) * width + px
    pix = pix.index_select(0, keep)
    lid = lid.index_select(0, keep)
    # lid is already in (image, depth) order, so a stable sort by pixel gives (pixel, depth).
    pix, perm = torch.sort(pix, stable=True)
    lid = lid.index_select(0, perm)
    m_pairs = pix.numel()
    is_first = torch.ones(m_pairs, dtype=torch.bool, device=dev)
    is_first[1:] = pix[1:] != pix[:-1]
    seg = torch.cumsum(is_first, 0, dtype=idx) - 1
    first_pos = torch.nonzero(is_first).squeeze(1).to(idx)
    last_pos = torch.cat([first_pos[1:] - 1, torch.full((1,), m_pairs - 1, device=dev, dtype=idx)])
    return _Pairs(lid, pix, first_pos.index_select(0, seg), last_pos.index_select(0, seg))


class _Weights(NamedTuple):
    alpha: Tensor  # [M]
    vis: Tensor  # [M] exp(-sigma)
    trans: Tensor  # [M] transmittance before the Gaussian
    weight: Tensor  # [M] alpha * T for contributing pairs, 0 after the pixel is done
    active: Tensor  # [M] bool, contributing and alpha not clamped (gradients flow)
    dx: Tensor  # [M]
    dy: Tensor  # [M]


def _weights(pairs: _Pairs, tab: _Table, width: int, height: int) -> _Weights:
    lid, pix = pairs.lid, pairs.pix
    dt = tab.mx.dtype
    q = torch.div(pix, width, rounding_mode="floor")
    px = (pix - q * width).to(dt) + 0.5
    py = (q % height).to(dt) + 0.5
    dx = tab.mx.index_select(0, lid) - px
    dy = tab.my.index_select(0, lid) - py
    sigma = 0.5 * (tab.ca.index_select(0, lid) * dx * dx + tab.cc.index_select(0, lid) * dy * dy)
    sigma += tab.cb.index_select(0, lid) * dx * dy
    vis = torch.exp(-sigma)
    raw = tab.op.index_select(0, lid) * vis
    alpha = torch.clamp(raw, max=MAX_ALPHA)
    log1m = torch.log1p(-alpha).double()
    cum = torch.cumsum(log1m, 0)
    log_t_incl = cum - (cum - log1m).index_select(0, pairs.first)  # segmented inclusive prefix sum
    contributes = log_t_incl > LOG_T_STOP
    trans = torch.exp(log_t_incl - log1m).to(dt)
    weight = torch.where(contributes, alpha * trans, torch.zeros_like(alpha))
    active = contributes & (raw <= MAX_ALPHA)
    return _Weights(alpha, vis, trans, weight, active, dx, dy)


def _bands(tab: _Table, width: int, height: int, max_pairs: int) -> list[tuple[int, int]]:
    """Bands of image rows [row0, row1) holding about max_pairs candidate pairs each.

    Each Gaussian adds its (clipped) box width to every row its box covers; rows are then
    grouped greedily. A single row is never split, so one band may exceed max_pairs.
    """
    if tab.ids.numel() == 0:
        return [(0, height)]
    y0 = torch.floor(tab.my - tab.ry - 0.5).clamp(0, height - 1).long()
    y1 = torch.ceil(tab.my + tab.ry - 0.5).clamp(0, height - 1).long()
    x0 = torch.floor(tab.mx - tab.rx - 0.5).clamp(0, width - 1)
    x1 = torch.ceil(tab.mx + tab.rx - 0.5).clamp(0, width - 1)
    row_w = (x1 - x0 + 1).double()
    diff = torch.zeros(height + 1, dtype=torch.float64, device=tab.mx.device)
    diff.index_add_(0, y0, row_w)
    diff.index_add_(0, y1 + 1, -row_w)
    per_row = torch.cumsum(diff[:height], 0).clamp(min=0)
    if float(per_row.sum()) <= max_pairs:
        return [(0, height)]
    bands, row0, acc = [], 0, 0.0
    for r, c in enumerate(per_row.tolist()):
        if r > row0 and acc + c > max_pairs:
            bands.append((row0, r))
            row0, acc = r, 0.0
        acc += c
    bands.append((row0, height))
    return bands


class _RasterizeToPixels(torch.autograd.Function):
    @staticmethod
    def forward(
        ctx,
        means2d,
        conics,
        colors,
        opacities,
        backgrounds,
        radii,
        depths,
        width,
        height,
        max_pairs,
    ):
        # means2d [I, N, 2], conics [I, N, 3], colors [I, N, D], opacities [I, N], backgrounds [I, D]
        n_img, _n, dim = colors.shape
        tab = _table(means2d, conics, opacities, radii, depths)
        col = colors.reshape(-1, dim).index_select(0, tab.ids)  # [G, D]
        bands = _bands(tab, width, height, max_pairs)
        out = torch.zeros(n_img * height * width, dim, dtype=colors.dtype, device=colors.device)
        acc = torch.zeros(n_img * height * width, dtype=colors.dtype, device=colors.device)
        kept = None
        for row0, row1 in bands:
            pairs = _build_pairs(tab, n_img, width, height, row0, row1)
            if pairs is None:
                continue
            wts = _weights(pairs, tab, width, height)
            _index_add_rows(out, pairs.pix, wts.weight[:, None] * col.index_select(0, pairs.lid))
            acc.index_add_(0, pairs.pix, wts.weight)
            if len(bands) == 1:  # small enough: the backward pass reuses this band as is
                kept = (pairs, wts)
        alphas = acc.reshape(n_img, height, width, 1)
        out = out.reshape(n_img, height, width, dim)
        if backgrounds is not None:
            out = out + (1.0 - alphas) * backgrounds[:, None, None, :]
        ctx.geometry = (width, height, bands)
        ctx.cache = (tab, col, kept)
        ctx.save_for_backward(means2d, conics, colors, opacities, backgrounds, alphas)
        return out, alphas

    @staticmethod
    def backward(ctx, v_out, v_alphas):
        means2d, conics, colors, opacities, backgrounds, alphas = ctx.saved_tensors
        width, height, bands = ctx.geometry
        tab, col, kept = ctx.cache
        n_img, n, dim = colors.shape
        g_out = v_out.reshape(-1, dim)
        g_acc = v_alphas.reshape(-1)
        if backgrounds is not None:
            # dL/dw of every pair: c . g - bg . g + g_alpha (out = sum w c + (1 - sum w) bg)
            bg_dot = (v_out * backgrounds[:, None, None, :]).sum(-1).reshape(-1)
            g_w_pix = g_acc - bg_dot
        else:
            g_w_pix = g_acc
        n_vis = tab.ids.numel()
        v_tab = torch.zeros(n_vis, 6, dtype=colors.dtype, device=colors.device)  # mx my a b c op
        v_col_tab = torch.zeros(n_vis, dim, dtype=colors.dtype, device=colors.device)
        for row0, row1 in bands:
            if kept is not None:
                pairs, wts = kept
            else:
                pairs = _build_pairs(tab, n_img, width, height, row0, row1)
                if pairs is None:
                    continue
                wts = _weights(pairs, tab, width, height)
            lid, pix = pairs.lid, pairs.pix
            gc = g_out.index_select(0, pix)  # [M, D]
            _index_add_rows(v_col_tab, lid, wts.weight[:, None] * gc)
            g_w = (col.index_select(0, lid) * gc).sum(-1) + g_w_pix.index_select(0, pix)
            cum = torch.cumsum((g_w * wts.weight).double(), 0)
            behind = (cum.index_select(0, pairs.last) - cum).to(
                g_w.dtype
            )  # later pairs of the pixel
            v_alpha = g_w * wts.trans - behind / (1.0 - wts.alpha)
            v_alpha = torch.where(wts.active, v_alpha, torch.zeros_like(v_alpha))
            v_sigma = -v_alpha * wts.alpha
            dx, dy = wts.dx, wts.dy
            ca, cb, cc = (t.index_select(0, lid) for t in (tab.ca, tab.cb, tab.cc))
            half_vs = 0.5 * v_sigma
            grads = [
                v_sigma * (ca * dx + cb * dy),
                v_sigma * (cb * dx + cc * dy),
                half_vs * dx * dx,
                v_sigma * dx * dy,
                half_vs * dy * dy,
                v_alpha * wts.vis,
            ]
            _index_add_columns(v_tab, lid, grads)
        ids = tab.ids
        v_m2d = torch.zeros(n_img * n, 2, dtype=colors.dtype, device=colors.device)
        v_con = torch.zeros(n_img * n, 3, dtype=colors.dtype, device=colors.device)
        v_opa = torch.zeros(n_img * n, dtype=colors.dtype, device=colors.device)
        v_col = torch.zeros(n_img * n, dim, dtype=colors.dtype, device=colors.device)
        v_m2d[ids] = v_tab[:, 0:2]
        v_con[ids] = v_tab[:, 2:5]
        v_opa[ids] = v_tab[:, 5]
        v_col[ids] = v_col_tab
        v_bg = None
        if backgrounds is not None and ctx.needs_input_grad[4]:
            v_bg = ((1.0 - alphas) * v_out).sum(dim=(1, 2))
        return (
            v_m2d.reshape(means2d.shape),
            v_con.reshape(conics.shape),
            v_col.reshape(colors.shape),
            v_opa.reshape(opacities.shape),
            v_bg,
            None,
            None,
            None,
            None,
            None,
        )


def rasterize_to_pixels(
    means2d: Tensor,  # [I, N, 2]
    conics: Tensor,  # [I, N, 3]
    colors: Tensor,  # [I, N, D]
    opacities: Tensor,  # [I, N]
    radii: Tensor,  # [I, N, 2] int; 0 = culled
    depths: Tensor,  # [I, N] sort key
    width: int,
    height: int,
    backgrounds: Tensor | None = None,  # [I, D]
    max_pairs: int = DEFAULT_MAX_PAIRS,
) -> tuple[Tensor, Tensor]:
    """Composite projected Gaussians into I images. Returns colors [I, H, W, D], alphas [I, H, W, 1].

    Differentiable w.r.t. means2d, conics, colors, opacities and backgrounds.
    """
    return _RasterizeToPixels.apply(
        means2d,
        conics,
        colors,
        opacities,
        backgrounds,
        radii.detach(),
        depths.detach(),
        width,
        height,
        max_pairs,
    )
