"""Printed ArUco markers: the ``--marker DICT:ID:SIZE_M`` spec, its corners in the marker's own
frame, and OpenCV's dictionary of it. One home for the renderer that prints a marker into a
room scene (``structuregs.capture.room``) and the SfM stage that finds it in photos and puts the
world frame on it (``structuregs.sfm.frame``). OpenCV is imported only when a dictionary is
needed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from structuregs.errors import CaptureError

ARUCO_DICTS = (
    "DICT_4X4_50",
    "DICT_4X4_100",
    "DICT_4X4_250",
    "DICT_4X4_1000",
    "DICT_5X5_50",
    "DICT_5X5_100",
    "DICT_5X5_250",
    "DICT_5X5_1000",
    "DICT_6X6_50",
    "DICT_6X6_100",
    "DICT_6X6_250",
    "DICT_6X6_1000",
    "DICT_7X7_50",
    "DICT_7X7_100",
    "DICT_7X7_250",
    "DICT_7X7_1000",
    "DICT_ARUCO_ORIGINAL",
)


@dataclass(frozen=True)
class MarkerSpec:
    """A printed square ArUco marker: OpenCV dictionary name, marker id, black-square side (m)."""

    dictionary: str
    id: int
    size: float

    @classmethod
    def parse(cls, text: str) -> MarkerSpec:
        """``DICT:ID:SIZE_M``, e.g. ``DICT_4X4_50:0:0.15`` (the DICT_ prefix may be left out)."""
        parts = str(text).split(":")
        if len(parts) != 3:
            raise CaptureError(
                f"--marker {text!r}: expected DICT:ID:SIZE_M, e.g. DICT_4X4_50:0:0.15"
            )
        name = parts[0].strip().upper()
        if not name.startswith("DICT_"):
            name = "DICT_" + name
        if name not in ARUCO_DICTS:
            raise CaptureError(
                f"--marker {text!r}: unknown ArUco dictionary {parts[0]!r}; choose one "
                f"of {', '.join(ARUCO_DICTS)}"
            )
        try:
            mid, size = int(parts[1]), float(parts[2])
        except ValueError as e:
            raise CaptureError(
                f"--marker {text!r}: ID must be an integer and SIZE_M a number in meters"
            ) from e
        if not (np.isfinite(size) and size > 0):
            raise CaptureError(f"--marker {text!r}: SIZE_M must be a positive length in meters")
        d = aruco_dictionary(name)
        if not 0 <= mid < d.bytesList.shape[0]:
            raise CaptureError(f"--marker {text!r}: {name} holds ids 0..{d.bytesList.shape[0] - 1}")
        return cls(name, mid, size)

    def __str__(self) -> str:
        return f"{self.dictionary}:{self.id}:{self.size:g}"

    def corners(self) -> np.ndarray:  # [4, 3] in the marker frame, OpenCV's corner order
        """Corners in the marker's frame (z out of the printed face, x along the first edge):
        OpenCV's order, top-left, top-right, bottom-right, bottom-left as the marker is read."""
        h = self.size / 2
        return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def aruco_dictionary(name: str):
    import cv2

    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
