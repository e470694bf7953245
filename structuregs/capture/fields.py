"""Checked values of capture files: JSON files, matrices, numbers and pixel counts, each
refused with a CaptureError that names the file and the field."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from structuregs.errors import CaptureError


def _load_json(path: Path, what: str):
    if not path.is_file():
        raise CaptureError(f"{what} not found: {path}")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise CaptureError(f"{what} {path} is not valid JSON: {e}") from e


def _matrix(value, shape: tuple[int, int], where: str) -> np.ndarray:
    try:
        M = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise CaptureError(f"{where}: not a numeric matrix ({e})") from e
    if M.shape != shape:
        if shape == (4, 4) and M.shape == (3, 4):
            M = np.vstack([M, [0.0, 0.0, 0.0, 1.0]])
        else:
            raise CaptureError(
                f"{where}: expected a {shape[0]}x{shape[1]} matrix, got shape {M.shape}"
            )
    if not np.isfinite(M).all():
        raise CaptureError(f"{where}: matrix has non-finite entries")
    return M


def _number(value, where: str, low: float = 0.0, high: float = math.inf) -> float:
    """A JSON number strictly between ``low`` and ``high``; CaptureError naming ``where``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CaptureError(f"{where} must be a number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and low < v < high):
        raise CaptureError(f"{where} must be a finite number in ({low:g}, {high:g}), got {value!r}")
    return v


def _pixels(value, where: str) -> int:
    """A positive whole number of pixels (a JSON int, or a float such as 800.0)."""
    v = _number(value, where)
    if v != int(v):
        raise CaptureError(f"{where} must be a whole number of pixels, got {value!r}")
    return int(v)
