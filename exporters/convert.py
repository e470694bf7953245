"""Convert mode: a third-party URDF or MJCF -> ``ArticulatedAsset`` with CoACD collisions and
inertia computed from the hulls, then the usual writers.

Kept from the input: the kinematic tree (link and joint names, types, origins, axes, limits),
visual meshes (with PartNet textures: their MTL files point at ``../images``, so they are loaded
with ``FilePathResolver(allow_anywhere=True)``), damping/friction/armature where given.
Replaced: collision geometry (CoACD on each link's visual geometry, or on its collision
geometry when it has no visuals) and mass properties (density or a target mass per link).

URDF frames are kept as they are. MJCF bodies become links; when a joint sits away from its
body's origin (``<joint pos>``), the link frame is put on the joint, so that the joint frame is
the child link frame as in URDF. MJCF visuals keep their material colors, not textures.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import numpy as np
import trimesh

from exporters.asset import (
    DEFAULT_SCALE_BOUNDS,
    ArticulatedAsset,
    Joint,
    JointDynamics,
    JointLimits,
    Link,
    drop_empty_root,
)
from exporters.clearance import collision_hulls
from exporters.collision import CollisionConfig, CollisionReport
from exporters.dynamics import HoldConfig, apply_hold_dynamics
from exporters.inertia import mass_properties
from structuregs.errors import AssetError, ExportError, MissingDependencyError
from structuregs.geometry import pose, quat_to_matrix
from structuregs.safety import locks_output


@dataclass(frozen=True)
class ConvertConfig:
    density: float = 500.0
    """kg/m^3 for every link without a target mass"""
    masses: tuple[tuple[str, float], ...] = ()
    """target mass per link: ((link name, kg), ...)"""
    collision: CollisionConfig = field(default_factory=CollisionConfig)
    effort: float = 100.0
    """joint effort when the input has none (N or N m)"""
    velocity: float = 1.0
    """joint velocity limit when the input has none (rad/s or m/s)"""
    damping: float = 0.1
    """joint damping when the input has none"""
    armature: float = 0.01
    """joint armature when the input has none"""
    urdf_materials: bool = False
    """also give the URDF's visuals <material> colors (the MTL files always have them)"""
    drop_empty_root: bool = True
    """weld away a root link with no geometry fixed to one child (exporters.asset.drop_empty_root)"""
    hold: HoldConfig = field(default_factory=HoldConfig)
    """friction and damping raised so each part holds still under gravity (exporters.dynamics)"""
    scale_bounds: tuple[float, float] = DEFAULT_SCALE_BOUNDS
    max_collision_faces: int = 10_000
    """a link's mesh with more faces is simplified (quadric decimation) before CoACD and the
    mass computation; CoACD's time grows steeply with the face count (a sphere: 3 s at 5,000
    faces, 41 s at 20,000, about 400 s at 50,000). The visual mesh is kept. 0 = never"""


@dataclass
class SourceLink:
    name: str
    visuals: list[trimesh.Trimesh] = field(default_factory=list)  # link frame
    collisions: list[trimesh.Trimesh] = field(default_factory=list)  # input collision geometry


@dataclass
class SourceModel:
    name: str
    links: list[SourceLink]
    joints: list[Joint]
    source: str
    armature: dict[str, float] = field(default_factory=dict)


# ---- URDF ------------------------------------------------------------------------------------
def _resolve(filename: str, base_dir: Path) -> Path:
    name = filename
    if name.startswith("file://"):
        name = name[len("file://") :]
    if name.startswith("package://"):
        rest = name[len("package://") :]
        # package://pkg/path: try path under the URDF folder, then pkg/path from its parent.
        parts = rest.split("/", 1)
        cands = [base_dir / parts[-1], base_dir.parent / rest, base_dir / rest]
        for c in cands:
            if c.is_file():
                return c
        return cands[0]
    p = Path(name)
    return p if p.is_absolute() else base_dir / p


def load_mesh_file(path: Path, where: str) -> list[trimesh.Trimesh]:
    """All geometries of a mesh file with their scene transforms applied, textures kept."""
    if not path.is_file():
        raise AssetError(f"{where}: mesh file not found: {path}")
    try:
        resolver = trimesh.resolvers.FilePathResolver(str(path), allow_anywhere=True)
        # force="scene" always gives a Scene
        scene = cast(
            trimesh.Scene,
            trimesh.load(str(path), force="scene", resolver=resolver, process=False),
        )
    except Exception as e:
        raise AssetError(f"{where}: cannot read mesh {path}: {e}") from e
    out = []
    for node in sorted(scene.graph.nodes_geometry):
        T, gname = scene.graph[node]
        geom = scene.geometry[gname]
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        mesh = geom.copy()
        mesh.apply_transform(T)
        out.append(mesh)
    return out


def _primitive(geometry, where: str) -> trimesh.Trimesh | None:
    if geometry.box is not None:
        return trimesh.creation.box(extents=np.asarray(geometry.box.size, float))
    if geometry.cylinder is not None:
        return trimesh.creation.cylinder(
            radius=geometry.cylinder.radius, height=geometry.cylinder.length, sections=32
        )
    if geometry.sphere is not None:
        return trimesh.creation.icosphere(subdivisions=2, radius=geometry.sphere.radius)
    return None


def _geometry_meshes(
    geometry, origin, material_rgba, base_dir: Path, where: str
) -> list[trimesh.Trimesh]:
    if geometry.mesh is not None:
        meshes = load_mesh_file(_resolve(geometry.mesh.filename, base_dir), where)
        scale = geometry.mesh.scale
        if scale is not None:
            s = np.broadcast_to(np.asarray(scale, float), (3,))
            for m in meshes:
                m.apply_transform(np.diag([*s, 1.0]))
    else:
        prim = _primitive(geometry, where)
        meshes = [prim] if prim is not None else []
    T = np.eye(4) if origin is None else np.asarray(origin, float)
    for m in meshes:
        m.apply_transform(T)
        if material_rgba is not None and not isinstance(m.visual, trimesh.visual.TextureVisuals):
            m.visual = trimesh.visual.ColorVisuals(
                m,
                vertex_colors=np.tile(
                    (np.asarray(material_rgba) * 255).astype(np.uint8), (len(m.vertices), 1)
                ),
            )
    return meshes


def read_urdf(path: str | Path) -> SourceModel:
    import yourdfpy

    path = Path(path)
    try:
        urdf = yourdfpy.URDF.load(
            str(path), build_scene_graph=False, load_meshes=False, load_collision_meshes=False
        )
    except Exception as e:
        raise AssetError(f"cannot read URDF {path}: {e}") from e
    robot = urdf.robot
    colors = {m.name: m.color.rgba for m in robot.materials if m.color is not None}
    links = []
    for link in robot.links:
        sl = SourceLink(link.name)
        for i, vis in enumerate(link.visuals):
            rgba = None
            if vis.material is not None:
                rgba = (
                    vis.material.color.rgba
                    if vis.material.color is not None
                    else colors.get(vis.material.name)
                )
            sl.visuals += _geometry_meshes(
                vis.geometry,
                vis.origin,
                rgba,
                path.parent,
                f"URDF {path.name} link {link.name!r} visual {i}",
            )
        for i, col in enumerate(link.collisions):
            sl.collisions += _geometry_meshes(
                col.geometry,
                col.origin,
                None,
                path.parent,
                f"URDF {path.name} link {link.name!r} collision {i}",
            )
        links.append(sl)
    joints = []
    for j in robot.joints:
        if j.type not in ("revolute", "prismatic", "fixed", "continuous"):
            raise AssetError(
                f"URDF {path.name} joint {j.name!r}: type {j.type!r} is not supported "
                "(revolute, prismatic, continuous, fixed)"
            )
        lim = None
        if j.limit is not None and j.type != "fixed":
            lower = j.limit.lower if j.limit.lower is not None else 0.0
            upper = j.limit.upper if j.limit.upper is not None else 0.0
            lim = JointLimits(
                float(lower), float(upper), j.limit.effort or 0.0, j.limit.velocity or 0.0
            )
        dyn = JointDynamics()
        if j.dynamics is not None:
            dyn = JointDynamics(float(j.dynamics.damping or 0.0), float(j.dynamics.friction or 0.0))
            dyn.armature = -1.0  # marks "given": armature is filled from defaults below
        joints.append(
            Joint(
                name=j.name,
                type=j.type,
                parent=j.parent,
                child=j.child,
                origin=np.eye(4) if j.origin is None else np.asarray(j.origin, float),
                axis=np.array([1.0, 0.0, 0.0]) if j.axis is None else np.asarray(j.axis, float),
                limits=lim,
                dynamics=dyn if j.dynamics is not None else None,  # type: ignore[arg-type]
            )
        )
    return SourceModel(robot.name or path.stem, links, joints, str(path))


# ---- MJCF ------------------------------------------------------------------------------------
def _mj_geom_mesh(model, g: int) -> trimesh.Trimesh | None:
    import mujoco

    t = model.geom_type[g]
    size = model.geom_size[g]
    if t == mujoco.mjtGeom.mjGEOM_MESH:
        mid = model.geom_dataid[g]
        va, vn = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
        fa, fn = model.mesh_faceadr[mid], model.mesh_facenum[mid]
        mesh = trimesh.Trimesh(
            model.mesh_vert[va : va + vn].astype(float),
            model.mesh_face[fa : fa + fn].astype(np.int64),
            process=False,
        )
    elif t == mujoco.mjtGeom.mjGEOM_BOX:
        mesh = trimesh.creation.box(extents=2 * size)
    elif t == mujoco.mjtGeom.mjGEOM_SPHERE:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    elif t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        mesh = trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[16, 16])
    elif t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        mesh = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=32)
    elif t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        mesh.apply_transform(np.diag([*size, 1.0]))
    else:  # planes, height fields: not part of an object
        return None
    mesh.apply_transform(pose(quat_to_matrix(model.geom_quat[g]), model.geom_pos[g]))
    mat = model.geom_matid[g]
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
    mesh.visual = trimesh.visual.ColorVisuals(
        mesh,
        vertex_colors=np.tile(
            (np.clip(rgba, 0, 1) * 255).astype(np.uint8), (len(mesh.vertices), 1)
        ),
    )
    return mesh


def read_mjcf(path: str | Path) -> SourceModel:
    import mujoco

    path = Path(path)
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except Exception as e:
        raise AssetError(f"MuJoCo cannot compile {path}: {e}") from e

    def bname(b: int) -> str:
        return model.body(b).name or f"body_{b}"

    link_in_body: dict[int, np.ndarray] = {0: np.eye(4)}
    joints: list[Joint] = []
    links: list[SourceLink] = []
    armature: dict[str, float] = {}
    top = [b for b in range(1, model.nbody) if model.body_parentid[b] == 0]
    needs_base = len(top) != 1 or any(
        model.body_jntnum[b] and model.jnt_type[model.body_jntadr[b]] != mujoco.mjtJoint.mjJNT_FREE
        for b in top
    )
    base_name = "world_base"
    if needs_base:
        links.append(SourceLink(base_name))
    for b in range(1, model.nbody):
        name = bname(b)
        nj = model.body_jntnum[b]
        if nj > 1:
            raise AssetError(
                f"MJCF {path.name} body {name!r} has {nj} joints; one per body is supported"
            )
        jid = model.body_jntadr[b] if nj == 1 else -1
        jtype = model.jnt_type[jid] if jid >= 0 else None
        if jtype == mujoco.mjtJoint.mjJNT_BALL:
            raise AssetError(f"MJCF {path.name} body {name!r}: ball joints are not supported")
        free = jtype == mujoco.mjtJoint.mjJNT_FREE
        if free and model.body_parentid[b] != 0:
            raise AssetError(f"MJCF {path.name} body {name!r}: a free joint below the top level")
        L = pose(None, model.jnt_pos[jid]) if jid >= 0 and not free else np.eye(4)
        link_in_body[b] = L
        sl = SourceLink(name)
        for g in range(model.ngeom):
            if model.geom_bodyid[g] != b:
                continue
            mesh = _mj_geom_mesh(model, g)
            if mesh is None:
                continue
            mesh.apply_transform(np.linalg.inv(L))
            if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0:
                sl.visuals.append(mesh)
            else:
                sl.collisions.append(mesh)
        links.append(sl)
        parent = model.body_parentid[b]
        if parent == 0 and not needs_base:
            continue
        body_pose = pose(quat_to_matrix(model.body_quat[b]), model.body_pos[b])
        origin = np.linalg.inv(link_in_body[parent]) @ body_pose @ L
        pname = base_name if parent == 0 else bname(parent)
        if jid < 0 or free:
            joints.append(Joint(f"{name}_fixed", "fixed", pname, name, origin))
            continue
        jname = model.joint(jid).name or f"joint_{jid}"
        ref = float(model.qpos0[model.jnt_qposadr[jid]])
        limited = bool(model.jnt_limited[jid])
        kind = "revolute" if jtype == mujoco.mjtJoint.mjJNT_HINGE else "prismatic"
        if kind == "revolute" and not limited:
            kind = "continuous"
        lim = None
        if limited:
            lo, hi = model.jnt_range[jid] - ref
            lim = JointLimits(float(lo), float(hi), 0.0, 0.0)
        elif kind == "prismatic":
            raise AssetError(f"MJCF {path.name} joint {jname!r}: an unlimited slide needs a range")
        dof = model.jnt_dofadr[jid]
        dyn = JointDynamics(
            float(model.dof_damping[dof]),
            float(model.dof_frictionloss[dof]),
            float(model.dof_armature[dof]),
        )
        armature[jname] = dyn.armature
        joints.append(
            Joint(
                jname, kind, pname, name, origin, np.asarray(model.jnt_axis[jid], float), lim, dyn
            )
        )
    model_name = bytes(model.names).split(b"\x00", 1)[0].decode() or path.stem
    return SourceModel(model_name, links, joints, str(path), armature)


# ---- source -> asset -------------------------------------------------------------------------
def read_source(path: str | Path) -> SourceModel:
    path = Path(path)
    if not path.is_file():
        raise AssetError(f"input asset not found: {path}")
    suffix = path.suffix.lower()
    if suffix == ".urdf":
        return read_urdf(path)
    if suffix in (".xml", ".mjcf"):
        return read_mjcf(path)
    raise AssetError(f"unsupported input {path.name}: expected .urdf, .xml or .mjcf")


def _plain(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh | None:
    """One untextured mesh of a link's geometry, with coincident vertices welded.

    Files keep a vertex per face corner (STL) or per UV/normal seam (textured OBJ, DAE), so a
    closed cube comes in as separate faces; CoACD would then take it for non-manifold and
    voxel-remesh it, which grew a 1 m cube by 4.7 % and made its hull lopsided. Welding by
    position alone (textures do not matter for collisions) keeps closed meshes closed.
    """
    meshes = [m for m in meshes if len(m.faces)]
    if not meshes:
        return None
    v, f, n = [], [], 0
    for m in meshes:
        v.append(np.asarray(m.vertices, float))
        f.append(np.asarray(m.faces, np.int64) + n)
        n += len(m.vertices)
    mesh = trimesh.Trimesh(np.concatenate(v), np.concatenate(f), process=False)
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    return mesh


def _simplified(mesh: trimesh.Trimesh, name: str, max_faces: int) -> trimesh.Trimesh:
    """``mesh`` itself, or quadric-decimated to ``max_faces`` when it has more (ConvertConfig)."""
    if max_faces <= 0 or len(mesh.faces) <= max_faces:
        return mesh
    try:  # trimesh's quadric decimation runs fast-simplification (C++): seconds for 1M faces
        return mesh.simplify_quadric_decimation(face_count=int(max_faces))
    except ImportError as e:
        raise MissingDependencyError(
            f"link {name!r}: its mesh has {len(mesh.faces):,} faces, above the {max_faces:,} that "
            f"CoACD decomposes in reasonable time, and simplifying it needs fast-simplification "
            f"({e}); pip install fast-simplification, or simplify the mesh yourself"
        ) from e


def asset_from_source(src: SourceModel, cfg: ConvertConfig = ConvertConfig()) -> ArticulatedAsset:
    masses = dict(cfg.masses)
    unknown = sorted(set(masses) - {sl.name for sl in src.links})
    if unknown:
        raise ExportError(
            f"--mass names unknown links {unknown}; links: {[sl.name for sl in src.links]}"
        )
    shapes, simplified = {}, {}
    for sl in src.links:
        shape = _plain(sl.visuals) or _plain(sl.collisions)
        if shape is not None:
            shapes[sl.name] = _simplified(shape, sl.name, cfg.max_collision_faces)
            if len(shapes[sl.name].faces) < len(shape.faces):
                simplified[sl.name] = (len(shape.faces), len(shapes[sl.name].faces))
    hulls, report, clearance_report = collision_hulls(shapes, src.joints, cfg.collision)
    links = []
    for sl in src.links:
        visuals = [m for m in (sl.visuals or sl.collisions) if len(m.faces)]
        if sl.name in hulls:
            mp = mass_properties(
                hulls[sl.name], sl.name, density=cfg.density, mass=masses.get(sl.name)
            )
            links.append(Link(sl.name, visuals, hulls[sl.name], mp.mass, mp.com, mp.inertia))
        else:
            links.append(Link(sl.name, visuals))
    joints = []
    for j in src.joints:
        lim = j.limits
        if lim is not None:
            lim = JointLimits(
                lim.lower, lim.upper, lim.effort or cfg.effort, lim.velocity or cfg.velocity
            )
        elif j.type == "continuous":
            lim = JointLimits(0.0, 0.0, cfg.effort, cfg.velocity)
        dyn = j.dynamics
        if dyn is None:
            dyn = JointDynamics(cfg.damping, 0.0, cfg.armature)
        elif dyn.armature < 0:
            dyn = JointDynamics(dyn.damping, dyn.friction, cfg.armature)
        joints.append(Joint(j.name, j.type, j.parent, j.child, j.origin, j.axis, lim, dyn))
    asset = ArticulatedAsset(
        name=src.name,
        links=links,
        joints=joints,
        scale_bounds=cfg.scale_bounds,
        metadata={
            "collision": report,
            "clearance": clearance_report,
            "simplified": simplified,
            "info": {"source": Path(src.source).name},
        },
    )
    if cfg.drop_empty_root:
        asset = drop_empty_root(asset)
    asset.metadata["hold"] = apply_hold_dynamics(asset, cfg.hold)
    asset.metadata["urdf_materials"] = cfg.urdf_materials
    return asset


# one writer at a time, from the start: a second command into the folder stops before any work
@locks_output("out_dir")
def convert(
    in_path: str | Path,
    out_dir: str | Path,
    cfg: ConvertConfig = ConvertConfig(),
    overwrite: bool = False,
):
    """Read ``in_path`` (URDF or MJCF), rebuild collisions and inertia, write ``out_dir``.

    Returns ``(asset, WriteResult, CollisionReport)``.
    """
    from exporters.writer import write_asset
    from structuregs.io_utils import check_replaceable, check_separate
    from structuregs.safety import check_model_numbers

    out = Path(out_dir)
    # before minutes of CoACD: the folder must be replaceable and must not hold the input
    check_separate(out, [in_path], what="output folder", error=ExportError)
    check_replaceable(out, overwrite, error=ExportError, kind="asset")
    src = read_source(in_path)
    check_model_numbers(src.joints, src.links, Path(in_path).name, AssetError)  # before CoACD
    asset = asset_from_source(src, cfg)
    result = write_asset(asset, out, overwrite=overwrite)
    report: CollisionReport = asset.metadata["collision"]
    return asset, result, report
