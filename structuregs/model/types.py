"""Typed hand-off from reconstruction (``structuregs fit``) to post-processing.

A fitted object is a list of parts; part 0 is the fixed base. Each part has its oriented box at
state 0 (from T0), its rigid motion T1 (state 0 -> state 1, identity for the base) and its
Gaussians in the world frame at state 0. Everything here is numpy: no tensors cross this line.

Fit folder layout written by ``structuregs.train`` and read by ``load_fit``:
    fit/
      config.json          resolved training config
      parts.json           [{"id", "name", "is_base", "box": {...}, "motion": {...}, "ply"}]
      gaussians/part_K.ply 3DGS-style PLY per part (world frame, state 0)
      losses.csv           step, loss terms
      checkpoint.pt        trainer state for --resume
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class OrientedBox:
    """Box centered at ``center`` with half-extents ``half_extents`` along the columns of ``rotation``."""

    center: np.ndarray  # [3]
    rotation: np.ndarray  # [3, 3], columns are the box axes in world
    half_extents: np.ndarray  # [3]

    def corners(self) -> np.ndarray:  # [8, 3]
        signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
        return self.center + (signs * self.half_extents) @ self.rotation.T

    def contains(self, points: np.ndarray, pad: float = 0.0) -> np.ndarray:  # [N] bool
        local = (np.asarray(points) - self.center) @ self.rotation
        return np.all(np.abs(local) <= self.half_extents + pad, axis=-1)


@dataclass
class RigidMotion:
    """x1 = R @ x0 + t (world frame), mapping state 0 to state 1."""

    R: np.ndarray  # [3, 3]
    t: np.ndarray  # [3]

    @staticmethod
    def identity() -> RigidMotion:
        return RigidMotion(np.eye(3), np.zeros(3))

    def apply(self, points: np.ndarray) -> np.ndarray:  # [N, 3] -> [N, 3]
        return np.asarray(points) @ self.R.T + self.t

    def displacement(self, point: np.ndarray) -> np.ndarray:  # [3] -> [3]
        """Where ``point`` goes minus where it was: a part's slide, measured at its box center
        (``t`` alone also holds the rotation's swing of the world origin)."""
        p = np.asarray(point, float)
        return self.R @ p + self.t - p

    def matrix(self) -> np.ndarray:  # [4, 4]
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = self.R, self.t
        return M


@dataclass
class PartGaussians:
    """Gaussians of one part in the world frame at state 0, activated values.

    opacities in (0, 1); sh are spherical-harmonic coefficients [N, (deg+1)^2, 3] with the DC
    term first (RGB = 0.5 + C0 * sh[:, 0] for degree 0, as in gsplat/3DGS).
    """

    means: np.ndarray  # [N, 3]
    covars: np.ndarray  # [N, 3, 3]
    opacities: np.ndarray  # [N]
    sh: np.ndarray  # [N, K, 3]

    def __len__(self) -> int:
        return int(self.means.shape[0])

    @property
    def sh_degree(self) -> int:
        return int(round(np.sqrt(self.sh.shape[1]))) - 1


@dataclass
class FittedPart:
    id: int
    name: str
    is_base: bool
    box: OrientedBox  # state 0
    motion: RigidMotion  # state 0 -> state 1 (identity for the base)
    gaussians: PartGaussians | None = None


@dataclass
class FitResult:
    parts: list[FittedPart]
    capture_path: str | None = None

    @property
    def base(self) -> FittedPart:
        return next(p for p in self.parts if p.is_base)

    @property
    def movable(self) -> list[FittedPart]:
        return [p for p in self.parts if not p.is_base]
