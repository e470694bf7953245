"""Two-state captures: the in-memory ``Capture``, readers for our format, PARIS, NeRF-synthetic
and COLMAP (structuregs.capture.colmap) layouts, and a MuJoCo renderer that makes captures with exact ground truth from URDF/MJCF assets.

Public API: ``read_capture``, ``write_capture`` (structuregs.capture.io), ``render_capture``,
``RenderConfig`` (structuregs.capture.render), ``resolve_asset`` (structuregs.capture.assets),
``list_builtins`` (structuregs.capture.builtins). MuJoCo and trimesh are imported only inside the
functions that need them.
"""

from structuregs.capture.assets import resolve_asset
from structuregs.capture.builtins import list_builtins
from structuregs.capture.io import read_capture, write_capture
from structuregs.capture.render import RenderConfig, render_capture
from structuregs.capture.types import (
    STATE_NAMES,
    Camera,
    Capture,
    GroundTruth,
    GTJoint,
    GTPart,
    StateCapture,
    View,
)

__all__ = [
    "STATE_NAMES",
    "Camera",
    "Capture",
    "GroundTruth",
    "GTJoint",
    "GTPart",
    "StateCapture",
    "View",
    "read_capture",
    "write_capture",
    "resolve_asset",
    "list_builtins",
    "RenderConfig",
    "render_capture",
]
