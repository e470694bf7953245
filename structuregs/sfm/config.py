"""Options of ``structuregs sfm`` (one frozen dataclass; each field is a CLI option)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SfmConfig:
    """Options of ``structuregs sfm`` (each is a CLI option)."""

    marker: str | None = None
    """ArUco marker DICT:ID:SIZE_M seen in the photos: scale and world frame from it"""
    object_height: float | None = None
    """without a marker: the object's height in meters (its top above the floor) sets the scale"""
    max_image_size: int = 1600
    """long side of the working photos (pixels); larger photos are downscaled"""
    max_features: int = 4096
    """SIFT features per photo"""
    exhaustive_max_images: int = 80
    """exhaustive matching up to this many photos in all; beyond, sequential + cross-state"""
    sequential_overlap: int = 8
    """beyond exhaustive: neighbours matched in shooting order within a state"""
    cross_stride: int = 3
    """beyond exhaustive: every n-th photo of a state is matched to all photos of the other"""
    camera_model: str = "SIMPLE_RADIAL"
    """COLMAP camera model shared by all photos (distortion is removed before the fit)"""
    auto_masks: bool = True
    """segment the object automatically where no mask is given (else every photo needs one)"""
    depth: bool = True
    """depth maps of the object by plane-sweep stereo (the initialization's surface points)"""
    num_threads: int = 2
    """threads for feature extraction and matching (mapping runs on one thread, so that the
    same seed gives the same model on every run)"""
    seed: int = 0
    progress: bool = True
