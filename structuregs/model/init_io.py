"""Write and read an initialization file (``init.json``): the part boxes a fit starts from.

``structuregs init CAPTURE --out init.json`` writes what :func:`structuregs.model.init.initialize_parts`
found; ``structuregs fit CAPTURE --init init.json`` starts from it instead of running the
initialization again. Users can inspect or hand-edit the boxes, or compute them from a richer
capture (e.g. one rendered with depth) and fit a capture without depth taken from the same
object and cameras.

Layout::

    {"format": "structuregs-init", "version": 1,
     "moving_state": 1,              # capture state the boxes describe (0 or 1)
     "parts": [{"name": "base", "center": [3], "rotation": [[3x3]] (columns = box axes),
                "half_extents": [3],
                "motion": {"R": [[3x3]], "t": [3]}},   # optional: T1 from moving_state to the
               ...],                                   # other state (the base has none);
                                                       # "refine_after_search": true: measured on
                                                       # stereo points, held until the fit's
                                                       # motion search, then refined
     "diagnostics": {...}}           # what the initialization reported (informative only)
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from structuregs.errors import FitError
from structuregs.geometry import project_to_rotation
from structuregs.io_utils import read_json, write_json
from structuregs.model.types import OrientedBox, RigidMotion
from structuregs.safety import chmod_like_open

INIT_FORMAT = "structuregs-init"


@dataclass
class InitFile:
    boxes: list[OrientedBox]
    """base first"""
    moving_state: int
    motions: dict[int, RigidMotion] = field(default_factory=dict)
    """{movable part k >= 1: T1 from moving_state to the other state}, where the file has one"""
    released: list[int] = field(default_factory=list)
    """parts of ``motions`` the fit refines from its motion-search step on (measured on stereo
    points) instead of holding them"""


def save_init(
    path: Path | str,
    boxes: Sequence[OrientedBox],
    moving_state: int,
    diagnostics: dict | None = None,
    names: Sequence[str] | None = None,
    motions: dict[int, RigidMotion] | None = None,
    released: Sequence[int] = (),
) -> Path:
    """Write ``init.json`` atomically (a temporary file beside it, then a rename). ``released``:
    the parts of ``motions`` marked ``refine_after_search`` (see ``InitFile.released``)."""
    path = Path(path)
    if moving_state not in (0, 1):
        raise FitError(f"moving_state must be 0 or 1, got {moving_state!r}")
    names = (
        list(names) if names is not None else ["base"] + [f"part_{k}" for k in range(1, len(boxes))]
    )
    data: dict[str, Any] = {
        "format": INIT_FORMAT,
        "version": 1,
        "moving_state": int(moving_state),
        "parts": [
            {
                "name": n,
                "center": np.round(np.asarray(b.center, float), 9),
                "rotation": np.round(np.asarray(b.rotation, float), 9),
                "half_extents": np.round(np.asarray(b.half_extents, float), 9),
            }
            for n, b in zip(names, boxes)
        ],
        "diagnostics": diagnostics or {},
    }
    for k, m in (motions or {}).items():
        data["parts"][k]["motion"] = {
            "R": np.round(np.asarray(m.R, float), 9),
            "t": np.round(np.asarray(m.t, float), 9),
            **({"refine_after_search": True} if k in released else {}),
        }
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(fd)
    try:
        write_json(tmp, data)
        chmod_like_open(tmp)  # the user's umask, not mkstemp's 0600
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def _rotation(path: Path, name: str, what: str, R: np.ndarray) -> np.ndarray:
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-4 or np.linalg.det(R) < 0:
        raise FitError(f"{path}: part {name!r} {what} is not a proper rotation matrix")
    return project_to_rotation(R)


def load_init(path: Path | str) -> InitFile:
    """Read ``init.json``. Errors name the file and the part."""
    path = Path(path)
    d = read_json(path, "initialization file")
    if not isinstance(d, dict) or d.get("format") != INIT_FORMAT:
        raise FitError(
            f'{path} is not a structuregs init file (expected "format": "{INIT_FORMAT}"); '
            "write one with `structuregs init CAPTURE --out init.json`"
        )
    state = d.get("moving_state")
    if state not in (0, 1):
        raise FitError(f"{path}: moving_state must be 0 or 1, got {state!r}")
    parts = d.get("parts")
    if not isinstance(parts, list) or len(parts) < 2:
        raise FitError(
            f'{path}: needs a base box and at least one movable box under "parts", '
            f"got {0 if not isinstance(parts, list) else len(parts)}"
        )
    boxes: list[OrientedBox] = []
    motions: dict[int, RigidMotion] = {}
    released: list[int] = []
    for i, p in enumerate(parts):
        name = p.get("name", f"#{i}") if isinstance(p, dict) else f"#{i}"
        try:
            c = np.asarray(p["center"], float).reshape(3)
            R = np.asarray(p["rotation"], float).reshape(3, 3)
            h = np.asarray(p["half_extents"], float).reshape(3)
        except (KeyError, TypeError, ValueError) as e:
            raise FitError(
                f"{path}: part {name!r} needs center [3], rotation [3x3] and half_extents [3] ({e})"
            ) from e
        if not (np.isfinite(c).all() and np.isfinite(R).all() and np.isfinite(h).all()):
            raise FitError(f"{path}: part {name!r} has a non-finite number")
        if (h <= 0).any():
            raise FitError(f"{path}: part {name!r} has half_extents {h.tolist()}; all must be > 0")
        boxes.append(
            OrientedBox(
                center=c,
                rotation=_rotation(path, name, "rotation (columns = box axes)", R),
                half_extents=h,
            )
        )
        if "motion" in p and i > 0:
            try:
                Rm = np.asarray(p["motion"]["R"], float).reshape(3, 3)
                tm = np.asarray(p["motion"]["t"], float).reshape(3)
            except (KeyError, TypeError, ValueError) as e:
                raise FitError(f"{path}: part {name!r} motion needs R [3x3] and t [3] ({e})") from e
            if not (np.isfinite(Rm).all() and np.isfinite(tm).all()):
                raise FitError(f"{path}: part {name!r} motion has a non-finite number")
            motions[i] = RigidMotion(R=_rotation(path, name, "motion R", Rm), t=tm)
            if p["motion"].get("refine_after_search", False) is True:
                released.append(i)
    return InitFile(boxes=boxes, moving_state=int(state), motions=motions, released=released)


__all__ = ["INIT_FORMAT", "InitFile", "load_init", "save_init"]
