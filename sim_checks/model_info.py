"""What a model file says, read straight from the file (no simulator in between).

URDF is read with lxml element by element, so the checks compare the simulators against what the
author wrote. MJCF has defaults classes and includes; it is read through ``mujoco.MjSpec``
(parse only, before compilation) so every joint carries its resolved attributes.

Joint types use URDF words: revolute, continuous, prismatic, fixed, floating, planar, ball.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from structuregs.errors import AssetError
from structuregs.safety import regular_file

MOVABLE = ("revolute", "prismatic", "continuous")
LIMITED = ("revolute", "prismatic")


@dataclass
class MeshRef:
    filename: str  # as written in the file
    path: Path | None  # resolved on disk (None: a URI that no package path resolves)
    link: str
    role: str  # "visual" | "collision"
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass
class LinkInfo:
    name: str  # an unnamed MJCF body gets "body#<id>" (its compiled id) and named=False
    mass: float | None = None  # None = no <inertial>
    inertia: np.ndarray | None = None  # [3, 3] about the COM, link frame
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    meshes: list[MeshRef] = field(default_factory=list)
    n_collision: int = 0
    n_geoms: int = 0
    index: int | None = None  # MJCF: compiled body id
    named: bool = True


@dataclass
class JointInfo:
    name: str
    type: str
    parent: str
    child: str
    axis: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    has_axis: bool = False
    has_limit: bool = False
    lower: float | None = None
    upper: float | None = None
    effort: float | None = None
    velocity: float | None = None
    damping: float | None = None  # <dynamics damping>; None = not written
    friction: float | None = None  # <dynamics friction> (MuJoCo: frictionloss)
    mimic: tuple[str, float, float] | None = None  # URDF <mimic>: (joint, multiplier, offset)
    index: int | None = None  # MJCF: compiled joint id
    named: bool = True

    @property
    def movable(self) -> bool:
        return self.type in MOVABLE

    @property
    def limited(self) -> bool:
        """A usable limit: finite lower < upper (what simulators need to honour it)."""
        return (
            self.type in LIMITED
            and self.lower is not None
            and self.upper is not None
            and math.isfinite(self.lower)
            and math.isfinite(self.upper)
            and self.lower < self.upper
        )


@dataclass
class ModelInfo:
    path: Path
    format: str  # "urdf" | "mjcf"
    name: str
    links: list[LinkInfo]
    joints: list[JointInfo]
    tree_errors: list[tuple[str, str]] = field(default_factory=list)  # (subject, message)
    xml_notes: list[str] = field(default_factory=list)  # prelude repairs made to parse it
    package_paths: tuple[tuple[str, str], ...] = ()

    def link(self, name: str) -> LinkInfo | None:
        return next((lk for lk in self.links if lk.name == name), None)

    def joint(self, name: str) -> JointInfo | None:
        return next((j for j in self.joints if j.name == name), None)

    @property
    def movable_joints(self) -> list[JointInfo]:
        return [j for j in self.joints if j.movable]

    def roots(self) -> list[str]:
        children = {j.child for j in self.joints}
        return [lk.name for lk in self.links if lk.name not in children]

    def moving_links(self) -> set[str]:
        """Links whose pose depends on at least one non-fixed joint."""
        by_child = {j.child: j for j in self.joints}
        out: set[str] = set()
        for lk in self.links:
            seen, cur = set(), lk.name
            while cur in by_child and cur not in seen:
                seen.add(cur)
                j = by_child[cur]
                if j.type != "fixed":
                    out.add(lk.name)
                    break
                cur = j.parent
        return out


def _floats(
    text: str | None, n: int | None = None, what: str = "", problems: list | None = None
) -> list[float] | None:
    """Parse whitespace-separated floats; None if absent. A bad value raises AssetError, or,
    when `problems` is given, is appended there as (subject, message) and read as absent."""
    if text is None:
        return None
    try:
        vals = [float(t) for t in text.split()]
        if n is not None and len(vals) != n:
            raise AssetError(f"{what}: expected {n} numbers, got {text!r}")
    except (ValueError, AssetError) as e:
        msg = str(e) if isinstance(e, AssetError) else f"{what}: {text!r} is not a list of numbers"
        if "$(" in text:
            msg += " (an unexpanded xacro expression: run xacro first)"
        if problems is None:
            raise AssetError(msg) from None
        problems.append((what.split(" ")[1] if " " in what else what, msg))
        return None
    return vals


def _float(text: str | None, what: str = "", problems: list | None = None) -> float | None:
    v = _floats(text, 1, what, problems)
    return None if v is None else v[0]


_DECL = re.compile(rb"^\s*<\?xml[^>]*\?>", re.DOTALL)


def model_bytes(path: Path) -> tuple[bytes, list[str]]:
    """The file's bytes with the prelude repairs that MuJoCo's and PyBullet's own XML readers
    tolerate (and lxml does not): blank lines or a byte-order mark before the declaration, a
    declaration lxml refuses (``version="0.0"``), trailing NUL bytes. Returns (bytes, notes)."""
    raw = Path(path).read_bytes()
    data, notes = raw, []
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    stripped = data.rstrip(b"\x00 \t\r\n")
    if b"\x00" in data[len(stripped) :]:
        notes.append("trailing NUL bytes ignored")
    data = stripped
    m = _DECL.match(data)
    if m:
        decl = m.group(0)
        if decl[:1].isspace():
            notes.append("blank text before the XML declaration ignored")
        if not re.search(rb"version\s*=\s*[\"']1\.[0-9]+[\"']", decl):
            notes.append(f"XML declaration {decl.strip().decode('latin-1')!r} ignored")
        data = data[m.end() :]
    return data, notes


def parse_xml(path: Path, notes: list[str] | None = None):
    """lxml tree of a model file; AssetError (exit 2) when it does not parse.

    Read as leniently as MuJoCo and PyBullet read it (see ``model_bytes``); the repairs made are
    appended to `notes`."""
    from lxml import etree

    path = regular_file(path, "model file", AssetError)  # not a named pipe: it would block
    parser = etree.XMLParser(remove_comments=True, huge_tree=True)
    try:
        return etree.parse(str(path), parser)
    except etree.XMLSyntaxError as e:
        data, fixes = model_bytes(path)
        try:
            root = etree.fromstring(data, parser, base_url=str(path))
        except etree.XMLSyntaxError:
            raise AssetError(f"{path.name} is not well-formed XML: {e}") from None
        if notes is not None:
            notes += fixes
        return etree.ElementTree(root)


def read_urdf(path: Path, package_paths: tuple[tuple[str, str], ...] = ()) -> ModelInfo:
    path = Path(path)
    notes: list[str] = []
    root = parse_xml(path, notes).getroot()
    bad: list[tuple[str, str]] = []  # numbers that do not parse: a static finding, not exit 2
    if root.tag != "robot":
        raise AssetError(f"{path.name}: root element is <{root.tag}>, a URDF needs <robot>")
    links: list[LinkInfo] = []
    for el in root.findall("link"):
        name = el.get("name", "")
        lk = LinkInfo(name=name)
        inert = el.find("inertial")
        if inert is not None:
            m = inert.find("mass")
            lk.mass = (
                _float(m.get("value") if m is not None else None, f"link {name} mass", bad)
                if m is not None
                else 0.0
            )
            if lk.mass is None:
                lk.mass = 0.0
            o = inert.find("origin")
            if o is not None:
                lk.com = np.array(
                    _floats(o.get("xyz", "0 0 0"), 3, f"link {name} inertial origin", bad)
                    or [0.0, 0.0, 0.0]
                )
            i = inert.find("inertia")
            if i is not None:
                g = {
                    k: (_float(i.get(k, "0"), f"link {name} inertia {k}", bad) or 0.0)
                    for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
                }
                lk.inertia = np.array(
                    [
                        [g["ixx"], g["ixy"], g["ixz"]],
                        [g["ixy"], g["iyy"], g["iyz"]],
                        [g["ixz"], g["iyz"], g["izz"]],
                    ]
                )
            else:
                lk.inertia = np.zeros((3, 3))
        for role in ("visual", "collision"):
            for g in el.findall(role):
                if role == "collision":
                    lk.n_collision += 1
                mesh = g.find("geometry/mesh")
                if mesh is not None:
                    fn = mesh.get("filename", "")
                    sc = _floats(mesh.get("scale"), 3, f"link {name} mesh scale", bad) or [
                        1.0,
                        1.0,
                        1.0,
                    ]
                    lk.meshes.append(
                        MeshRef(
                            fn,
                            resolve_mesh(path.parent, fn, package_paths),
                            name,
                            role,
                            (sc[0], sc[1], sc[2]),
                        )
                    )
        links.append(lk)
    joints: list[JointInfo] = []
    for el in root.findall("joint"):
        name = el.get("name", "")
        p, c = el.find("parent"), el.find("child")
        j = JointInfo(
            name=name,
            type=el.get("type", ""),
            parent=p.get("link", "") if p is not None else "",
            child=c.get("link", "") if c is not None else "",
        )
        ax = el.find("axis")
        if ax is not None:
            j.has_axis = True
            j.axis = np.array(
                _floats(ax.get("xyz", "1 0 0"), 3, f"joint {name} axis", bad) or [1.0, 0.0, 0.0]
            )
        lim = el.find("limit")
        if lim is not None:
            j.has_limit = True
            j.lower = _float(lim.get("lower", "0"), f"joint {name} lower", bad)
            j.upper = _float(lim.get("upper", "0"), f"joint {name} upper", bad)
            j.effort = _float(lim.get("effort"), f"joint {name} effort", bad)
            j.velocity = _float(lim.get("velocity"), f"joint {name} velocity", bad)
        dyn = el.find("dynamics")
        if dyn is not None:
            j.damping = _float(dyn.get("damping"), f"joint {name} damping", bad)
            j.friction = _float(dyn.get("friction"), f"joint {name} friction", bad)
        mim = el.find("mimic")
        if mim is not None and mim.get("joint"):
            j.mimic = (
                mim.get("joint"),
                _float(mim.get("multiplier", "1"), f"joint {name} mimic multiplier", bad) or 1.0,
                _float(mim.get("offset", "0"), f"joint {name} mimic offset", bad) or 0.0,
            )
        joints.append(j)
    return ModelInfo(
        path=path,
        format="urdf",
        name=root.get("name", path.stem),
        links=links,
        joints=joints,
        xml_notes=notes,
        package_paths=tuple(package_paths),
        tree_errors=bad,
    )


def is_uri(filename: str) -> bool:
    return "://" in filename


def resolve_mesh(
    base: Path, filename: str, package_paths: tuple[tuple[str, str], ...] = ()
) -> Path | None:
    """Where a mesh reference points on disk (None: a URI nothing resolves).

    Relative paths are taken from the model's folder. ``package://NAME/REST`` is looked up, in
    order, in the ``--package-path NAME=DIR`` pairs, in ROS_PACKAGE_PATH (DIR/NAME, or DIR
    itself when it is named NAME), and in the model's folder and its parents (a folder named
    NAME, or one holding NAME), which is how PyBullet finds packages shipped beside a model.
    ``file://`` URIs are plain paths.
    """
    if filename.startswith("file://"):
        return Path(filename[len("file://") :]).resolve()
    if filename.startswith("package://"):
        name, _, rest = filename[len("package://") :].partition("/")
        candidates = [Path(d) for n, d in package_paths if n == name]
        for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
            if d:
                candidates += [Path(d) / name] + ([Path(d)] if Path(d).name == name else [])
        for a in [base, *base.parents]:
            candidates += [a] if a.name == name else []
            candidates.append(a / name)
        for c in candidates:
            if (c / rest).is_file():
                return (c / rest).resolve()
        return None
    if is_uri(filename):
        return None
    return (base / filename).resolve()


_MJ_TYPES = {"hinge": "revolute", "slide": "prismatic", "ball": "ball", "free": "floating"}


def read_mjcf(path: Path) -> ModelInfo:
    """Joints and meshes of an MJCF through MjSpec (parse only); masses come later, compiled."""
    import mujoco

    path = Path(path)
    notes: list[str] = []
    root = parse_xml(path, notes).getroot()
    if root.tag != "mujoco":
        raise AssetError(f"{path.name}: root element is <{root.tag}>, an MJCF needs <mujoco>")
    from sim_checks.mujoco_model import capture_warnings

    try:
        with capture_warnings():  # "XML contains a 'NaN'": static.finite_numbers says it
            spec = mujoco.MjSpec.from_file(str(path))
    except Exception as e:  # includes not found, bad attributes  # noqa: BLE001
        raise AssetError(f"{path.name}: MuJoCo cannot parse it: {e}") from None
    degree = bool(spec.compiler.degree)
    autolimits = bool(spec.compiler.autolimits)
    links: list[LinkInfo] = []
    joints: list[JointInfo] = []
    meshdir = Path(spec.modelfiledir or path.parent)
    if not meshdir.is_absolute():
        meshdir = Path.cwd() / meshdir
    meshdir = meshdir / (spec.meshdir or "")
    mesh_files = {m.name: m.file for m in spec.meshes}
    labels = {}
    jid = 0
    for bid, b in enumerate(spec.bodies):
        if bid == 0:
            labels[id(b)] = "world"
            continue
        label = b.name or f"body#{bid}"
        labels[id(b)] = label
        lk = LinkInfo(name=label, index=bid, named=bool(b.name))
        lk.n_geoms = len(b.geoms)
        for g in b.geoms:
            if g.contype or g.conaffinity:
                lk.n_collision += 1
            if g.type == mujoco.mjtGeom.mjGEOM_MESH:
                fn = mesh_files.get(g.meshname, "")
                if fn:
                    role = "collision" if (g.contype or g.conaffinity) else "visual"
                    lk.meshes.append(MeshRef(fn, resolve_mesh(meshdir, fn), b.name, role))
        links.append(lk)
        parent = labels.get(id(b.parent), b.parent.name) if b.parent is not None else "world"
        bjoints = list(b.joints)
        if not bjoints:
            joints.append(
                JointInfo(name=f"{label}__weld", type="fixed", parent=parent, child=label)
            )
        for jn in bjoints:
            jt = _MJ_TYPES.get(str(jn.type).split("_")[-1].lower(), "unknown")
            j = JointInfo(
                name=jn.name or f"joint#{jid}",
                type=jt,
                parent=parent,
                child=label,
                index=jid,
                named=bool(jn.name),
            )
            jid += 1
            j.axis = np.array(jn.axis, dtype=float)
            # a joint inside a <frame> has its axis in that frame, not the body's: not compared
            j.has_axis = jn.frame is None
            rng = np.array(jn.range, dtype=float)
            if degree and jt == "revolute":
                rng = np.deg2rad(rng)
            lim = jn.limited
            limited = lim == mujoco.mjtLimited.mjLIMITED_TRUE or (
                lim == mujoco.mjtLimited.mjLIMITED_AUTO and autolimits and bool(np.any(rng != 0))
            )
            if jt == "revolute" and not limited:
                j.type = "continuous"
            if limited:
                j.has_limit = True
                j.lower, j.upper = float(rng[0]), float(rng[1])
            joints.append(j)
    mesh_names = [m.name for m in spec.meshes]
    info = ModelInfo(
        path=path,
        format="mjcf",
        name=spec.modelname or path.stem,
        links=links,
        joints=joints,
        xml_notes=notes,
    )
    info.mesh_asset_names = mesh_names  # type: ignore[attr-defined]
    return info


def read_model(path: Path, package_paths: tuple[tuple[str, str], ...] = ()) -> ModelInfo:
    """URDF or MJCF, told apart by the root element (<robot> / <mujoco>), not the suffix."""
    path = Path(path)
    tag = parse_xml(path).getroot().tag
    if tag in ("robot", "mujoco"):
        info = read_urdf(path, package_paths) if tag == "robot" else read_mjcf(path)
        for lk in info.links:  # a named pipe or a device as a mesh would block the simulators
            for m in lk.meshes:
                if m.path is not None and m.path.exists():
                    regular_file(m.path, f"{path.name}: link {lk.name!r} mesh", AssetError)
        return info
    raise AssetError(
        f"{path.name}: root element <{tag}> is neither <robot> (URDF) nor <mujoco> (MJCF)"
    )


def mjcf_files(path: Path) -> list[Path]:
    """The MJCF file and every file it includes (recursively), for text-level checks."""
    out, todo = [], [Path(path)]
    while todo:
        p = todo.pop()
        if p in out or not p.is_file():
            continue
        out.append(p)
        try:
            tree = parse_xml(p)
        except AssetError:
            continue
        for inc in tree.getroot().iter("include"):
            f = inc.get("file")
            if f:
                # MuJoCo resolves includes relative to the main model's folder
                todo.append((Path(path).parent / f).resolve())
    return out
