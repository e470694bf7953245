"""Candidate rigid motions of a part from its box: slides along the box axes and hinges about
lines along them (used by the render-based search, structuregs.train.motion_search, and by the
point-cloud estimate, structuregs.model.motion_init; the set is described in docs/training.md)."""

from __future__ import annotations

import math

import torch

from structuregs.model.rotations import axis_angle_matrix as _axis_angle

# defaults of candidate_motions (angles_deg, fractions)
_ANGLES_DEG = tuple(15.0 * i for i in range(1, 11))
_FRACTIONS = tuple(i / 8 for i in range(1, 9))


def candidate_motions(
    center: torch.Tensor,
    rotation: torch.Tensor,
    half: torch.Tensor,
    angles_deg=_ANGLES_DEG,
    fractions=_FRACTIONS,
    hinge_offsets=(0.0, 0.25, 0.5),
) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """Rigid motions (R [3, 3], t [3]) to try for a part whose box is (center, rotation, half)."""
    c, Rb, h = center.double().cpu(), rotation.double().cpu(), half.double().cpu()
    out = [(torch.eye(3, dtype=torch.float64), torch.zeros(3, dtype=torch.float64))]
    for i in range(3):
        for sign in (1.0, -1.0):
            for f in fractions:
                out.append((torch.eye(3, dtype=torch.float64), sign * Rb[:, i] * 2 * h[i] * f))
    for i in range(3):  # thin parts (a drawer front seen alone) slide far along their short axis
        if float(h[i]) < 0.5 * float(h.max()):
            for sign in (1.0, -1.0):
                for f in fractions:
                    out.append(
                        (torch.eye(3, dtype=torch.float64), sign * Rb[:, i] * 2 * h.max() * f)
                    )
    for i in range(3):
        j, k = [a for a in range(3) if a != i]
        long_ = j if h[j] >= h[k] else k  # offsets move the hinge line along the longer axis
        for sj in (1.0, -1.0):
            for sk in (1.0, -1.0):
                edge = (
                    c + Rb[:, j] * sj * h[j] + Rb[:, k] * sk * h[k]
                )  # a point of an edge along axis i
                s_long = sj if long_ == j else sk
                for off in hinge_offsets:
                    p = edge + Rb[:, long_] * s_long * 2 * h[long_] * off
                    for sign in (1.0, -1.0):
                        for ang in angles_deg:
                            R = _axis_angle(sign * Rb[:, i], math.radians(ang))
                            out.append((R, p - R @ p))
    return out
