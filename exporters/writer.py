"""``write_asset``: one ``ArticulatedAsset`` -> a complete asset folder, written atomically.

    ASSET_DIR/
      model.urdf            URDF (explicit inertials, effort/velocity limits, <mujoco> block)
      model.xml             MJCF (classes, inertials, limited joints, contact excludes)
      scene.xml             floor + light, includes model.xml
      meshes/*.obj|.mtl|.png
      expected_limits.json  joint types, limits, axes (read by `structuregs check --expect`)
      asset.json            links, masses, hull counts, renamed names (deterministic)

The folder appears only when everything is written and MuJoCo has compiled both models (unless
``verify=False``); on any error nothing is left behind.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from exporters.asset import ArticulatedAsset
from exporters.inertia import fmt
from exporters.meshfiles import write_mesh_files
from exporters.mjcf import TOUCH_MARGIN, mjcf_text, parent_child_pairs, scene_text, touching_pairs
from exporters.poses import lowest_point
from exporters.urdf import urdf_text
from structuregs.errors import ExportError
from structuregs.io_utils import atomic_output_dir, write_json

LIMIT_TOLERANCE = 1e-4
AXIS_TOLERANCE_DEG = 0.1


@dataclass
class WriteResult:
    out_dir: Path
    urdf: Path
    mjcf: Path
    scene: Path
    excluded_pairs: list[tuple[str, str]] = field(default_factory=list)
    touching_pairs: list[tuple[str, str]] = field(default_factory=list)
    renamed: dict[str, dict[str, str]] = field(default_factory=dict)


def expected_limits(asset: ArticulatedAsset) -> dict[str, Any]:
    """The ``expected_limits.json`` document (version 1, agreed with sim_checks)."""
    joints = {}
    for j in asset.joints:
        if j.type in ("revolute", "prismatic"):
            assert j.limits is not None  # ArticulatedAsset validates: these joints have limits
            joints[j.name] = {
                "type": j.type,
                "lower": float(fmt(j.limits.lower)),
                "upper": float(fmt(j.limits.upper)),
                "axis": [float(fmt(x)) for x in j.axis],
            }
    return {
        "version": 1,
        "joints": joints,
        "tolerance": {"limit": LIMIT_TOLERANCE, "axis_deg": AXIS_TOLERANCE_DEG},
    }


def _asset_info(asset: ArticulatedAsset) -> dict[str, Any]:
    links = {}
    for link in asset.links:
        links[link.name] = {
            "mass": float(fmt(link.mass)),
            "com": [float(fmt(x)) for x in link.com],
            "visual_meshes": len(link.visuals),
            "collision_hulls": len(link.collisions),
        }
    info = {
        "name": asset.name,
        "root": asset.root,
        "links": links,
        "joints": {
            j.name: {"type": j.type, "parent": j.parent, "child": j.child} for j in asset.joints
        },
        "renamed": asset.renamed,
    }
    extra = asset.metadata.get("info")
    if extra:
        info["info"] = extra
    return info


def _floor_z(asset: ArticulatedAsset) -> float:
    """The floor of scene.xml: under the lowest point over the joints' whole range, not only
    under the rest pose (an opened oven door reaches below its cabinet's bottom)."""
    return lowest_point(asset)


def _verify(path: Path, what: str) -> None:
    """Compile and step ``path``; any compile error, mju_warning or data.warning is an error."""
    import mujoco

    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        try:
            model = mujoco.MjModel.from_xml_path(str(path))
        except Exception as e:
            raise ExportError(f"MuJoCo cannot compile the written {what} {path.name}: {e}") from e
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        for _ in range(10):
            mujoco.mj_step(model, data)
    finally:
        mujoco.set_mju_user_warning(previous)
    bad = {
        w.name: int(data.warning[int(w)].number)
        for w in mujoco.mjtWarning.__members__.values()
        if int(w) < len(data.warning) and data.warning[int(w)].number
    }
    if bad or messages:
        raise ExportError(
            f"MuJoCo warnings on the written {what} {path.name}: {bad} {messages[:3]}"
        )


def write_asset(
    asset: ArticulatedAsset,
    out_dir: str | Path,
    overwrite: bool = False,
    exclude_touching: bool = True,
    touch_margin: float = TOUCH_MARGIN,
    verify: bool = True,
    extra_files: dict[str, Any] | None = None,
) -> WriteResult:
    """Write ``asset`` to ``out_dir`` (see module doc); returns paths and the excluded pairs.

    ``extra_files`` maps a file name to a JSON-able object written beside the models (e.g. the
    resolved export config). Output is byte-identical for the same asset and arguments.
    """
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir, overwrite=overwrite, kind="asset") as tmp:
        files = write_mesh_files(asset, tmp)
        materials = bool(asset.metadata.get("urdf_materials", False))
        (tmp / "model.urdf").write_text(urdf_text(asset, files, materials))
        # a body without collision geometry has no contact to exclude (Newton warns about it)
        solid = {lk.name for lk in asset.links if lk.collisions}
        excludes = [(a, b) for a, b in parent_child_pairs(asset) if a in solid and b in solid]
        mjcf_path = tmp / "model.xml"
        mjcf_path.write_text(mjcf_text(asset, files, excludes))
        touching: list[tuple[str, str]] = []
        if exclude_touching:
            try:
                touching = touching_pairs(mjcf_path, touch_margin)
            except Exception as e:
                raise ExportError(f"MuJoCo cannot compile the written model.xml: {e}") from e
            known = {tuple(sorted(p)) for p in excludes}
            new = [p for p in touching if p not in known]
            if new:
                excludes = excludes + new
                mjcf_path.write_text(mjcf_text(asset, files, excludes))
        (tmp / "scene.xml").write_text(scene_text(asset, _floor_z(asset)))
        write_json(tmp / "expected_limits.json", expected_limits(asset))
        write_json(tmp / "asset.json", _asset_info(asset))
        for name, obj in (extra_files or {}).items():
            write_json(tmp / name, obj)
        if verify:
            _verify(tmp / "model.xml", "MJCF")
            _verify(tmp / "scene.xml", "MJCF scene")
            _verify(tmp / "model.urdf", "URDF")
    final = out_dir.resolve()
    return WriteResult(
        out_dir=final,
        urdf=final / "model.urdf",
        mjcf=final / "model.xml",
        scene=final / "scene.xml",
        excluded_pairs=sorted({(a, b) if a <= b else (b, a) for a, b in excludes}),
        touching_pairs=touching,
        renamed=asset.renamed,
    )
