"""``model.urdf`` -> OpenUSD (``usd/<name>.usdc``) through the Newton project's maintained
``urdf-usd-converter`` from PyPI (``pip install 'structuregs[usd]'``): what Isaac Sim, Newton
and other USD loaders open. The converter keeps the joints (``PhysicsRevoluteJoint`` limits in
degrees, ``PhysicsPrismaticJoint`` in meters), the joint friction and damping and the MTL
colors; ``joint_limits`` reads them back so the export can be checked against
``expected_limits.json``.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from pathlib import Path

from structuregs.errors import ExportError, MissingDependencyError

USD_DIR = "usd"


def require_converter():
    """The converter class; MissingDependencyError (before any long run) if not installed."""
    return _converter()


def _converter():
    try:
        from urdf_usd_converter import Converter
    except ImportError as e:
        raise MissingDependencyError(
            f"--usd needs urdf-usd-converter: pip install 'structuregs[usd]' ({e})"
        ) from e
    return Converter


def write_usd(asset_dir: str | Path) -> Path:
    """Convert ``asset_dir/model.urdf`` into ``asset_dir/usd/`` (replaced as a whole, written
    beside and moved into place); returns the ``.usdc`` file."""
    asset_dir = Path(asset_dir)
    urdf = asset_dir / "model.urdf"
    if not urdf.is_file():
        raise ExportError(f"{asset_dir}: no model.urdf to convert to USD")
    Converter = _converter()
    out = asset_dir / USD_DIR
    tmp = Path(tempfile.mkdtemp(prefix=".usd-", dir=asset_dir))
    try:
        try:
            path = Converter(layer_structure=False, scene=False).convert(str(urdf), str(tmp))
        except Exception as e:  # noqa: BLE001 - the converter's own errors, one line
            raise ExportError(f"{urdf}: the URDF-to-USD converter failed: {e}") from e
        name = Path(str(path.path)).name
        if out.exists():
            shutil.rmtree(out)
        tmp.rename(out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return out / name


def joint_limits(usd_file: str | Path) -> dict[str, dict]:
    """{joint: {"type", "lower", "upper"}} of the USD's revolute and prismatic joints, in
    radians and meters (USD keeps revolute limits in degrees)."""
    from pxr import Usd, UsdPhysics

    stage = Usd.Stage.Open(str(usd_file))
    out = {}
    for prim in stage.Traverse():
        if prim.IsA(UsdPhysics.RevoluteJoint):
            kind, scale = "revolute", math.pi / 180
        elif prim.IsA(UsdPhysics.PrismaticJoint):
            kind, scale = "prismatic", 1.0
        else:
            continue
        lo = prim.GetAttribute("physics:lowerLimit").Get()
        hi = prim.GetAttribute("physics:upperLimit").Get()
        out[prim.GetName()] = {"type": kind, "lower": float(lo) * scale, "upper": float(hi) * scale}
    return out
