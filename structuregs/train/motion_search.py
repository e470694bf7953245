"""Coarse search of each movable part's motion T1 by rendering (our addition to the paper).

Why. With T1 = identity at the start, a part whose box is fitted at the reference state can
reach the other state's silhouette by a shortcut: sinking into the base's box (a lid that
should swing shut slides down into its box, where coverage and margin are zero too). Gradient
descent from the identity does not leave that basin. So, after a warm-up in which only the
reference state is fitted (the part's Gaussians learn its look and shape), every movable part
tries a fixed set of rigid motions and keeps the one whose render of the other state best
matches its photos (L1 of colors + L1 of alpha against the masks):

- the identity;
- prismatic: +-each box axis, by 1/8, 2/8, ..., 8/8 x the box's full extent along it, and
  along an axis shorter than half the longest one also by 1/8 ... 8/8 x the longest extent;
- revolute: about each box axis (both senses) through each of the 4 box edges parallel to it,
  and through lines beyond those edges, moved outward along the longer of the two other box
  axes by 1/4 and 1/2 of the box's extent there, by 15, 30, ..., 150 degrees. The box of a
  hinged part covers only what moved more than the initialization's motion threshold, so it
  stops short of the hinge (PartNet 40147: the door's box edge is 12 cm from the hinge line);
  15-degree steps because a thin door's render differs little between neighbouring angles.

The ``top_k`` best are refined briefly (Adam on that part's T1 alone) and re-scored; the best
refined one wins. Parts are searched one after the other (greedy, others at their current
motion). Gradient training then refines the chosen motion.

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
) -> list[dict]:
    """Set each movable part's T1 to the best candidate for the other state; returns a report.

    Every candidate is scored once; the ``top_k`` best are then refined by ``refine_steps``
    Adam steps on that part's T1 alone and re-scored, and the best refined one is kept (a
    90-degree flip of a box-like part can outscore the right slide before refinement, not after).
    max_candidates: most candidates scored per part (None: all), see ``budget_candidates``.
    parts: the movable parts to search (default all). data: the other state's StateData (images, masks, cameras). render_fn(model, state, viewmats,
    Ks, width, height) -> (colors [C, H, W, 3], alphas [C, H, W, 1]).
    """
    V = len(data)
    idx = torch.linspace(0, V - 1, min(n_views, V)).round().long().to(data.images.device)
    vm, Ks, gt, masks = data.viewmats[idx], data.Ks[idx], data.images[idx], data.masks[idx]

    def loss_fn() -> torch.Tensor:
        colors, alphas = render_fn(model, 1, vm, Ks, data.width, data.height)
        return (colors[..., :3] - gt).abs().mean() + (alphas[..., 0] - masks).abs().mean()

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
            with torch.no_grad():
                start = float(loss_fn())
                cands = [
                    (start, st["motion_quat"][k - 1].clone(), st["motion_trans"][k - 1].clone(), -1)
                ]
                every = candidate_motions(c, R0, h)
                for n, (R, t) in budget_candidates(every, max_candidates):
                    st["motion_quat"][k - 1] = (
                        rotmat_to_quat(R).float().to(st["motion_quat"].device)
                    )
                    st["motion_trans"][k - 1] = t.float().to(st["motion_trans"].device)
                    cands.append(
                        (
                            float(loss_fn()),
                            st["motion_quat"][k - 1].clone(),
                            st["motion_trans"][k - 1].clone(),
                            n,
                        )
                    )
            kind_best = _best_per_kind(cands, every)
            cands.sort(key=lambda c_: c_[0])
            best = None
            for score0, q, t, n in cands[: max(1, top_k)]:
                with torch.no_grad():
                    st["motion_quat"][k - 1], st["motion_trans"][k - 1] = q, t
                score = (
                    _refine(model, k, loss_fn, refine_steps, refine_lr)
                    if refine_steps > 0
                    else score0
                )
                if best is None or score < best[0]:
                    best = (
                        score,
                        st["motion_quat"][k - 1].clone(),
                        st["motion_trans"][k - 1].clone(),
                        n,
                        score0,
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
                }
            )
    finally:
        for key, v in list(model.gaussians.items()) + list(st.items()):
            v.requires_grad_(frozen[key])
    return report
