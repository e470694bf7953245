"""In-memory two-state capture: the one representation every reader converts to.

Conventions (see docs/capture_format.md):
- world frame is right-handed, z-up, meters (an asset keeps its own world frame);
- cameras are OpenCV: x right, y down, z forward; ``viewmat`` is world-to-camera (4x4);
  ``K`` is in pixels with pixel centers at +0.5;
- state 0 ("start") is joint position q = 0, state 1 ("end") is q = q1.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

STATE_NAMES: tuple[str, str] = ("start", "end")
JointType = Literal["revolute", "prismatic"]


@dataclass(frozen=True)
class Camera:
    """A pinhole camera, OpenCV convention.

    K: [3, 3] intrinsics in pixels. viewmat: [4, 4] world-to-camera rigid transform.
    """

    K: np.ndarray  # [3, 3]
    viewmat: np.ndarray  # [4, 4] world-to-camera
    width: int
    height: int

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=np.float64)
        V = np.asarray(self.viewmat, dtype=np.float64)
        if K.shape != (3, 3):
            raise ValueError(f"camera K must be 3x3, got shape {K.shape}")
        if V.shape != (4, 4):
            raise ValueError(f"camera viewmat must be 4x4, got shape {V.shape}")
        if not (np.isfinite(K).all() and np.isfinite(V).all()):
            raise ValueError("camera K/viewmat contain non-finite numbers")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "viewmat", V)

    @property
    def camtoworld(self) -> np.ndarray:  # [4, 4]
        return np.linalg.inv(self.viewmat)

    @property
    def center(self) -> np.ndarray:  # [3] camera center in world
        R, t = self.viewmat[:3, :3], self.viewmat[:3, 3]
        return -R.T @ t

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points [N, 3] -> (pixel coords [N, 2] (x, y), camera-frame depth z [N])."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        cam = pts @ self.viewmat[:3, :3].T + self.viewmat[:3, 3]
        z = cam[:, 2]
        uv = cam @ self.K.T
        with np.errstate(divide="ignore", invalid="ignore"):
            pix = uv[:, :2] / uv[:, 2:3]
        return pix, z


@dataclass
class View:
    """One image of one state.

    rgb: [H, W, 3] uint8. mask: [H, W] bool (object pixels). depth: [H, W] float32 z-depth in
    meters along the camera axis, 0 where unknown/background; None when the capture has none.
    part_labels: [H, W] uint8 ground-truth part label per pixel (0 background, 1 the base,
    k + 1 movable part k in ``GroundTruth.parts`` order); only synthetic captures have it.
    """

    name: str
    rgb: np.ndarray  # [H, W, 3] uint8
    mask: np.ndarray  # [H, W] bool
    camera: Camera
    depth: np.ndarray | None = None  # [H, W] float32, meters
    part_labels: np.ndarray | None = None  # [H, W] uint8, 0 = background

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])


@dataclass
class StateCapture:
    """All views of one articulation state ("start" or "end").

    points: [M, 3] optional 3D points of this state in the world frame (e.g. SfM points whose
    track has images of this state; a point seen in both states is in both); point_colors:
    [M, 3] uint8 their RGB, or None.
    """

    name: str
    views: list[View]
    points: np.ndarray | None = None  # [M, 3] float64, world frame, meters
    point_colors: np.ndarray | None = None  # [M, 3] uint8

    def __post_init__(self) -> None:
        if self.points is not None:
            pts = np.asarray(self.points, dtype=np.float64)
            if pts.ndim != 2 or pts.shape[1] != 3:
                raise ValueError(
                    f"state {self.name!r}: points must be [M, 3], got shape {pts.shape}"
                )
            self.points = pts
        if self.point_colors is not None:
            col = np.asarray(self.point_colors)
            if self.points is None or col.shape != self.points.shape:
                raise ValueError(
                    f"state {self.name!r}: point_colors must be [M, 3] like points, got shape "
                    f"{col.shape}"
                )
            self.point_colors = col.astype(np.uint8)

    def __len__(self) -> int:
        return len(self.views)


@dataclass
class GTJoint:
    """Ground-truth joint of one movable part, world frame at state 0.

    axis: unit [3]. pivot: a point on the axis line [3] (revolute; for prismatic a point on the
    moving part, informative only). amount: motion from state 0 to state 1 along/about +axis
    (radians or meters). lower/upper: the asset's joint limits expressed relative to state 0
    (state 0 has q = 0), if known.
    """

    name: str
    type: JointType
    axis: np.ndarray  # [3]
    pivot: np.ndarray  # [3]
    amount: float
    child: str  # name of the movable part (link) it moves
    lower: float | None = None
    upper: float | None = None


@dataclass
class GTPart:
    """Ground-truth part: a rigid group of links, its mesh (world frame, state 0) and its joint."""

    name: str
    mesh: Path | None  # absolute path once read; relative to the capture in gt.json
    movable: bool
    joint: str | None = None  # GTJoint.name for movable parts


@dataclass
class GroundTruth:
    joints: list[GTJoint]
    parts: list[GTPart]
    source: str | None = None  # e.g. the asset the capture was rendered from

    def joint(self, name: str) -> GTJoint:
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(f"no ground-truth joint {name!r}; have {[j.name for j in self.joints]}")


@dataclass
class Capture:
    """A two-state capture. ``states[0]`` is "start" (q = 0), ``states[1]`` is "end"."""

    states: tuple[StateCapture, StateCapture]
    gt: GroundTruth | None = None
    root: Path | None = None
    meta: dict = field(default_factory=dict)

    @property
    def start(self) -> StateCapture:
        return self.states[0]

    @property
    def end(self) -> StateCapture:
        return self.states[1]
