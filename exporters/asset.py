"""``ArticulatedAsset``: the one typed hand-off between reconstruction/convert and the writers.

Frames and units (meters, kilograms, radians):

* Every link has its own frame. ``Link.visuals`` and ``Link.collisions`` are meshes expressed in
  that frame; ``Link.com`` is the center of mass in that frame and ``Link.inertia`` is the 3x3
  inertia tensor about the center of mass, with the link frame's axes.
* ``Joint.origin`` is the 4x4 pose of the child link frame in the parent link frame (URDF's
  ``<joint><origin>``); the joint frame *is* the child link frame, and ``Joint.axis`` is a unit
  vector in it. q = 0 is the pose given by ``origin`` (for reconstructions: state 0).

The asset is validated when it is constructed; every error is an
:class:`structuregs.errors.ExportError` naming the link or joint. Names that are not unique or
not ASCII-safe are not an error: they are slugified and the mapping is kept in
``ArticulatedAsset.renamed``.
"""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from structuregs.errors import ExportError
from structuregs.geometry import project_to_rotation

JOINT_TYPES = ("revolute", "prismatic", "fixed", "continuous")

# Geometry outside this range of extents (m) is almost certainly in the wrong unit (mm, or a
# normalized mesh blown up); the caller can widen it with ``scale_bounds``.
DEFAULT_SCALE_BOUNDS = (1e-3, 50.0)
# A hull thinner than this (m^3) cannot carry mass; MuJoCo rejects it as "mesh volume too small".
MIN_HULL_VOLUME = 1e-12
# Rotation part of a joint origin must be orthonormal to this tolerance (then re-orthonormalized).
ROTATION_TOL = 1e-5

_SAFE = re.compile(r"[^A-Za-z0-9_.-]+")


@dataclass
class JointLimits:
    """Position limits (rad or m, relative to q = 0), effort (N or N m) and velocity (rad/s, m/s)."""

    lower: float
    upper: float
    effort: float = 100.0
    velocity: float = 1.0


@dataclass
class JointDynamics:
    damping: float = 0.0  # N s/m or N m s/rad
    friction: float = 0.0  # dry friction (MJCF frictionloss)
    armature: float = 0.0  # reflected rotor inertia (MJCF only; URDF has no element for it)


@dataclass
class Joint:
    name: str
    type: str  # one of JOINT_TYPES
    parent: str
    child: str
    origin: np.ndarray = field(default_factory=lambda: np.eye(4))  # [4, 4] child in parent
    axis: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))  # [3] joint frame
    limits: JointLimits | None = None
    dynamics: JointDynamics = field(default_factory=JointDynamics)


@dataclass
class Link:
    name: str
    visuals: list[trimesh.Trimesh] = field(default_factory=list)  # link frame
    collisions: list[trimesh.Trimesh] = field(default_factory=list)  # convex hulls, link frame
    mass: float = 0.0  # kg; 0 only for a geometry-less link fixed to the root
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [3] link frame
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))  # [3, 3] about com


@dataclass
class ArticulatedAsset:
    """Links and joints of one object forming a single tree; validated on construction."""

    name: str
    links: list[Link]
    joints: list[Joint]
    # {"robot"|"links"|"joints": {original name: written name}} for every name that changed.
    renamed: dict[str, dict[str, str]] = field(default_factory=dict)
    # Free-form provenance (source file, collision report ...). Only JSON-safe, deterministic
    # entries under "info" are written to asset.json.
    metadata: dict[str, Any] = field(default_factory=dict)
    scale_bounds: tuple[float, float] = DEFAULT_SCALE_BOUNDS

    def __post_init__(self) -> None:
        _slugify_names(self)
        for link in self.links:
            _validate_link(link, self.scale_bounds)
        for joint in self.joints:
            _validate_joint(joint)
        _validate_tree(self)
        _validate_static_massless(self)

    # ---- navigation -------------------------------------------------------------------------
    def link(self, name: str) -> Link:
        for link in self.links:
            if link.name == name:
                return link
        raise ExportError(f"asset {self.name!r} has no link {name!r}; links: {self.link_names}")

    def joint(self, name: str) -> Joint:
        for joint in self.joints:
            if joint.name == name:
                return joint
        raise ExportError(f"asset {self.name!r} has no joint {name!r}; joints: {self.joint_names}")

    @property
    def link_names(self) -> list[str]:
        return [link.name for link in self.links]

    @property
    def joint_names(self) -> list[str]:
        return [joint.name for joint in self.joints]

    @property
    def root(self) -> str:
        children = {j.child for j in self.joints}
        return next(link.name for link in self.links if link.name not in children)

    def parent_joint(self, link_name: str) -> Joint | None:
        return next((j for j in self.joints if j.child == link_name), None)

    def child_joints(self, link_name: str) -> list[Joint]:
        return [j for j in self.joints if j.parent == link_name]

    def ordered_links(self) -> list[str]:
        """Depth-first from the root, children in joint order (the writers' element order)."""
        out: list[str] = []
        stack = [self.root]
        while stack:
            name = stack.pop()
            out.append(name)
            stack.extend(reversed([j.child for j in self.child_joints(name)]))
        return out

    def link_world_poses(self) -> dict[str, np.ndarray]:
        """Pose [4, 4] of every link frame in the root frame at q = 0."""
        poses = {self.root: np.eye(4)}
        for name in self.ordered_links():
            for j in self.child_joints(name):
                poses[j.child] = poses[name] @ j.origin
        return poses

    @property
    def movable_joints(self) -> list[Joint]:
        return [j for j in self.joints if j.type != "fixed"]


# ---- names ------------------------------------------------------------------------------------
def slugify(name: str, fallback: str = "part") -> str:
    """ASCII-safe name: accents stripped, anything outside [A-Za-z0-9_.-] becomes '_'."""
    text = unicodedata.normalize("NFKD", str(name)).encode("ascii", "ignore").decode("ascii")
    text = _SAFE.sub("_", text).strip("_")
    return text or fallback


def _unique(names: list[str], fallback: str) -> list[str]:
    out: list[str] = []
    used: set[str] = set()
    for name in names:
        base = slugify(name, fallback)
        cand, k = base, 2
        while cand in used:
            cand, k = f"{base}_{k}", k + 1
        used.add(cand)
        out.append(cand)
    return out


def _slugify_names(asset: ArticulatedAsset) -> None:
    renamed: dict[str, dict[str, str]] = {k: dict(v) for k, v in asset.renamed.items()}
    robot = slugify(asset.name, "object")
    if robot != asset.name:
        renamed.setdefault("robot", {})[str(asset.name)] = robot
        asset.name = robot

    old_links = [str(link.name) for link in asset.links]
    new_links = _unique(old_links, "link")
    counts: dict[str, int] = {}
    for n in old_links:
        counts[n] = counts.get(n, 0) + 1
    # A duplicated link name is resolved for joint children in order of appearance; as a parent
    # it would be ambiguous.
    child_queue: dict[str, list[str]] = {}
    single: dict[str, str] = {}
    for old, new in zip(old_links, new_links):
        child_queue.setdefault(old, []).append(new)
        single[old] = new
        if old != new:
            renamed.setdefault("links", {})
            key = old if old not in renamed["links"] else f"{old}#{len(child_queue[old])}"
            renamed["links"][key] = new
    for link, new in zip(asset.links, new_links):
        link.name = new

    new_joints = _unique([str(j.name) for j in asset.joints], "joint")
    for joint, new in zip(asset.joints, new_joints):
        old = str(joint.name)
        if old != new:
            renamed.setdefault("joints", {})
            key = old if old not in renamed["joints"] else f"{old}#{new}"
            renamed["joints"][key] = new
        joint.name = new
        parent = str(joint.parent)
        if counts.get(parent, 0) > 1:
            raise ExportError(
                f"joint {new!r}: parent link name {parent!r} is used by {counts[parent]} links; "
                "give the links distinct names"
            )
        joint.parent = single.get(parent, parent)
        child = str(joint.child)
        queue = child_queue.get(child)
        if queue:
            joint.child = queue.pop(0) if counts[child] > 1 else queue[0]
    asset.renamed = renamed


# ---- validation -------------------------------------------------------------------------------
def _finite(x: Any, what: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as e:
        raise ExportError(f"{what} is not numeric: {x!r}") from e
    if shape is not None and arr.shape != shape:
        raise ExportError(f"{what} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ExportError(f"{what} has NaN or infinite values: {arr.tolist()}")
    return arr


def _validate_mesh(mesh: Any, what: str) -> None:
    if not isinstance(mesh, trimesh.Trimesh):
        raise ExportError(f"{what} must be a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.vertices) == 0 or len(mesh.faces) == 0:
        raise ExportError(f"{what} is empty (no vertices or faces)")
    _finite(mesh.vertices, f"{what} vertices")


def _validate_link(link: Link, scale_bounds: tuple[float, float]) -> None:
    where = f"link {link.name!r}"
    for i, mesh in enumerate(link.visuals):
        _validate_mesh(mesh, f"{where} visual mesh {i}")
    for i, hull in enumerate(link.collisions):
        _validate_mesh(hull, f"{where} collision hull {i}")
        with np.errstate(all="ignore"):  # flat input: trimesh divides by its zero volume
            vol = float(trimesh.convex.convex_hull(hull).volume) if len(hull.vertices) >= 4 else 0.0
        if not vol > MIN_HULL_VOLUME:
            raise ExportError(
                f"{where} collision hull {i} has zero volume ({vol:.3g} m^3): the part is flat or "
                "degenerate; give it thickness or drop the hull"
            )
    meshes = link.visuals + link.collisions
    if meshes:
        pts = np.concatenate([np.asarray(m.vertices) for m in meshes])
        extent = float(np.max(pts.max(0) - pts.min(0)))
        lo, hi = scale_bounds
        if not (lo <= extent <= hi):
            raise ExportError(
                f"{where}: absurd scale, geometry spans {extent:.4g} m (allowed {lo:g} to {hi:g} m); "
                "meshes must be in meters (scale them, or widen scale_bounds)"
            )
    link.mass = float(_finite(link.mass, f"{where} mass", ()))
    link.com = _finite(link.com, f"{where} center of mass", (3,))
    link.inertia = _finite(link.inertia, f"{where} inertia", (3, 3))
    if link.mass < 0:
        raise ExportError(f"{where}: negative mass {link.mass}")
    if link.mass == 0:
        if link.collisions or np.any(link.inertia != 0):
            raise ExportError(f"{where}: mass is 0 but the link has collision hulls or inertia")
        return
    if not np.allclose(link.inertia, link.inertia.T, rtol=1e-6, atol=1e-12):
        raise ExportError(f"{where}: inertia is not symmetric: {link.inertia.tolist()}")
    link.inertia = 0.5 * (link.inertia + link.inertia.T)
    moments = np.linalg.eigvalsh(link.inertia)
    if not moments[0] > 0:
        raise ExportError(
            f"{where}: inertia is not positive definite (principal moments {moments.tolist()})"
        )
    a, b, c = moments
    if a + b < c * (1 - 1e-9):
        raise ExportError(
            f"{where}: principal moments {moments.tolist()} break the triangle inequality"
        )


def _validate_joint(joint: Joint) -> None:
    where = f"joint {joint.name!r}"
    if joint.type not in JOINT_TYPES:
        raise ExportError(f"{where}: unknown type {joint.type!r}; valid: {', '.join(JOINT_TYPES)}")
    origin = _finite(joint.origin, f"{where} origin", (4, 4))
    R = origin[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=ROTATION_TOL) or np.linalg.det(R) <= 0:
        raise ExportError(f"{where}: origin rotation is not a proper rotation: {R.tolist()}")
    if not np.allclose(origin[3], [0, 0, 0, 1]):
        raise ExportError(
            f"{where}: origin last row must be [0, 0, 0, 1], got {origin[3].tolist()}"
        )
    origin = origin.copy()
    origin[:3, :3] = project_to_rotation(R)
    joint.origin = origin
    axis = _finite(joint.axis, f"{where} axis", (3,))
    norm = float(np.linalg.norm(axis))
    if joint.type != "fixed" and norm < 1e-9:
        raise ExportError(
            f"{where}: axis {axis.tolist()} is zero; give a unit axis in the joint frame"
        )
    joint.axis = axis / norm if norm >= 1e-9 else np.array([1.0, 0.0, 0.0])
    d = joint.dynamics
    for attr in ("damping", "friction", "armature"):
        v = float(_finite(getattr(d, attr), f"{where} {attr}", ()))
        if v < 0:
            raise ExportError(f"{where}: {attr} must be >= 0, got {v}")
        setattr(d, attr, v)
    if joint.type in ("revolute", "prismatic"):
        lim = joint.limits
        if lim is None:
            raise ExportError(f"{where}: a {joint.type} joint needs limits (lower < upper)")
        for attr in ("lower", "upper", "effort", "velocity"):
            setattr(lim, attr, float(_finite(getattr(lim, attr), f"{where} limit {attr}", ())))
        if not lim.lower < lim.upper:
            raise ExportError(
                f"{where}: lower limit {lim.lower} must be below upper limit {lim.upper}"
            )
        if lim.effort <= 0 or lim.velocity <= 0:
            raise ExportError(
                f"{where}: effort ({lim.effort}) and velocity ({lim.velocity}) must be > 0"
            )
    elif joint.type == "continuous" and joint.limits is not None:
        lim = joint.limits
        lim.effort = float(_finite(lim.effort, f"{where} effort", ()))
        lim.velocity = float(_finite(lim.velocity, f"{where} velocity", ()))


def _validate_tree(asset: ArticulatedAsset) -> None:
    names = set(asset.link_names)
    if not asset.links:
        raise ExportError(f"asset {asset.name!r} has no links")
    seen_child: dict[str, str] = {}
    for j in asset.joints:
        for role, link in (("parent", j.parent), ("child", j.child)):
            if link not in names:
                raise ExportError(
                    f"joint {j.name!r}: {role} link {link!r} does not exist; links: {sorted(names)}"
                )
        if j.parent == j.child:
            raise ExportError(f"joint {j.name!r}: parent and child are the same link {j.child!r}")
        if j.child in seen_child:
            raise ExportError(
                f"link {j.child!r} is the child of two joints ({seen_child[j.child]!r}, {j.name!r})"
            )
        seen_child[j.child] = j.name
    roots = [n for n in asset.link_names if n not in seen_child]
    if len(roots) != 1:
        raise ExportError(
            f"asset {asset.name!r} must form one tree with one root link, found roots {roots}"
            + ("; connect them with a fixed joint" if roots else " (there is a cycle)")
        )
    reached = set(asset.ordered_links())
    if reached != names:
        raise ExportError(
            f"links {sorted(names - reached)} are not reachable from root {roots[0]!r} (a cycle)"
        )


def _validate_static_massless(asset: ArticulatedAsset) -> None:
    """A massless link must be welded to the root; moving bodies need mass in every simulator."""
    for link in asset.links:
        if link.mass > 0:
            continue
        name = link.name
        while (j := asset.parent_joint(name)) is not None:
            if j.type != "fixed":
                raise ExportError(
                    f"link {link.name!r} has no mass but moves with joint {j.name!r}; "
                    "give it geometry or a mass"
                )
            name = j.parent


def drop_empty_root(asset: ArticulatedAsset) -> ArticulatedAsset:
    """The asset without a root link that has no geometry and no mass and is welded by one fixed
    joint to its only child (PartNet's ``base``; Isaac Sim 5.1's URDF importer crashed on it,
    Newton warns about it): the child becomes the root, in the old root's frame, its meshes,
    center of mass, inertia and child joints moved by the fixed joint's origin, so every part
    stays where it was in the world. Any other asset is returned unchanged."""
    root = asset.link(asset.root)
    kids = asset.child_joints(root.name)
    if root.mass > 0 or root.visuals or root.collisions or len(kids) != 1:
        return asset
    (j,) = kids
    if j.type != "fixed":
        return asset
    T = j.origin
    R = T[:3, :3]
    child = asset.link(j.child)
    moved = Link(
        child.name,
        [m.copy().apply_transform(T) for m in child.visuals],
        [m.copy().apply_transform(T) for m in child.collisions],
        child.mass,
        R @ child.com + T[:3, 3],
        R @ child.inertia @ R.T,
    )
    joints = []
    for k in asset.joints:
        if k is j:
            continue
        if k.parent == child.name:
            k = Joint(k.name, k.type, k.parent, k.child, T @ k.origin, k.axis, k.limits, k.dynamics)
        joints.append(k)
    links = [moved if lk.name == child.name else lk for lk in asset.links if lk is not root]
    info = dict(asset.metadata.get("info") or {})
    info["dropped_root"] = {"link": root.name, "joint": j.name}
    return ArticulatedAsset(
        asset.name,
        links,
        joints,
        renamed=asset.renamed,
        metadata={**asset.metadata, "info": info},
        scale_bounds=asset.scale_bounds,
    )
