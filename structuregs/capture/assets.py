"""Articulated assets (URDF, MJCF, ``builtin:NAME``) as MuJoCo models for rendering.

A URDF (PartNet-Mobility style: many visual OBJ files per link, multi-material OBJs with MTL
files and JPG/PNG textures) is converted once into an MJCF folder in the cache
(structuregs.capture.urdf_to_mjcf, reading it with structuregs.capture.urdf_reader and its
meshes with structuregs.capture.obj_files). The asset's own world frame is kept: no rotation is
added (PartNet URDFs are z-up through their fixed ``base`` joint).

Everything the renderer needs (movable joints, which body belongs to which rigid part, which
geoms are the object) is then read from the *compiled* MuJoCo model, so URDF and MJCF inputs
take the same path afterwards.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from structuregs.asset_folder import RENDER_MODEL_NAMES, find_model_file
from structuregs.capture.scene_names import SCENE_PREFIX
from structuregs.capture.types import JointType
from structuregs.capture.urdf_to_mjcf import DOUBLE_SIDED_SUFFIX, urdf_to_mjcf
from structuregs.errors import AssetError
from structuregs.io_utils import cache_dir

if TYPE_CHECKING:
    import mujoco

DEFAULT_HINGE_RANGE = (0.0, np.pi / 2)  # used for hinges without limits (continuous)
DEFAULT_SLIDE_RANGE = (0.0, 0.1)  # meters, slides without limits


def resolve_asset(spec: str | Path) -> Path:
    """``builtin:NAME`` -> the materialized built-in URDF; a folder -> its single URDF/MJCF;
    a file -> itself. Raises AssetError with the valid choices when nothing matches."""
    s = str(spec)
    if s.startswith("builtin:"):
        from structuregs.capture.builtins import materialize

        return materialize(s.split(":", 1)[1])
    p = Path(s).expanduser()
    if p.is_dir():
        return find_model_file(p, RENDER_MODEL_NAMES)
    if not p.is_file():
        raise AssetError(f"asset {p} not found (give a .urdf/.xml path, a folder, or builtin:NAME)")
    if p.suffix.lower() not in (".urdf", ".xml", ".mjcf"):
        raise AssetError(
            f"asset {p}: unknown file type {p.suffix!r}; expected .urdf or .xml (MJCF)"
        )
    return p


# ----------------------------------------------------------------------------------------------
# Loaded asset: compiled MuJoCo model + articulation bookkeeping


@dataclass
class MovableJoint:
    """A hinge/slide joint of the compiled model. lower/upper in the asset's own joint units."""

    name: str
    type: JointType
    joint_id: int
    qpos_adr: int
    body_id: int
    body_name: str
    lower: float
    upper: float
    limited: bool


@dataclass
class LoadedAsset:
    source: Path  # the URDF/MJCF given
    mjcf: Path  # the MJCF that was compiled (the converted one for URDF)
    model: mujoco.MjModel  # with the capture camera and lights added
    joints: list[MovableJoint]
    part_names: list[str]  # part 0 = "base", then one per movable joint
    body_part: np.ndarray  # [nbody] part index of each body (world -> 0)
    object_geom: np.ndarray  # [ngeom] bool: geoms that belong to the object (drawn, not planes)
    camera_id: int

    def joint(self, name: str) -> MovableJoint:
        for j in self.joints:
            if j.name == name:
                return j
        raise AssetError(
            f"{self.source}: unknown joint {name!r}; movable joints: {[j.name for j in self.joints]}"
        )

    def geom_part(self) -> np.ndarray:  # [ngeom] part index (-1 = not object)
        part = self.body_part[np.asarray(self.model.geom_bodyid)]
        return np.where(self.object_geom, part, -1)


CAPTURE_CAMERA = "structuregs_capture"
NEAR_RADII = 0.05  # a room scene's near clipping plane, in object radii from the camera


def _add_render_extras(spec, width: int, height: int) -> None:
    """Capture camera + world-fixed lights without shadows (shading then depends on the surface,
    not on the viewpoint, and base pixels do not change when a door moves)."""
    import mujoco

    spec.visual.global_.offwidth = max(int(spec.visual.global_.offwidth), int(width))
    spec.visual.global_.offheight = max(int(spec.visual.global_.offheight), int(height))
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.0, 0.0, 0.0]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    spec.visual.quality.shadowsize = 0
    spec.worldbody.add_camera(name=CAPTURE_CAMERA, pos=[0, 0, 1], quat=[1, 0, 0, 0])
    for d, s in (((-0.3, -0.5, -1.0), 0.55), ((0.6, 0.4, -0.4), 0.30), ((-0.5, 0.7, -0.2), 0.20)):
        dv = np.array(d) / np.linalg.norm(d)
        spec.worldbody.add_light(
            type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
            dir=dv.tolist(),
            pos=(-3 * dv).tolist(),
            diffuse=[s, s, s],
            specular=[0.0, 0.0, 0.0],
            ambient=[0.0, 0.0, 0.0],
            castshadow=False,
        )


def _move_object(spec, offset: np.ndarray) -> None:
    """Translate everything the asset put into the world body (bodies, geoms, sites, frames)."""
    wb = spec.worldbody
    for el in list(wb.bodies) + list(wb.geoms) + list(wb.sites) + list(getattr(wb, "frames", [])):
        el.pos = (np.asarray(el.pos, float) + offset).tolist()


def load_asset(
    spec: str | Path, width: int = 800, height: int = 800, room=None, room_seed: int = 0
) -> LoadedAsset:
    """Resolve, convert (URDF) and compile an asset for rendering at up to width x height.

    room: a ``structuregs.capture.room.RoomLayout``: the object is moved by its offset and
    stands in a textured room (the room's geoms never count as the object).
    """
    import mujoco

    src = resolve_asset(spec)
    if src.suffix.lower() == ".urdf":
        mjcf = urdf_to_mjcf(src)
    else:
        mjcf = src
    try:
        mspec = mujoco.MjSpec.from_file(str(mjcf))
        if room is not None:
            from structuregs.capture.room import add_room

            _move_object(mspec, room.object_offset)
            add_room(mspec, room, cache_dir() / "room", room_seed)
        _add_render_extras(mspec, width, height)
        model = mspec.compile()
    except Exception as e:  # mujoco raises ValueError with the compiler message
        raise AssetError(f"MuJoCo cannot compile {mjcf} (from {src}): {e}") from e
    if room is not None:
        # MuJoCo's near plane is a share of the model's extent, which the room (and the hand
        # waiting 50 m under the floor) makes metres long: it would clip a small object
        # photographed from 30 cm; the cameras stay over 1.2 object radii from its surface
        model.vis.map.znear = NEAR_RADII * room.object_radius / max(model.stat.extent, 1e-9)

    nbody = model.nbody
    joints: list[MovableJoint] = []
    body_joint: dict[int, int] = {}
    for jid in range(model.njnt):
        jt = int(model.jnt_type[jid])
        if jt not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
            continue
        kind: JointType = "revolute" if jt == mujoco.mjtJoint.mjJNT_HINGE else "prismatic"
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, jid) or f"joint{jid}"
        bid = int(model.jnt_bodyid[jid])
        bname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, bid) or f"body{bid}"
        limited = bool(model.jnt_limited[jid])
        if limited:
            lo, hi = (float(v) for v in model.jnt_range[jid])
        else:
            lo, hi = DEFAULT_HINGE_RANGE if kind == "revolute" else DEFAULT_SLIDE_RANGE
        joints.append(
            MovableJoint(name, kind, jid, int(model.jnt_qposadr[jid]), bid, bname, lo, hi, limited)
        )
        body_joint.setdefault(bid, len(joints))  # part index = 1 + joint index
    if not joints:
        raise AssetError(
            f"asset {src} has no movable joint (hinge/revolute or slide/prismatic with a range); "
            "nothing would differ between the two states"
        )
    body_part = np.zeros(nbody, dtype=np.int64)
    for b in range(1, nbody):
        cur = b
        while cur != 0 and cur not in body_joint:
            cur = int(model.body_parentid[cur])
        body_part[b] = body_joint.get(cur, 0)
    object_geom = np.ones(model.ngeom, dtype=bool)
    for g in range(model.ngeom):
        if (
            int(model.geom_type[g]) == mujoco.mjtGeom.mjGEOM_PLANE
            or model.geom_group[g] > 2
            or model.geom_rgba[g, 3] == 0
            or (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "").startswith(
                SCENE_PREFIX
            )
        ):
            object_geom[g] = False
    part_names = ["base"] + [j.body_name for j in joints]
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, CAPTURE_CAMERA)
    return LoadedAsset(src, mjcf, model, joints, part_names, body_part, object_geom, cam)


def part_meshes(asset: LoadedAsset, data) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """World-frame triangle meshes of each part at the pose in ``data`` (after mj_kinematics).

    -> {part index: (vertices [V, 3], faces [F, 3])}. Meshes come from the compiled model;
    primitive geoms are tessellated with trimesh.
    """
    import mujoco
    import trimesh

    m = asset.model
    acc: dict[int, tuple[list, list, int]] = {}
    gp = asset.geom_part()
    for g in range(m.ngeom):
        p = int(gp[g])
        if p < 0:
            continue
        gt = int(m.geom_type[g])
        size = m.geom_size[g]
        if gt == mujoco.mjtGeom.mjGEOM_MESH:
            mid = int(m.geom_dataid[g])
            va, vn = int(m.mesh_vertadr[mid]), int(m.mesh_vertnum[mid])
            fa, fn = int(m.mesh_faceadr[mid]), int(m.mesh_facenum[mid])
            if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_MESH, mid) or "").endswith(
                DOUBLE_SIDED_SUFFIX
            ):
                vn, fn = vn // 2, fn // 2  # drop the reversed copy (see _MeshConverter.convert)
            v = np.asarray(m.mesh_vert[va : va + vn], dtype=np.float64)
            f = np.asarray(m.mesh_face[fa : fa + fn], dtype=np.int64)
        elif gt == mujoco.mjtGeom.mjGEOM_BOX:
            t = trimesh.creation.box(extents=2 * size)
            v, f = t.vertices, t.faces
        elif gt == mujoco.mjtGeom.mjGEOM_SPHERE:
            t = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
            v, f = t.vertices, t.faces
        elif gt == mujoco.mjtGeom.mjGEOM_CYLINDER:
            t = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=32)
            v, f = t.vertices, t.faces
        elif gt == mujoco.mjtGeom.mjGEOM_CAPSULE:
            t = trimesh.creation.capsule(radius=size[0], height=2 * size[1])
            v, f = t.vertices, t.faces
        elif gt == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
            t = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
            v, f = t.vertices * size, t.faces
        else:
            continue
        R = np.asarray(data.geom_xmat[g]).reshape(3, 3)
        vw = np.asarray(v) @ R.T + np.asarray(data.geom_xpos[g])
        verts, faces, n = acc.get(p, ([], [], 0))
        verts.append(vw)
        faces.append(np.asarray(f) + n)
        acc[p] = (verts, faces, n + len(vw))
    return {p: (np.vstack(v), np.vstack(f)) for p, (v, f, _) in acc.items()}


def clear_cache() -> None:
    """Remove converted URDFs and materialized built-ins (they are rebuilt on demand)."""
    shutil.rmtree(cache_dir(), ignore_errors=True)
