"""Separating-axis (SAT) distance between oriented boxes and the part contact loss.

A box is (center c [3], rotation R [3, 3] whose *columns* are the box axes in world, half-extents
h [3]); a world point of the box is ``c + R @ (u * h)`` with ``u`` in [-1, 1]^3. This is exactly
the box that a part's T0 = (s, R0, t0) induces (c = t0, R = R0, h = s); at state 1 it is
(R1 t0 + t1, R1 R0, s), see :func:`transform_boxes`.

SAT distance. For a unit axis a, both boxes project to intervals with centers c.a and radii
r = sum_d h_d |R[:, d] . a|; the gap along a is |(c_j - c_i) . a| - (r_i + r_j). The distance is
the maximum gap over the 15 candidate axes: the 3 + 3 face normals and the 9 cross products of
edge directions. Cross products shorter than ``eps`` (near-parallel edges) are masked out; they
never decide separation, since a face normal then spans the same directions.

What the number means:
- d > 0 if and only if the boxes are disjoint (the separating axis theorem: for two boxes these
  15 axes suffice), d <= 0 when they touch or overlap (d = 0 exactly at contact; more negative
  is deeper overlap along the least-overlapping axis).
- When separated, d is a *lower bound* of the Euclidean distance between the boxes: every gap
  along a unit axis is at most the true distance (projection is 1-Lipschitz). It equals the
  Euclidean distance when the closest features are separated along one of the axes (e.g. two
  axis-aligned boxes whose projections overlap on the other two axes: "face-separated"); for a
  corner-to-corner configuration it is smaller (max(dx, dy, dz) instead of |(dx, dy, dz)|).
  For the contact loss this is the right shape: zero exactly when touching or overlapping,
  positive and growing with separation.

Differentiable w.r.t. centers, rotations and half-extents (``max`` passes the gradient of the
deciding axis; masked axes receive none).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

# |n_i x n_j| below this (sine of the angle between two edge directions) is "parallel"
PARALLEL_EPS = 1e-6

_CORNER_SIGNS = [[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]


def _check_box(c: torch.Tensor, R: torch.Tensor, h: torch.Tensor, name: str) -> None:
    if c.shape[-1:] != (3,):
        raise ValueError(f"{name} center must be [..., 3], got {tuple(c.shape)}")
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"{name} rotation must be [..., 3, 3], got {tuple(R.shape)}")
    if h.shape[-1:] != (3,):
        raise ValueError(f"{name} half-extents must be [..., 3], got {tuple(h.shape)}")


def box_corners(
    center: torch.Tensor, rotation: torch.Tensor, half_extents: torch.Tensor
) -> torch.Tensor:
    """Corners of boxes. center [..., 3], rotation [..., 3, 3] (columns = axes), half_extents
    [..., 3] -> [..., 8, 3], in the order of ``OrientedBox.corners`` (signs (-,-,-), (-,-,+) ...)."""
    _check_box(center, rotation, half_extents, "box")
    signs = torch.tensor(_CORNER_SIGNS, dtype=center.dtype, device=center.device)  # [8, 3]
    local = signs * half_extents.unsqueeze(-2)  # [..., 8, 3]
    return center.unsqueeze(-2) + local @ rotation.transpose(-1, -2)


def sat_axes(
    R_i: torch.Tensor, R_j: torch.Tensor, eps: float = PARALLEL_EPS
) -> tuple[torch.Tensor, torch.Tensor]:
    """The 15 SAT candidate axes, normalized. R_i, R_j [..., 3, 3] ->
    (axes [..., 15, 3] unit (degenerate ones arbitrary but finite), valid [..., 15] bool)."""
    Ri, Rj = torch.broadcast_tensors(R_i, R_j)
    ni = Ri.transpose(-1, -2)  # [..., 3, 3] rows = axes of box i
    nj = Rj.transpose(-1, -2)
    cross = torch.linalg.cross(
        ni.unsqueeze(-2).expand(*ni.shape[:-2], 3, 3, 3),
        nj.unsqueeze(-3).expand(*nj.shape[:-2], 3, 3, 3),
        dim=-1,
    ).reshape(*ni.shape[:-2], 9, 3)
    axes = torch.cat([ni, nj, cross], dim=-2)  # [..., 15, 3]
    sq = (axes * axes).sum(-1)
    # clamp before sqrt: the norm of an exactly-zero cross product must not give NaN gradients
    norm = sq.clamp_min(eps * eps).sqrt()
    valid = sq > eps * eps
    valid = valid.clone()
    valid[..., :6] = True  # face normals are unit by construction
    return axes / norm.unsqueeze(-1), valid


def sat_distance(
    c_i: torch.Tensor,  # [..., 3]
    R_i: torch.Tensor,  # [..., 3, 3] columns = box axes
    h_i: torch.Tensor,  # [..., 3] half-extents
    c_j: torch.Tensor,  # [..., 3]
    R_j: torch.Tensor,  # [..., 3, 3]
    h_j: torch.Tensor,  # [..., 3]
    eps: float = PARALLEL_EPS,
    return_gaps: bool = False,
):
    """Signed SAT distance between boxes i and j (batch dims broadcast) -> [...].

    Positive: separated (a lower bound of the Euclidean distance, exact for face-separated
    pairs); zero: touching; negative: overlapping. With ``return_gaps`` also returns the
    per-axis gaps [..., 15] (masked axes set to -inf).
    """
    _check_box(c_i, R_i, h_i, "box i")
    _check_box(c_j, R_j, h_j, "box j")
    axes, valid = sat_axes(R_i, R_j, eps)  # [..., 15, 3], [..., 15]
    delta = (c_j - c_i).unsqueeze(-2)  # [..., 1, 3]
    center_gap = (axes * delta).sum(-1).abs()  # [..., 15]
    # r = sum_d h_d |n_d . a|: project every axis on the box's own axes
    r_i = ((axes @ R_i).abs() * h_i.unsqueeze(-2)).sum(-1)
    r_j = ((axes @ R_j).abs() * h_j.unsqueeze(-2)).sum(-1)
    gaps = center_gap - (r_i + r_j)
    gaps = torch.where(valid, gaps, torch.full_like(gaps, float("-inf")))
    d = gaps.amax(dim=-1)
    return (d, gaps) if return_gaps else d


def transform_boxes(
    centers: torch.Tensor,  # [K, 3] state-0 box centers (t0)
    rotations: torch.Tensor,  # [K, 3, 3] state-0 box rotations (R0)
    R1: torch.Tensor,  # [K, 3, 3] motions state 0 -> 1
    t1: torch.Tensor,  # [K, 3]
) -> tuple[torch.Tensor, torch.Tensor]:
    """Boxes at state 1: centers R1 t0 + t1 [K, 3], rotations R1 R0 [K, 3, 3] (extents unchanged)."""
    c1 = (R1 @ centers.unsqueeze(-1)).squeeze(-1) + t1
    return c1, R1 @ rotations


def contact_loss(
    centers: torch.Tensor,  # [K, 3]
    rotations: torch.Tensor,  # [K, 3, 3]
    half_extents: torch.Tensor,  # [K, 3]
    pairs: Sequence[tuple[int, int]] | None = None,
) -> torch.Tensor:
    """Part contact loss: sum over pairs of relu(sat_distance)^2 (separation only; overlap, e.g.
    a drawer inside its cabinet, is free). ``pairs`` defaults to (0, k) for k = 1..K-1: the base
    with every movable part. Unweighted (the trainer applies lambda_contact = 0.1). Scalar."""
    _check_box(centers, rotations, half_extents, "boxes")
    if centers.dim() != 2:
        raise ValueError(f"contact_loss takes K boxes: centers [K, 3], got {tuple(centers.shape)}")
    K = centers.shape[0]
    if pairs is None:
        pairs = [(0, k) for k in range(1, K)]
    if len(pairs) == 0:
        return centers.sum() * 0.0
    idx = torch.as_tensor(list(pairs), dtype=torch.long, device=centers.device)  # [P, 2]
    if idx.dim() != 2 or idx.shape[1] != 2 or (idx < 0).any() or (idx >= K).any():
        raise ValueError(f"pairs must be (i, j) with 0 <= i, j < {K}, got {list(pairs)}")
    i, j = idx[:, 0], idx[:, 1]
    d = sat_distance(
        centers[i], rotations[i], half_extents[i], centers[j], rotations[j], half_extents[j]
    )
    return torch.relu(d).pow(2).sum()
