"""Settings and result of the part initialization (:func:`structuregs.model.init.initialize_parts`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from structuregs.model.motion_init import MotionInitConfig
from structuregs.model.motion_split import MotionSplitConfig
from structuregs.model.types import OrientedBox, RigidMotion

PointSource = Literal["auto", "hull", "depth", "hull+depth", "sfm", "hull+sfm"]
POINT_SOURCES = ("auto", "hull", "depth", "hull+depth", "sfm", "hull+sfm")


@dataclass(frozen=True)
class InitConfig:
    """Options of :func:`initialize_parts` (all lengths in meters unless named *_voxels)."""

    num_parts: int | None = None
    """Total number of parts including the base (a one-drawer cabinet has 2); None: from the clusters."""
    resolution: int = 64
    """Voxels along the longest side of the object's bounds (the grid is cubic)."""
    hull_tolerance: int | None = None
    """Views a voxel may fall outside the mask in and still be kept; None: 5% of the views (rounded down)."""
    bounds: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    """(min xyz, max xyz) of the working volume; None: estimated from cameras and masks."""
    point_source: PointSource = "auto"
    """"hull", "depth", "hull+depth", "sfm", "hull+sfm" or "auto" (hull+depth when all views have
    depth, else hull+sfm when both states have 3D points, else hull)."""
    stereo: Literal["auto", "on", "off"] = "auto"
    """Plane-sweep stereo depth maps from the views when no view has one
    (structuregs.model.init_stereo): "auto" = unless the capture comes from photos (whose
    stereo the sfm stage ran), its images are smaller than ``stereo_min_size`` or the point
    source excludes depth."""
    stereo_min_size: int = 120
    """Shorter image side (pixels) below which "auto" keeps the visual hull: the sweep's 7-pixel
    windows span a tenth of a 64 px image, and its depth there split one drawer into two parts."""
    stereo_max_size: int = 320
    """Longest image side (pixels) of the stereo and of the initialization that uses its depth:
    larger views are downscaled first (K scaled). The init's 64-voxel grid needs no more, and an
    800 px capture (the paper's) has 6.25 times the pixels to sweep: its 100 + 100 views take
    2-3 min at 320 px on 2 cores."""
    stereo_free_space: Literal["votes", "depth", "masks"] = "votes"
    """What the motion estimate's seen-empty test uses when the depth comes from the stereo:
    the other state's masks and its depth read as noisy ("votes", see
    ``structuregs.model.visual_hull.FreeSpace``: a view's depth counts only at pixels that have
    one, and only where such views outnumber the ones that put a surface at the point), its
    masks and depth as exact depth is read ("depth": a stereo outlier beyond the true surface,
    or a neighbouring pixel's depth on a sparse map, calls the surface in front of it empty), or
    its masks alone ("masks"). PartNet 45780 at 160 px (stereo on 21-23 % of the pixels): the
    right door turns put 77-84 % of the door in seen-empty space with "depth", 4-7 % with
    "votes". PartNet 40147 at 800 px (stereo at 320 px): "depth" refuses both true motions,
    "masks" accepts the door at 45.6 deg (true 45) and the drawer turned 3.3 deg."""
    sfm_mask_fraction: float = 0.8
    """SfM points are kept when they project inside the object mask in at least this fraction of
    their state's views (the rest is background: table, walls)."""
    hull_points: Literal["visible", "all"] = "visible"
    """With the hull source, which voxels are classified: the ones a camera sees first ("visible",
    drops the hull's unobservable phantom volume) or all occupied voxels."""
    motion_threshold: float | None = None
    """Absolute motion-cue threshold (m); None: max(voxels, rel) below."""
    motion_threshold_voxels: float = 3.0
    motion_threshold_rel: float = 0.02
    """Fraction of the state-0 object's bounding-box diagonal."""
    dbscan_eps_voxels: float = 2.0
    dbscan_min_samples: int = 8
    min_cluster_points: int = 30
    min_cluster_fraction: float = 0.01
    """Clusters below max(min_cluster_points, fraction * state points) are noise when num_parts is None."""
    moving_state: Literal["auto", "both"] | int = "auto"
    """Which state's moving points define the movable boxes: "auto", 0, 1 or "both" (see module doc)."""
    box_fit: Literal["auto", "obb", "upright", "pca"] = "auto"
    """Box fit per cluster, see :func:`fit_box` ("auto": gravity-aligned unless a tilted box is much tighter)."""
    motion: MotionInitConfig = field(default_factory=MotionInitConfig)
    """Settings of the motion estimate (structuregs.model.motion_init)."""
    motion_split: MotionSplitConfig = field(default_factory=MotionSplitConfig)
    """Settings of the split of a moving cluster that several rigid motions explain (touching
    doors and drawers; structuregs.model.motion_split), with depth points only."""
    check_base: bool = True
    """Refuse a capture whose object moved as a whole between the states, or whose states show
    different objects (structuregs.model.same_base): the split into a base and moving parts
    needs a base that stayed in place."""
    motion_estimate: Literal["auto", "on", "off"] = "auto"
    """Estimate each part's motion T1 from the two point clouds (structuregs.model.motion_init):
    "auto" = when the points are depth surfaces or "hull+sfm" (hull points fill concavities and
    blur it; "sfm" alone accepted flipped doors and turned drawers, see docs/losses_and_init.md)."""


@dataclass
class InitResult:
    """Initial boxes (state 0 frame, part 0 = base) and what they came from.

    points[s]: [N_s, 3] the point cloud of state s; labels[s]: [N_s] int, 0 = static (base),
    k >= 1 = in the cluster that made part k's box, -1 = moving but in no kept cluster;
    motion_cue[s]: [N_s] nearest-neighbour distance to the other state's cloud (m).
    motions[k]: part k's rigid motion from the boxes' state (``diagnostics["moving_state"]``) to
    the other one, measured on the point clouds (structuregs.model.motion_init) where
    ``diagnostics["motion_estimate"]`` marks it accepted; the identity otherwise.
    """

    boxes: list[OrientedBox]
    motions: list[RigidMotion]
    points: tuple[np.ndarray, np.ndarray]
    labels: tuple[np.ndarray, np.ndarray]
    motion_cue: tuple[np.ndarray, np.ndarray]
    diagnostics: dict = field(default_factory=dict)

    @property
    def num_parts(self) -> int:
        return len(self.boxes)

    @property
    def motions_from_stereo(self) -> bool:
        """Whether the measured motions come from plane-sweep stereo points (a colour-only
        capture), not from the capture's depth maps or 3D points."""
        stereo = self.diagnostics.get("stereo") or {}
        return bool(stereo.get("used")) and "depth" in str(self.diagnostics.get("point_source"))

    @property
    def estimated_parts(self) -> list[int]:
        """Movable parts (1-based) whose motion was measured on the point clouds."""
        return [
            int(r["part"]) for r in self.diagnostics.get("motion_estimate", []) if r.get("accepted")
        ]
