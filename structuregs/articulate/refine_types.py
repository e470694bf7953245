"""The settings and the record of the joint refinement against depth
(:mod:`structuregs.articulate.refine`): ``RefineConfig`` (``joints.refine.*``) and
``Refinement`` (each joint's ``refinement`` entry in joints.json)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

from structuregs.articulate.depth_clouds import VOXEL_FRACTION
from structuregs.errors import FitError


class RefineConfigError(FitError, ValueError):
    """An invalid ``joints.refine`` option."""


@dataclass(frozen=True)
class RefineConfig:
    """Options of the depth refinement of joints (``joints.refine.*``).

    mode: "auto" refines when every view of both states has a depth map, "off" never.
    voxel_fraction: the clouds' voxel size as a fraction of the object's diagonal.
    points_per_view: at most this many depth pixels per view are back-projected.
    moved_voxels: a point counts as moved when it is farther than this many voxels from the
        other state's cloud.
    gate_voxels: the correspondence gate of the first ICP iteration (voxels); it shrinks to a
        third of it by the last one.
    iterations: ICP iterations (correspondences recomputed each time).
    point_weight: weight of the point-to-point residual next to the point-to-plane one.
    prior_deg / prior_fraction: the weak prior's scale for angles (deg) and positions (fraction
        of the object's diagonal).
    min_points: fewer moved points than this in either state: the joint is not refined.
    visibility_views: views per state (evenly spread) of the visibility test: a point carried
        into the other state is matched only where that state's depth maps could see it.
    exposure_voxels: a carried point counts in the score unless it lies more than this many
        voxels behind the other state's observed surface in every view (a drawer's inside
        carried into its closed cabinet). Keep it below a drawer front's thickness: at two
        voxels the points just behind a 16 mm front count as seen, and pull the travel short.
    surfel_voxels: the score measures each carried point's distance to the nearest disc of this
        radius (voxels) around the other state's surface points, on their normals. The clouds
        are thinned on a voxel grid: the distance to the nearest point alone rises and falls as
        the two grids slide over each other, and its minima sit on that lattice, not on the
        motion. Wider discs smooth the score but forgive a surface sliding in its own plane (a
        hinge tilted within its door): a quarter voxel measured best. 0: the distance to the
        nearest point.
    min_inliers: the refined joint must carry at least this share of the moved points onto the
        other state's surface (else the depth does not show the motion and the fit's joint stays).
    polish_evals: after the ICP, at most this many evaluations of a derivative-free search
        (Nelder-Mead) that lowers the truncated distance itself; 0 skips it. The ICP's
        point-to-plane residual is flat along a surface's own plane (a door panel turned a
        little about its normal, a drawer's front slid sideways), while the truncated distance
        also sees the part's edges.
    front_snap_deg / front_snap_tolerance: a slide whose closed-state moved points form one flat
        face (a drawer's front) and whose axis is within ``front_snap_deg`` of that face's
        normal takes the normal as its axis when the depth is explained about as well (truncated
        distance at most ``front_snap_tolerance`` relatively worse): drawers slide square to
        their fronts, and the depth of a front alone leaves a tilt of a few degrees free.
        0 disables it. The front is flat when one plane holds ``front_snap_share`` of its moved
        points within a voxel (a handle's points off it). An axis already within
        ``front_snap_min_deg`` of the normal is left as
        the depth put it (the normal of a sampled face is itself a tenth of a degree off).
    retype_share: a revolute joint the depth does not confirm, whose part turns about a line far
        from it (rotational share below this), is tried as a slide from the displacement of its
        box center (the axis free to move twice ``max_axis_change_deg``); when the slide is
        accepted and explains the depth better, the joint becomes prismatic. 0 disables it.
    max_axis_change_deg / max_shift_fraction / max_amount_change: a result that moves the axis,
        the axis line (or a slide's travel, as a fraction of the diagonal) or the amount
        (relative) by more than this is refused.
    unshown_axis_factor: where the depth does not show the fit's own motion (fewer than
        ``min_inliers`` of the moved points land under it) and shows the refined one, the axis
        may move this many times ``max_axis_change_deg``: staying near a joint the depth
        contradicts protects nothing, and a fit from few photos can put a slide's axis 6-8 deg
        off (the built-in kitchen unit, 10 phone photos per state: the drawer 6.3 deg off,
        77 % of its moved points landing after the refinement against 13 % before, refused at
        7.7 deg by the 5-deg bound). 1 turns it off.
    stereo: "auto" refines a colour-only capture's joints (no view has a depth map, images at
        least ``stereo_min_size`` pixels on their shorter side) against plane-sweep stereo depth
        from its views (:func:`structuregs.model.init_stereo.stereo_views`, the
        initialization's stereo); "off" (the default) leaves such joints to the silhouettes.
        On the built-in laptop (100 views per state at 160 px, a colour-only fit) it took the
        hinge from 3.5 to 2.0 mm at the hinge's middle and the axis from 0.20 to 0.04 deg, for
        about a minute of stereo on two CPU cores.
    stereo_min_size: see ``stereo``.
    unobserved_share: a direction of the joint's parameters counts as one the depth does not
        observe when the point-to-plane residual sees less than this share of the point motion
        it causes (:func:`structuregs.articulate.refine_search._unobserved`): a flat part's
        in-plane slide and spin (the laptop's lid: 4 % seen). Where the capture has masks, the
        silhouette step searches the depth's joint along those directions, and takes the
        silhouettes' choice there when they contradict the depth's; 0 turns it off.
    silhouette: "auto" refines each joint against the capture's masks too
        (:mod:`structuregs.articulate.silhouette`), with or without depth; "off" never.
    silhouette_views / silhouette_hull_resolution: views per state scored, and the voxels along
        the longest side of the grid the states' visual hulls are carved on.
    silhouette_cap_px: a carried point's distance to the other state's mask is truncated here.
    silhouette_points: at most this many points per state carry the part's evidence.
    silhouette_evals: evaluations of each Nelder-Mead search on the silhouette score.
    silhouette_min_gain: the silhouettes' joint replaces the one before when it lowers the score
        by at least this share (and by ``silhouette_min_px``).
    silhouette_pad_fraction: the part's boxes that select its hulls' points are padded by this
        fraction of the object's diagonal.
    silhouette_rounds: the evidence is taken again where the last search put the part, this
        many times in all.
    silhouette_axis: the silhouette search moves the axis too (else only the pivot and the
        amount): the visual hulls are a voxel or more fat where few views carve them, and on the
        built-in laptop (40 views at 128 px) the axis they gave was 1.2 deg off where the fit's
        was 0.6 deg.
    silhouette_margin_px: the carried points are asked to lie this far inside the masks (a
        point on a mask's edge adds this much to the score): without it every joint that keeps
        them inside scores 0, and the search stops at the edge of that set nearest its start.
    silhouette_depth_tolerance: the depth's joint stands when its silhouette score is at most
        this share (plus ``silhouette_min_px``) above the best the silhouettes find; else the
        silhouettes contradict it and their joint is taken.
    """

    mode: Literal["auto", "off"] = "auto"
    voxel_fraction: float = VOXEL_FRACTION
    points_per_view: int = 6000
    moved_voxels: float = 2.0
    gate_voxels: float = 6.0
    iterations: int = 20
    point_weight: float = 0.3
    prior_deg: float = 3.0
    prior_fraction: float = 0.1
    min_points: int = 150
    min_inliers: float = 0.5
    exposure_voxels: float = 1.0
    surfel_voxels: float = 0.25
    visibility_views: int = 40
    polish_evals: int = 400
    front_snap_deg: float = 8.0
    front_snap_tolerance: float = 0.1
    front_snap_min_deg: float = 1.0
    front_snap_share: float = 0.8
    retype_share: float = 0.3
    max_axis_change_deg: float = 5.0
    max_shift_fraction: float = 0.05
    max_amount_change: float = 0.25
    unshown_axis_factor: float = 2.0
    unobserved_share: float = 0.1
    stereo: Literal["auto", "off"] = "off"
    stereo_min_size: int = 120
    silhouette: Literal["auto", "off"] = "auto"
    silhouette_views: int = 40
    silhouette_hull_resolution: int = 96
    silhouette_cap_px: float = 4.0
    silhouette_points: int = 1500
    silhouette_evals: int = 300
    silhouette_min_gain: float = 0.1
    silhouette_min_px: float = 0.02
    silhouette_depth_tolerance: float = 0.5
    silhouette_pad_fraction: float = 0.05
    silhouette_rounds: int = 2
    silhouette_axis: bool = False
    silhouette_margin_px: float = 0.5

    def __post_init__(self) -> None:
        if self.silhouette not in ("auto", "off"):
            raise RefineConfigError(
                f"joints.refine.silhouette must be 'auto' or 'off', got {self.silhouette!r}"
            )
        if self.silhouette_margin_px < 0 or self.silhouette_rounds < 1:
            raise RefineConfigError(
                "joints.refine.silhouette_margin_px must be >= 0 and silhouette_rounds >= 1, got "
                f"{self.silhouette_margin_px} and {self.silhouette_rounds}"
            )
        if (
            self.silhouette_views < 1
            or self.silhouette_hull_resolution < 8
            or self.silhouette_points < 10
            or not self.silhouette_cap_px > 0
        ):
            raise RefineConfigError(
                "joints.refine: silhouette_views >= 1, silhouette_hull_resolution >= 8, "
                "silhouette_points >= 10 and silhouette_cap_px > 0 are needed (got "
                f"{self.silhouette_views}, {self.silhouette_hull_resolution}, "
                f"{self.silhouette_points}, {self.silhouette_cap_px})"
            )
        if self.mode not in ("auto", "off"):
            raise RefineConfigError(
                f"joints.refine.mode must be 'auto' or 'off', got {self.mode!r}"
            )
        for name in (
            "voxel_fraction", "moved_voxels", "gate_voxels", "prior_deg", "exposure_voxels"
        ):  # fmt: skip
            if not getattr(self, name) > 0:
                raise RefineConfigError(
                    f"joints.refine.{name} must be > 0, got {getattr(self, name)}"
                )
        if self.iterations < 1 or self.points_per_view < 10 or self.min_points < 3:
            raise RefineConfigError(
                "joints.refine: iterations >= 1, points_per_view >= 10 and min_points >= 3 "
                f"are needed (got {self.iterations}, {self.points_per_view}, {self.min_points})"
            )
        if min(self.front_snap_deg, self.front_snap_tolerance, self.front_snap_min_deg) < 0:
            raise RefineConfigError(
                "joints.refine.front_snap_deg, front_snap_tolerance and front_snap_min_deg must "
                f"be >= 0, got {self.front_snap_deg}, {self.front_snap_tolerance} and "
                f"{self.front_snap_min_deg}"
            )
        if self.surfel_voxels < 0:
            raise RefineConfigError(
                f"joints.refine.surfel_voxels must be >= 0, got {self.surfel_voxels}"
            )
        if not 0 < self.front_snap_share <= 1:
            raise RefineConfigError(
                f"joints.refine.front_snap_share must be in (0, 1], got {self.front_snap_share}"
            )
        if not self.unshown_axis_factor >= 1:
            raise RefineConfigError(
                f"joints.refine.unshown_axis_factor must be >= 1, got {self.unshown_axis_factor}"
            )
        if self.stereo not in ("auto", "off"):
            raise RefineConfigError(
                f"joints.refine.stereo must be 'auto' or 'off', got {self.stereo!r}"
            )
        if not 0 <= self.unobserved_share < 1:
            raise RefineConfigError(
                f"joints.refine.unobserved_share must be in [0, 1), got {self.unobserved_share}"
            )
        if self.polish_evals < 0:
            raise RefineConfigError(
                f"joints.refine.polish_evals must be >= 0, got {self.polish_evals}"
            )


@dataclass
class Refinement:
    """What the refinement did to one joint (joints.json's ``refinement`` entry).

    used: the refined joint replaced the fit's. reason: why not, when not used.
    points: moved points of state 0 and state 1 that carried the evidence.
    score_before / score_after: truncated mean distance (m) of the moved points to the other
        state's cloud under the fit's joint and under the refined one.
    inliers / inliers_before: the share of moved points within two voxels of the other state's
        cloud under the refined joint / the fit's.

    ``contradicts`` says whether the depth maps speak against the joint altogether.
    axis_change_deg / shift_m / amount_change: how far the refined joint is from the fit's
        (shift: distance between the axis lines at the part, or the change of a slide's
        travel vector; amount_change in rad or m).
    snapped_deg: a slide's axis was turned by this much onto its front's normal (0: not).
    retyped_from: the fit's joint type, when the depth changed it (else empty).
    beyond_bound: the depth showed the joint better elsewhere, farther from the fit's than the
        bounds let the refinement move it (the fit's joint stays, flagged doubtful).
    silhouette_before / silhouette_after: the silhouette score (pixels) of the joint before the
        silhouette step (the depth's when used, else the fit's) and of the joint it gave.
    silhouette_used: the silhouettes' joint was taken. silhouette_reason: what the step did.
    unobserved: the directions of the refined joint that the depth's point-to-plane residual
        does not observe (``RefineConfig.unobserved_share``), each a change of the joint that
        moves the part's points by one voxel (RMS): "turn" (rotation vector of the axis, rad),
        "pivot" (m), "amount" (rad or m, along "axis", the refined axis), "seen" (the share of
        the motion the depth sees).
    unobserved_move_m: how far (RMS point motion, m) the depth refinement moved the joint from
        the fit's along those directions, on the depth score alone.
    depth_from: "stereo" where the depth was the plane-sweep stereo of a colour-only capture
        (``RefineConfig.stereo``), else empty (the capture's depth maps, or none).
    """

    used: bool
    reason: str
    points: tuple[int, int] = (0, 0)
    voxel_m: float = 0.0
    score_before: float = math.nan
    score_after: float = math.nan
    inliers: float = 0.0
    inliers_before: float = 0.0
    axis_change_deg: float = 0.0
    shift_m: float = 0.0
    amount_change: float = 0.0
    snapped_deg: float = 0.0
    retyped_from: str = ""
    beyond_bound: bool = False
    silhouette_before: float = math.nan
    silhouette_after: float = math.nan
    silhouette_used: bool = False
    silhouette_reason: str = ""
    unobserved: list[dict[str, Any]] = field(default_factory=list)
    unobserved_move_m: float = 0.0
    depth_from: str = ""

    def summary(self) -> str:
        """One line for the CLI."""
        sil = (
            f"; silhouettes {self.silhouette_before:.3f} -> {self.silhouette_after:.3f} px: "
            f"{self.silhouette_reason}"
            if self.silhouette_reason
            else ""
        )
        if not self.used and self.silhouette_used:
            return f"refined against the silhouettes (depth: {self.reason}){sil}"
        if not self.used:
            return f"kept the fit's values: {self.reason}{sil}"
        return (
            f"refined against {'stereo ' if self.depth_from == 'stereo' else ''}depth: axis "
            f"{self.axis_change_deg:.2f} deg, shift "
            f"{self.shift_m * 1000:.1f} mm, residual {self.score_before * 1000:.2f} -> "
            f"{self.score_after * 1000:.2f} mm over {sum(self.points)} points"
            + (f", squared to its front ({self.snapped_deg:.2f} deg)" if self.snapped_deg else "")
            + (
                f", a {self.retyped_from} in the fit, a slide in the depth"
                if self.retyped_from
                else ""
            )
            + (
                f", {len(self.unobserved)} direction(s) it does not observe (moved "
                f"{self.unobserved_move_m * 1000:.1f} mm along them)"
                if self.unobserved
                else ""
            )
            + sil
        )

    def contradicts(self, cfg: RefineConfig) -> bool:
        """The moved points were found but neither the fit's joint nor the refined one carries
        enough of them onto the other state's surface."""
        return math.isfinite(self.score_before) and (
            max(self.inliers, self.inliers_before) < cfg.min_inliers
        )

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["points"] = [int(x) for x in self.points]
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()
        }

    @staticmethod
    def from_dict(d: dict[str, Any]) -> Refinement:
        kw = {k: d[k] for k in Refinement.__dataclass_fields__ if k in d}
        for k in ("score_before", "score_after", "silhouette_before", "silhouette_after"):
            if kw.get(k) is None:
                kw[k] = math.nan
        kw["points"] = tuple(int(x) for x in kw.get("points", (0, 0)))
        return Refinement(**kw)
