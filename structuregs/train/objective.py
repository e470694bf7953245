"""The per-step StructureGS objective for one state: renders and loss terms.

Photometric loss, coverage/margin from structure images and SAT contact come from
``structuregs.losses``; this module only wires them to the part model and the rasterizer.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import cast

import torch

from structuregs.model.parts import PartModel
from structuregs.train.config import TrainConfig


def render_rgb(
    model: PartModel,
    state: int,
    viewmats: torch.Tensor,  # [C, 4, 4]
    Ks: torch.Tensor,  # [C, 3, 3]
    width: int,
    height: int,
    sh_degree: int,
    background: torch.Tensor,  # [3]
    backend: str = "auto",
) -> tuple[torch.Tensor, torch.Tensor, dict]:
    """Render all parts' Gaussians at ``state``: colors [C, H, W, 3], alphas [C, H, W, 1], meta."""
    from structuregs.render import rasterization

    means, covars = model.world(state)
    sh = model.sh()
    n_coeffs = (sh_degree + 1) ** 2
    C = viewmats.shape[0]
    return rasterization(
        means,
        None,
        None,
        model.opacities(),
        sh[:, :n_coeffs],
        viewmats,
        Ks,
        width,
        height,
        sh_degree=sh_degree,
        backgrounds=background.expand(C, 3),
        covars=covars,
        packed=False,
        backend=backend,
    )


def render_rgb_states(
    model: PartModel,
    states: list[int],
    viewmats: list[torch.Tensor],  # per state [C_s, 4, 4]
    Ks: list[torch.Tensor],  # per state [C_s, 3, 3]
    sizes: list[tuple[int, int]],  # per state (width, height)
    sh_degree: int,
    background: torch.Tensor,  # [3]
    backend: str = "auto",
) -> tuple[list[torch.Tensor], list[dict]]:
    """Render every state in ``states`` (each with its own cameras): colors per state [C_s, H, W, 3]
    and the render metas for densification.

    States with the same image size and camera count go through one batched rasterizer call
    (``means [S, N, 3]``: gsplat launches its kernels once for all of them; one meta with a batch
    dimension); otherwise one call per state (one meta each)."""
    from structuregs.render import rasterization

    if len(states) > 1 and len(set(sizes)) == 1 and len({v.shape[0] for v in viewmats}) == 1:
        means, covars = model.world_states(states)  # [S, N, 3], [S, N, 3, 3]
        S, C = len(states), viewmats[0].shape[0]
        sh = model.sh()[:, : (sh_degree + 1) ** 2]
        N = sh.shape[0]
        colors, _, meta = rasterization(
            means,
            None,
            None,
            model.opacities().expand(S, N),
            sh.expand(S, *sh.shape),
            torch.stack(viewmats),
            torch.stack(Ks),
            sizes[0][0],
            sizes[0][1],
            sh_degree=sh_degree,
            backgrounds=background.expand(S, C, 3),
            covars=covars,
            packed=False,
            backend=backend,
        )
        return list(colors.unbind(0)), [meta]
    out, metas = [], []
    for s, vm, K, (W, H) in zip(states, viewmats, Ks, sizes):
        c, _, meta = render_rgb(model, s, vm, K, W, H, sh_degree, background, backend)
        out.append(c)
        metas.append(meta)
    return out, metas


def canonical_structure_points(n: int, generator: torch.Generator) -> torch.Tensor:  # [n, 3]
    """Points uniform in the (inset) canonical cube, resampled every step."""
    from structuregs.losses.structure import default_inset, sample_canonical_points

    return sample_canonical_points(n, generator=generator, inset=default_inset(n))


def structure_terms(
    model: PartModel,
    states: list[int],
    viewmats: list[torch.Tensor],  # per state [C, 4, 4]
    Ks: list[torch.Tensor],  # per state [C, 3, 3] (structure image size)
    sizes: list[tuple[int, int]],  # per state (width, height) of the structure images
    masks: list[torch.Tensor],  # per state [C, H, W]
    cfg: TrainConfig,
    points: torch.Tensor,  # [P, 3] canonical
    losses_fn: Callable[..., tuple[torch.Tensor, torch.Tensor]] | None = None,
) -> dict[str, torch.Tensor]:
    """Coverage and margin (unweighted) summed over ``states``. The K structure images of every
    state are rendered in one batched call (S * K scenes: one launch on gsplat) when the states
    share the structure image size and camera count; otherwise one call per state.
    ``losses_fn``: :func:`structure_losses` or a compiled form of it."""
    from structuregs.losses.structure import box_structure_images
    from structuregs.render import rasterization

    if len(set(sizes)) > 1 or len({v.shape[0] for v in viewmats}) > 1:
        per = [
            structure_terms(model, [st], [vm], [Kc], [sz], [m], cfg, points, losses_fn)
            for st, vm, Kc, sz, m in zip(states, viewmats, Ks, sizes, masks)
        ]
        # sum() starts from 0, but over tensors gives a tensor
        return {k: cast(torch.Tensor, sum(p[k] for p in per)) for k in ("coverage", "margin")}
    # S states x K boxes as S * K boxes with cameras per box; state 0 takes T1 = identity (exact)
    s, R0, t0 = model.box_transform()
    K, S = s.shape[0], len(states)
    R1, t1 = model.motion()
    eye, zero = torch.eye(3, device=s.device).expand(K, 3, 3), torch.zeros(K, 3, device=s.device)
    cams = torch.cat([vm.expand(K, *vm.shape) for vm in viewmats])  # [S * K, C, 4, 4]
    intr = torch.cat([Kc.expand(K, *Kc.shape) for Kc in Ks])
    parts, _ = box_structure_images(
        points,
        s.repeat(S, 1),
        R0.repeat(S, 1, 1),
        t0.repeat(S, 1),
        cams,
        intr,
        sizes[0][0],
        sizes[0][1],
        R1=torch.cat([R1 if st == 1 else eye for st in states]),
        t1=torch.cat([t1 if st == 1 else zero for st in states]),
        rasterize_fn=rasterization,
        backend=cfg.backend,
    )
    coverage, margin = (losses_fn or structure_losses)(parts, torch.cat(list(masks)), S)
    return {"coverage": coverage, "margin": margin}


def structure_losses(
    parts: torch.Tensor,  # [S * K, C, H, W]: state-major structure images of K boxes
    masks: torch.Tensor,  # [S * C, H, W]: the object masks, state-major
    S: int,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Coverage and margin summed over S states whose images have one size: the sum over the
    states of per-state means is S times the mean over all of them."""
    from structuregs.losses.structure import coverage_loss, margin_loss

    K = parts.shape[0] // S
    p = parts.reshape(S, K, *parts.shape[1:]).transpose(0, 1).flatten(1, 2)  # [K, S * C, H, W]
    union = 1.0 - torch.prod(1.0 - p, dim=0)
    return S * coverage_loss(union, masks), S * margin_loss(p, masks)
