"""How much to trust each estimated joint: evidence margins and a doubt flag per joint.

A joint is only as good as the motion T1 it comes from. Five checks, each a margin against a
named bound (margin >= 1 passes), are made on points sampled on a grid in the part's state-0
box:

- **motion**: the largest displacement of the part between the two states, relative to the
  part's size (box diagonal) and in meters. A part that barely moves gives a joint whose type
  and axis are decided by noise (a door opened by 1 deg, a drawer pulled out by 2 mm).
- **type**: the share of the displacement that a pure translation cannot explain,
  ``rotational_fraction = RMS(d_i - mean d) / RMS(d_i)`` over the part's points. A hinge on or
  near the part gives about 0.5 (points near the hinge stay, the far edge travels); a slide
  gives 0. A revolute joint with a small share turns about a line far from the part (a slide
  seen as a huge circle); a prismatic joint with a large share ignores a rotation that visibly
  moves the part's ends differently. Either way both joint types explain the motion about
  equally well, and the margin is the distance of the share from the bound between them.
- **base**: the fraction of the part's box outside the base part's box, in the state where it
  is largest. A part that sits inside the base in both states collapsed into it (its Gaussians
  explain nothing the base does not).
- **photometric** (when the fit's motion search scored the part): the relative gap between the
  best render of the other joint type and the best of the chosen one. A drawer whose slide and
  best turn render the other state within 1 % of each other is not told apart by the photos.
  Where the capture's depth confirms the motion (``depth_margin``: the joint refinement against
  depth was used, its share of landed moved points over the bound), the depth decides and this
  check is reported without flagging the joint.
- **seen** (when the capture's cameras and masks are given): the fraction of the part's points,
  in the state where the part is most outside the base, that fall inside the object mask of at
  least ``min_views`` views of that state. No occlusion test: it tells a part that is out of
  frame or outside the silhouettes, not one hidden behind another.

``score`` is in [0, 1]: per check ``clip(log(margin) / log(good), 0, 1)`` (0 at the bound, 1 at
``GOOD_MARGIN``: four times the bound, twice for "type", 90 % for "seen"), the smallest over
the checks. ``doubtful`` is true when any margin is below 1; the
reasons name the failing checks with their numbers. A joint found doubtful later (the depth
maps contradict it, or show it farther away than the refinement may move it:
``JointConfidence.doubted``) scores 0 too: a doubtful joint never reads as trusted.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from structuregs.model.types import OrientedBox, RigidMotion

MAX_MARGIN = 1000.0
"""Margins are capped here (a pure slide's type margin is otherwise unbounded)."""


@dataclass(frozen=True)
class ConfidenceConfig:
    """Bounds of the joint confidence checks (a margin of 1 is exactly on a bound)."""

    min_motion_fraction: float = 0.05
    """Largest displacement / part size (box diagonal) below which a part barely moves."""
    min_motion_m: float = 0.005
    """Largest displacement (m) below which a part barely moves, whatever its size (about a
    pixel at the quick preset's 80 px on a 0.5 m object)."""
    type_bound: float = 0.15
    """Rotational fraction between the two joint types: a hinge at the part's edge gives ~0.5,
    a slide ~0 (the "share" type rule of ``JointConfig`` uses it as the boundary)."""
    type_band: float = 1.5
    """A joint whose rotational share is within this factor of ``type_bound`` (0.10-0.225 by
    default) is explained about as well by the other type: doubtful."""
    min_outside_base: float = 0.05
    """Fraction of the part's box outside the base's box (best state) below which the part
    collapsed into the base."""
    min_seen_fraction: float = 0.5
    """Fraction of the part's points inside the object masks of ``min_views`` views."""
    min_views: int = 2
    min_photometric_gap: float = 0.01
    """Relative gap between the best render score of the other joint type and of the chosen
    one, from the fit's motion search (``best_score_per_kind``), below which the photos tell
    the two types apart poorly. Set from two runs: 7.5 % on the sparse built-in drawer (right),
    0.23 % on gensim2_drawer_20453 (a drawer fitted as a 90-deg turn)."""
    grid: int = 7
    """Points per box axis sampled for the checks (grid**3 points)."""


@dataclass
class JointConfidence:
    """Evidence behind one joint. Margins >= 1 pass; ``score`` in [0, 1]; see the module doc."""

    score: float
    doubtful: bool
    reasons: list[str] = field(default_factory=list)
    max_displacement_m: float = 0.0
    motion_fraction: float = 0.0
    rotational_fraction: float = 0.0
    outside_base_fraction: float = 1.0
    seen_fraction: float | None = None
    margins: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in (
            "score",
            "max_displacement_m",
            "motion_fraction",
            "rotational_fraction",
            "outside_base_fraction",
        ):
            d[k] = round(float(d[k]), 6)
        if d["seen_fraction"] is not None:
            d["seen_fraction"] = round(float(d["seen_fraction"]), 6)
        d["margins"] = {k: round(float(v), 6) for k, v in self.margins.items()}
        return d

    @staticmethod
    def from_dict(d: dict) -> JointConfidence:
        return JointConfidence(**{k: d[k] for k in JointConfidence.__dataclass_fields__ if k in d})

    def doubted(self, reason: str, **margins: float) -> JointConfidence:
        """This confidence with one more failed check, named by ``reason`` (``margins``
        added to the record): doubtful, and scored 0 as any check at or below its bound is."""
        return replace(
            self,
            score=0.0,
            doubtful=True,
            reasons=[*self.reasons, reason],
            margins={**self.margins, **{k: float(min(m, MAX_MARGIN)) for k, m in margins.items()}},
        )

    def summary(self) -> str:
        """One line for the CLI: score and, when doubtful, why."""
        head = f"confidence {self.score:.2f}"
        return head + (" DOUBTFUL: " + "; ".join(self.reasons) if self.doubtful else "")


def box_grid(box: OrientedBox, n: int) -> np.ndarray:  # [n**3, 3]
    """Points on an n x n x n grid spanning the box (corners included), world frame."""
    u = np.linspace(-1.0, 1.0, n)
    local = np.stack(np.meshgrid(u, u, u, indexing="ij"), -1).reshape(-1, 3)
    return box.center + (local * box.half_extents) @ box.rotation.T


def rotational_fraction(points: np.ndarray, motion: RigidMotion) -> float:
    """RMS of the displacement left after removing its mean, over the RMS displacement
    (0: a pure translation; about 0.5 for a hinge at the part's edge). points: [N, 3]."""
    d = motion.apply(points) - points
    rms = float(np.sqrt((d**2).sum(-1).mean()))
    if rms <= 0.0:
        return 0.0
    return float(np.sqrt(((d - d.mean(0)) ** 2).sum(-1).mean())) / rms


def seen_fraction(
    points: np.ndarray, cameras: Sequence, masks: Sequence[np.ndarray], min_views: int
) -> float:
    """Fraction of ``points`` [N, 3] inside the mask of at least ``min_views`` of the views."""
    hits = np.zeros(len(points), dtype=np.int64)
    for cam, mask in zip(cameras, masks):
        pix, z = cam.project(points)
        ok = z > 1e-6
        x = np.floor(np.where(ok, pix[:, 0], -1.0)).astype(np.int64)
        y = np.floor(np.where(ok, pix[:, 1], -1.0)).astype(np.int64)
        inside = ok & (x >= 0) & (y >= 0) & (x < mask.shape[1]) & (y < mask.shape[0])
        hit = np.zeros(len(points), dtype=bool)
        hit[inside] = np.asarray(mask, dtype=bool)[y[inside], x[inside]]
        hits += hit
    return float((hits >= min(min_views, max(1, len(cameras)))).mean())


GOOD_MARGIN = {
    "motion": 4.0, "type": 2.0, "base": 4.0, "seen": 1.8, "photometric": 4.0, "depth": 1.8
}  # fmt: skip
"""Margin at which a check scores 1 (0 at the bound; log-linear between). "seen" is a fraction
(at most 1 / min_seen_fraction = 2 with the default bound): it scores 1 from 90 % seen;
"depth" from 90 % of the moved depth points landed (bound 50 %)."""


def _score(check: str, margin: float) -> float:
    if not math.isfinite(margin):
        return 1.0
    good = GOOD_MARGIN.get(check, 4.0)
    return float(np.clip(math.log(max(margin, 1e-12)) / math.log(good), 0.0, 1.0))


def joint_confidence(
    jtype: str,
    motion: RigidMotion,
    box: OrientedBox,
    base_box: OrientedBox | None = None,
    cfg: ConfidenceConfig = ConfidenceConfig(),
    views: Sequence[tuple[Sequence, Sequence[np.ndarray]]] | None = None,
    kind_scores: dict | None = None,
    depth_margin: float | None = None,
) -> JointConfidence:
    """Confidence of a joint of type ``jtype`` made from ``motion`` for a part with state-0
    ``box``. base_box: the base part's box (state 0; the base does not move). views: per state
    (0, 1), (cameras, masks [H, W] bool) of the capture, for the "seen" check. kind_scores:
    {"prismatic": score, "revolute": score}, the best render score (lower is better) of each
    joint type in the fit's motion search, for the "photometric" check. depth_margin: the
    depth refinement's landed share over its bound, when the refinement was used: the motion
    is confirmed by the depth ("depth" margin) and the photometric check does not flag."""
    pts0 = box_grid(box, cfg.grid)
    pts1 = motion.apply(pts0)
    disp = np.linalg.norm(pts1 - pts0, axis=-1)
    size = float(2.0 * np.linalg.norm(box.half_extents))
    d_max = float(disp.max())
    frac = d_max / size if size > 0 else 0.0
    rot = rotational_fraction(pts0, motion)
    margins: dict[str, float] = {}
    reasons: list[str] = []

    margins["motion"] = min(frac / cfg.min_motion_fraction, d_max / cfg.min_motion_m)
    if margins["motion"] < 1.0:
        reasons.append(f"barely moves ({d_max * 1000:.1f} mm, {100 * frac:.1f} % of its size)")
    if jtype == "revolute":
        margins["type"] = rot / cfg.type_bound / cfg.type_band
        if margins["type"] < 1.0:
            reasons.append(
                f"revolute about a line far from the part (rotational share {rot:.2f}, "
                f"a slide below {cfg.type_bound}): a slide explains it about as well"
            )
    elif jtype == "prismatic":
        margins["type"] = cfg.type_bound / max(rot, 1e-12) / cfg.type_band
        if margins["type"] < 1.0:
            reasons.append(
                f"prismatic but the part's ends move differently (rotational share "
                f"{rot:.2f}, a hinge above {cfg.type_bound}): a hinge explains it "
                "about as well"
            )
    outside = 1.0
    out_state = 1
    if base_box is not None:
        out0 = float((~base_box.contains(pts0)).mean())
        out1 = float((~base_box.contains(pts1)).mean())
        outside, out_state = (out1, 1) if out1 >= out0 else (out0, 0)
        margins["base"] = outside / cfg.min_outside_base
        if margins["base"] < 1.0:
            reasons.append(
                f"inside the base's box in both states ({100 * outside:.0f} % outside "
                "at best): collapsed into the base"
            )
    seen = None
    if views is not None:
        cams, masks = views[out_state]
        seen = seen_fraction(pts1 if out_state == 1 else pts0, cams, masks, cfg.min_views)
        margins["seen"] = seen / cfg.min_seen_fraction
        if margins["seen"] < 1.0:
            reasons.append(
                f"little of it was seen ({100 * seen:.0f} % of the part inside the "
                f"masks of {cfg.min_views}+ views)"
            )
    confirmed = depth_margin is not None and depth_margin >= 1.0
    other = {"revolute": "prismatic", "prismatic": "revolute"}.get(jtype)
    if kind_scores and other and jtype in kind_scores and other in kind_scores:
        chosen = float(kind_scores[jtype])
        gap = (float(kind_scores[other]) - chosen) / max(chosen, 1e-12)
        margins["photometric"] = max(gap, 0.0) / cfg.min_photometric_gap
        if margins["photometric"] < 1.0 and not confirmed:
            reasons.append(
                f"the photos tell the two joint types apart poorly (best {other} "
                f"render {100 * gap:+.2f} % from the best {jtype})"
            )
    if depth_margin is not None:
        margins["depth"] = depth_margin
    margins = {k: float(min(m, MAX_MARGIN)) for k, m in margins.items()}
    scored = {k: m for k, m in margins.items() if k != "photometric" or not confirmed}
    score = min((_score(k, m) for k, m in scored.items()), default=1.0)
    return JointConfidence(
        score=score,
        doubtful=bool(reasons),
        reasons=reasons,
        max_displacement_m=d_max,
        motion_fraction=frac,
        rotational_fraction=rot,
        outside_base_fraction=outside,
        seen_fraction=seen,
        margins=margins,
    )


__all__ = [
    "ConfidenceConfig",
    "JointConfidence",
    "box_grid",
    "joint_confidence",
    "rotational_fraction",
    "seen_fraction",
]
