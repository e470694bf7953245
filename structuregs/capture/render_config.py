"""Settings of the MuJoCo capture renderer (``structuregs render``)."""

from __future__ import annotations

from dataclasses import dataclass

PARIS_WIDTH = 800
PARIS_FOCAL = 1111.1  # pixels at 800 px: PARIS's Blender camera (fov ~39.6 deg)
MAX_IMAGE_SIDE = 8192  # pixels: larger renders would take all the memory
MAX_VIEWS = 10_000


@dataclass(frozen=True)
class RenderConfig:
    """Options of ``structuregs render`` (each field is a CLI option)."""

    views: int = 100
    """views per state (PARIS: 100; sparse: 10)"""
    width: int = 800
    height: int = 800
    fx: float | None = None
    """focal length in pixels; None = 1111.1 * width / 800 (PARIS field of view at any size)"""
    fy: float | None = None
    radius: float = 3.0
    """camera distance from the object center, in bounding-sphere radii of the object"""
    seed: int = 0
    min_polar_deg: float = 0.0
    max_polar_deg: float = 85.0
    """cameras at polar angles (from +z) in this band, area-uniform on the sphere cap"""
    same_cameras: bool = False
    """use the same cameras for both states (default: independent draws, like separate photos)"""
    cameras_file: str | None = None
    """PARIS camera_<split>.json or our cameras.json: use its cameras for both states"""
    end_fraction: float = 0.5
    """end value of each movable joint = lower + end_fraction * (upper - lower)"""
    joint_values: tuple[tuple[str, float | None, float], ...] = ()
    """(joint name, start value or None for the lower limit, end value) in the asset's units"""
    beyond_limits: bool = False
    """accept ``joint_values`` outside a joint's limits (the ground truth then records a pose
    the asset's own limits forbid)"""
    depth: bool = False
    part_labels: bool = True
    """also write parts/NNNN.png (ground-truth part label per pixel)"""
    scene: str = "none"
    """"none": the object alone on black (exact masks, PARIS-like); "room": the object on the
    floor of a textured room, hand-held camera walks, JPEG photos in ``photos/`` (a test bed
    for ``structuregs sfm``; see ``structuregs.capture.room``); "wall": the same room with the
    object's back against a wall (built-in furniture) and photos from the front half-space;
    "desk": a table-top object on a desk in a room of real size, photographed close (the
    desk top is the support plane, z = 0)"""
    marker: str | None = None
    """room scene: an ArUco marker DICT:ID:SIZE_M on the floor at the world origin"""
    jpeg_quality: int = 92
    """room scene: quality of the JPEG photos"""
    effects: str = ""
    """room scene: what a phone does to the photos, ``phone`` (all at level 1), ``phone=LEVEL``
    or a list such as ``exposure,noise=2,lens`` (see ``structuregs.capture.phone``)"""
    progress: bool = True
