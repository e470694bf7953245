"""The built-in objects' URDFs and the URDF -> MJCF conversions compared with recorded models.

``data/model_snapshots.json`` holds, for every built-in object, its URDF as yourdfpy reads it
(link masses, inertial frames and tensors, visual and collision geometry, joint origins, axes and
limits, and a digest of every OBJ/MTL file) and, for every built-in and every PartNet object in
``../shared/assets/partnet``, the compiled ``MjModel`` of its converted MJCF (bodies, joints,
geoms, materials, meshes). A change to either writer that changes a model fails here; a change
that is meant to change them bumps ``BUILTIN_VERSION`` / ``CONVERTER_VERSION`` and records the
snapshot again with ``python tests/capture/test_model_snapshots.py``.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from structuregs.capture.builtins import get_builtin, list_builtins, write_urdf
from structuregs.capture.urdf_to_mjcf import urdf_to_mjcf
from tests.conftest import PARTNET

SNAPSHOT = Path(__file__).parent / "data" / "model_snapshots.json"
DIGITS = 10  # recorded precision: far below any geometric change, above float noise
TOLERANCE = 1e-8

MJMODEL_FIELDS = (
    "body_parentid",
    "body_pos",
    "body_quat",
    "body_mass",
    "jnt_type",
    "jnt_bodyid",
    "jnt_axis",
    "jnt_pos",
    "jnt_range",
    "jnt_limited",
    "geom_type",
    "geom_bodyid",
    "geom_size",
    "geom_pos",
    "geom_quat",
    "geom_rgba",
    "geom_contype",
    "geom_conaffinity",
    "geom_group",
    "geom_matid",
    "geom_dataid",
    "mat_rgba",
    "mat_specular",
    "mat_shininess",
    "mat_texid",
    "mesh_vertnum",
    "mesh_facenum",
    "tex_width",
    "tex_height",
)


def _num(a) -> list | float:
    return np.round(np.asarray(a, dtype=np.float64), DIGITS).tolist()


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def summarize_urdf(urdf_path: Path) -> dict:
    """A built-in URDF as yourdfpy reads it, plus digests of the OBJ/MTL files it points to."""
    import yourdfpy

    robot = yourdfpy.URDF.load(str(urdf_path), load_meshes=False, build_scene_graph=False)
    model = robot.robot
    links = {}
    for link in model.links:
        links[link.name] = {
            "mass": _num(link.inertial.mass),
            "inertial_origin": _num(link.inertial.origin),
            "inertia": _num(link.inertial.inertia),
            "visuals": [[v.name, v.geometry.mesh.filename, _num(v.origin)] for v in link.visuals],
            "collisions": [
                [c.name, _num(c.origin), _num(c.geometry.box.size)] for c in link.collisions
            ],
        }
    joints = {}
    for j in model.joints:
        joints[j.name] = {
            "type": j.type,
            "parent": j.parent,
            "child": j.child,
            "origin": _num(j.origin),
            "axis": _num(j.axis),
            "limit": _num([j.limit.lower, j.limit.upper, j.limit.effort, j.limit.velocity]),
        }
    meshes = urdf_path.parent / "meshes"
    files = {p.name: _file_digest(p) for p in sorted(meshes.iterdir()) if p.suffix != ".png"}
    return {"name": model.name, "links": links, "joints": joints, "mesh_files": files}


def summarize_mjcf(model_xml: Path) -> dict:
    """The compiled MjModel of a converted MJCF: sizes, names and the fields that define it."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(model_xml))
    out = {
        "sizes": [m.nbody, m.njnt, m.ngeom, m.nmesh, m.nmat, m.ntex],
        "bodies": [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(m.nbody)],
        "joints": [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(m.njnt)],
        "meshes": [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_MESH, i) for i in range(m.nmesh)],
    }
    for name in MJMODEL_FIELDS:
        out[name] = _num(getattr(m, name))
    return out


def _partnet_urdfs() -> list[Path]:
    if not PARTNET.is_dir():
        return []
    return sorted(PARTNET.glob("*/mobility.urdf"))


def record(tmp: Path) -> dict:
    """Snapshots of every built-in (URDF and MJCF) and every PartNet object (MJCF)."""
    builtins, mjcf = {}, {}
    for name in list_builtins():
        urdf = write_urdf(get_builtin(name), tmp / "builtins" / name)
        builtins[name] = summarize_urdf(urdf)
        mjcf[f"builtin:{name}"] = summarize_mjcf(urdf_to_mjcf(urdf, tmp / "urdf"))
    for urdf in _partnet_urdfs():
        mjcf[f"partnet:{urdf.parent.name}"] = summarize_mjcf(urdf_to_mjcf(urdf, tmp / "urdf"))
    return {"builtin_urdf": builtins, "converted_mjcf": mjcf}


def _numeric(value) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (ValueError, TypeError):
        return False
    return True


def _assert_same(actual, expected, where: str) -> None:
    if isinstance(expected, dict):
        assert isinstance(actual, dict) and sorted(actual) == sorted(expected), where
        for k in expected:
            _assert_same(actual[k], expected[k], f"{where}.{k}")
    elif isinstance(expected, str) or expected is None:
        assert actual == expected, f"{where}: {actual!r} != {expected!r}"
    elif isinstance(expected, list) and not _numeric(expected):
        assert len(actual) == len(expected), where
        for i, (a, e) in enumerate(zip(actual, expected)):
            _assert_same(a, e, f"{where}[{i}]")
    else:
        a, e = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
        assert a.shape == e.shape, f"{where}: shape {a.shape} != {e.shape}"
        np.testing.assert_allclose(a, e, rtol=0, atol=TOLERANCE, err_msg=where)


@pytest.fixture(scope="module")
def snapshot() -> dict:
    return json.loads(SNAPSHOT.read_text())


@pytest.mark.parametrize(
    "name", ["cabinet4", "drawer", "kitchen_unit", "laptop", "lid_box", "two_door"]
)
def test_builtin_urdf_matches_snapshot(name, snapshot, tmp_path):
    urdf = write_urdf(get_builtin(name), tmp_path / name)
    _assert_same(summarize_urdf(urdf), snapshot["builtin_urdf"][name], name)
    # and the converted MJCF of the built-in compiles to the same MuJoCo model
    mjcf = summarize_mjcf(urdf_to_mjcf(urdf, tmp_path / "urdf"))
    _assert_same(mjcf, snapshot["converted_mjcf"][f"builtin:{name}"], f"builtin:{name} mjcf")


def test_partnet_conversions_match_snapshot(snapshot, tmp_path):
    urdfs = _partnet_urdfs()
    if not urdfs:
        pytest.skip(f"shared assets not found at {PARTNET}")
    for urdf in urdfs:
        key = f"partnet:{urdf.parent.name}"
        _assert_same(
            summarize_mjcf(urdf_to_mjcf(urdf, tmp_path)), snapshot["converted_mjcf"][key], key
        )


def test_snapshot_comparison_catches_a_moved_joint(snapshot, tmp_path):
    obj = get_builtin("drawer")
    obj.joints[0].upper += 1e-4
    summary = summarize_urdf(write_urdf(obj, tmp_path / "drawer"))
    with pytest.raises(AssertionError, match="drawer_slide.limit"):
        _assert_same(summary, snapshot["builtin_urdf"]["drawer"], "drawer")


if __name__ == "__main__":  # record the snapshot again (after a deliberate model change)
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        SNAPSHOT.parent.mkdir(exist_ok=True)
        SNAPSHOT.write_text(json.dumps(record(Path(tmp)), indent=1, sort_keys=True) + "\n")
    print(f"wrote {SNAPSHOT}", file=sys.stderr)
