"""Coarse search of each movable part's motion T1 by rendering (our addition to the paper).

Why. With T1 = identity at the start, a part whose box is fitted at the reference state can
reach the other state's silhouette by a shortcut: sinking into the base's box (a lid that
should swing shut slides down into its box, where coverage and margin are zero too). Gradient
descent from the identity does not leave that basin. So, after a warm-up in which only the
reference state is fitted (the part's Gaussians learn its look and shape), every movable part
tries a fixed set of rigid motions and keeps the one whose render of the other state best
matches its photos (L1 of colors, plus the silhouette: alpha outside the masks and mask pixels
left uncovered, see ``coverage_alpha``):

- the identity;
- prismatic: +-each box axis, by 1/8, 2/8, ..., 8/8 x the box's full extent along it, and
  along an axis shorter than half the longest one also by 1/8 ... 8/8 x the longest extent;
- revolute: about each box axis (both senses) through each of the 4 box edges parallel to it,
  and through lines beyond those edges, moved outward along the longer of the two other box
  axes by 1/4 and 1/2 of the box's extent there, by 15, 30, ..., 150 degrees. The box of a
  hinged part covers only what moved more than the initialization's motion threshold, so it
  stops short of the hinge (PartNet 40147: the door's box edge is 12 cm from the hinge line);
  15-degree steps because a thin door's render differs little between neighbouring angles.

Two checks guard the comparison against renders that are still poor after the warm-up:

- Coverage saturates (``coverage_alpha``). After 250 steps the renders are semi-transparent (a
  black microwave: mean alpha 0.72 inside its masks), so a plain L1 of alpha rewards a part
  stacked behind or inside the base for the opacity it adds, not for the silhouette it explains:
  GenSim2 microwave 7304 (colour-only) ranked a 90-degree turn that lays its door over the
  base's render first, the true 45-degree one 9th (alpha 0.092 vs 0.108, colour 0.015 vs 0.006).
  A mask pixel counts as covered once the render's alpha there reaches ``coverage_alpha``; alpha
  outside the masks still counts in full.
- Parts do not interpenetrate (``max_inside``). Where a candidate puts more of the moved part
  deep inside another part's box than the reference state has there (``inside_share``), it ranks
  after every candidate that does not. "Deep": a turning part closes onto a face, so it may sit
  inside another box only as deep as its own box is thin (an inset door, a lid in a recess); a
  sliding part may enter one as deep as its box is long along the slide (a drawer in its slot).
  The microwave's door turned 75 degrees into its base puts 36 % of itself deeper than that, the
  right turn 0.4 %.

The ``top_k`` best are refined briefly (Adam on that part's T1 alone), re-scored and checked
again; the best refined one wins. Parts are searched one after the other (greedy, others at
their current motion). Gradient training then refines the chosen motion.

Cost. The trainer ties the search to the run's length (``Schedule.motion_search_per_step``): a
short run scores fewer candidates, spread over the whole set, and refines them less, so that
``fit --steps 5`` does not spend minutes here.
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np
import torch

from structuregs.model.motion_candidates import candidate_motions
from structuregs.model.parts import PartModel
from structuregs.model.rotations import rotmat_to_quat

T = TypeVar("T")


def _refine(model: PartModel, k: int, loss_fn, steps: int, lr: float) -> float:
    """A few Adam steps on part k's T1 alone (everything else frozen); returns the final loss."""
    st = model.structure
    q = st["motion_quat"][k - 1].detach().clone().requires_grad_(True)
    t = st["motion_trans"][k - 1].detach().clone().requires_grad_(True)
    opt = torch.optim.Adam([q, t], lr=lr)
    base_q, base_t = st["motion_quat"], st["motion_trans"]
    for _ in range(steps):
        opt.zero_grad()
        mq = base_q.detach().clone()
        mt = base_t.detach().clone()
        mq[k - 1], mt[k - 1] = q, t
        st["motion_quat"], st["motion_trans"] = mq, mt
        loss = loss_fn()
        loss.backward()
        opt.step()
    st["motion_quat"], st["motion_trans"] = base_q, base_t
    with torch.no_grad():
        base_q[k - 1] = q.detach() / q.detach().norm()
        base_t[k - 1] = t.detach()
        return float(loss_fn())


def silhouette_error(
    alphas: torch.Tensor, masks: torch.Tensor, coverage_alpha: float
) -> torch.Tensor:
    """Mean over the pixels of the alpha outside the masks plus the share of each mask pixel
    left uncovered, where alpha ``coverage_alpha`` or more covers it fully (at 1 or more: the
    plain L1 of alpha against the masks). alphas, masks: [C, H, W]."""
    if coverage_alpha >= 1.0:
        return (alphas - masks).abs().mean()
    covered = (alphas / coverage_alpha).clamp(max=1.0)
    return (alphas * (1 - masks)).mean() + ((1 - covered) * masks).mean()


def allowed_depth(
    half: torch.Tensor, axes: torch.Tensor, R: torch.Tensor, t: torch.Tensor
) -> float:
    """How deep inside another part's box a part with box (``half`` [3], ``axes`` [3, 3], columns)
    may sit after the motion (``R``, ``t``): a slide (R the identity) as deep as the box is long
    along the slide; a turn (or no motion) as deep as the box is thin (2 x its smallest
    half-extent)."""
    R, t = R.double().cpu(), t.double().cpu()
    thin = 2.0 * float(half.min())
    if not torch.allclose(R, torch.eye(3, dtype=R.dtype), atol=1e-4) or float(t.norm()) < 1e-9:
        return thin
    u = t / t.norm()
    return float(2.0 * (half.double().cpu() * (axes.double().cpu().T @ u).abs()).sum())


def inside_share(model: PartModel, k: int, state: int, depth: float) -> float:
    """Opacity-weighted share of part k's Gaussians that lie, at ``state``, deeper than ``depth``
    inside the box of some other part (depth: the distance to the box's nearest face)."""
    with torch.no_grad():
        x = model.world(state)[0][model.part_ids == k]
        w = model.opacities()[model.part_ids == k]
        if len(x) == 0 or float(w.sum()) <= 0:
            return 0.0
        c, Rb, h = model.boxes(state)
        deep = torch.zeros(len(x), dtype=torch.bool, device=x.device)
        for j in range(model.num_parts):
            if j != k:
                u = (x - c[j]) @ Rb[j]  # coordinates along the box's axes
                deep |= (h[j] - u.abs()).min(-1).values > depth
        return float((w * deep).sum() / w.sum())


def _excess_inside(
    model: PartModel, k: int, half: torch.Tensor, axes: torch.Tensor, ref: dict[float, float]
) -> float:
    """Part k's share deep inside other parts' boxes at its current T1, beyond the reference
    state's share at the same allowed depth (cached in ``ref``, keyed by that depth)."""
    R1, t1 = (x[k].detach() for x in model.motion())
    depth = round(allowed_depth(half, axes, R1, t1), 9)
    if depth not in ref:
        ref[depth] = inside_share(model, k, 0, depth)
    return max(0.0, inside_share(model, k, 1, depth) - ref[depth])


def budget_candidates(cands: list[T], max_candidates: int | None) -> list[tuple[int, T]]:
    """(index, candidate) pairs to score: all of them, or ``max_candidates`` spread evenly over
    the list (it is ordered by kind, axis and amount, so a stride keeps every kind in)."""
    n = len(cands)
    if max_candidates is None or max_candidates >= n:
        return list(enumerate(cands))
    if max_candidates <= 0:
        return []
    idx = sorted(set(np.linspace(0, n - 1, max_candidates).round().astype(int).tolist()))
    return [(i, cands[i]) for i in idx]


def _kind(cands: list, n: int) -> str | None:
    """ "prismatic" or "revolute" for candidate ``n`` of the set (None for the starting motion)."""
    if n < 0:
        return None
    R = cands[n][0]
    return "prismatic" if bool(torch.allclose(R, torch.eye(3, dtype=R.dtype))) else "revolute"


def _best_per_kind(scored: list, cands: list) -> dict:
    """Lowest unrefined score of each kind of candidate (the photometric evidence for one joint
    type over the other: a small gap means the views tell the two apart poorly)."""
    out: dict = {}
    for score, _, _, n in scored:
        kind = _kind(cands, n)
        if kind is not None and (kind not in out or score < out[kind]):
            out[kind] = round(float(score), 6)
    return out


def search_motions(
    model: PartModel,
    data,
    render_fn,
    n_views: int = 8,
    top_k: int = 4,
    refine_steps: int = 20,
    refine_lr: float = 5e-3,
    parts=None,
    max_candidates: int | None = None,
    coverage_alpha: float = 0.3,
    max_inside: float | None = 0.1,
) -> list[dict]:
    """Set each movable part's T1 to the best candidate for the other state; returns a report.

    Every candidate is scored once; the ``top_k`` best are then refined by ``refine_steps``
    Adam steps on that part's T1 alone and re-scored, and the best refined one is kept (a
    90-degree flip of a box-like part can outscore the right slide before refinement, not after).
    max_candidates: most candidates scored per part (None: all), see ``budget_candidates``.
    coverage_alpha: the render's alpha at which a mask pixel counts as covered (1: the plain L1
    of alpha against the masks); alpha outside the masks counts in full.
    max_inside: most share of the moved part that may lie deeper inside other parts' boxes than
    in the reference state (see ``inside_share``, ``allowed_depth``); a candidate above it ranks
    after every one within it, before and after refinement (None: no such check).
    parts: the movable parts to search (default all). data: the other state's StateData (images, masks, cameras). render_fn(model, state, viewmats,
    Ks, width, height) -> (colors [C, H, W, 3], alphas [C, H, W, 1]).
    """
    V = len(data)
    idx = torch.linspace(0, V - 1, min(n_views, V)).round().long().to(data.images.device)
    vm, Ks, gt, masks = data.viewmats[idx], data.Ks[idx], data.images[idx], data.masks[idx]

    def loss_fn() -> torch.Tensor:
        colors, alphas = render_fn(model, 1, vm, Ks, data.width, data.height)
        return (colors[..., :3] - gt).abs().mean() + silhouette_error(
            alphas[..., 0], masks, coverage_alpha
        )

    import time

    report = []
    st = model.structure
    frozen = {k: v.requires_grad for k, v in list(model.gaussians.items()) + list(st.items())}
    for v in list(model.gaussians.values()) + list(st.values()):
        v.requires_grad_(False)
    try:
        for k in range(1, model.num_parts) if parts is None else parts:
            t_start = time.perf_counter()
            c, R0, h = (x[k].detach() for x in model.boxes(0))
            inside_ref: dict[float, float] = {}  # the reference state's share, by allowed depth
            check = max_inside is not None

            with torch.no_grad():
                start = float(loss_fn())
                cands = [
                    (start, st["motion_quat"][k - 1].clone(), st["motion_trans"][k - 1].clone(), -1)
                ]
                inside = {-1: (_excess_inside(model, k, h, R0, inside_ref) if check else 0.0)}
                every = candidate_motions(c, R0, h)
                for n, (R, t) in budget_candidates(every, max_candidates):
                    st["motion_quat"][k - 1] = (
                        rotmat_to_quat(R).float().to(st["motion_quat"].device)
                    )
                    st["motion_trans"][k - 1] = t.float().to(st["motion_trans"].device)
                    inside[n] = _excess_inside(model, k, h, R0, inside_ref) if check else 0.0
                    cands.append(
                        (
                            float(loss_fn()),
                            st["motion_quat"][k - 1].clone(),
                            st["motion_trans"][k - 1].clone(),
                            n,
                        )
                    )

            def over(share: float) -> bool:
                return max_inside is not None and share > max_inside

            kind_best = _best_per_kind(cands, every)
            # candidates that put the part inside another rank after all the others
            cands.sort(key=lambda c_: (over(inside[c_[3]]), c_[0]))
            best = None
            for score0, q, t, n in cands[: max(1, top_k)]:
                with torch.no_grad():
                    st["motion_quat"][k - 1], st["motion_trans"][k - 1] = q, t
                score = (
                    _refine(model, k, loss_fn, refine_steps, refine_lr)
                    if refine_steps > 0
                    else score0
                )
                share = (
                    (_excess_inside(model, k, h, R0, inside_ref) if check else 0.0)
                    if refine_steps > 0
                    else inside[n]
                )
                if best is None or (over(share), score) < (over(best[5]), best[0]):
                    best = (
                        score,
                        st["motion_quat"][k - 1].clone(),
                        st["motion_trans"][k - 1].clone(),
                        n,
                        score0,
                        share,
                    )
            assert best is not None  # cands holds at least the start
            with torch.no_grad():
                st["motion_quat"][k - 1], st["motion_trans"][k - 1] = best[1], best[2]
            report.append(
                {
                    "part": k,
                    "score_before": start,
                    "score": best[0],
                    "candidate": best[3],
                    "candidate_score": best[4],
                    "candidates": len(cands) - 1,
                    "candidates_in_set": len(every),
                    "refine_steps": refine_steps,
                    "seconds": round(time.perf_counter() - t_start, 2),
                    "top": [(int(c_[3]), round(c_[0], 5)) for c_ in cands[: max(1, top_k)]],
                    "chosen_kind": _kind(every, best[3]),
                    "best_score_per_kind": kind_best,
                    "inside": round(best[5], 4),
                    "inside_over_limit": sum(over(v) for v in inside.values()),
                }
            )
    finally:
        for key, v in list(model.gaussians.items()) + list(st.items()):
            v.requires_grad_(frozen[key])
    return report
