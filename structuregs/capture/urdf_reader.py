"""URDF files read into the little that rendering needs: links with their visuals (meshes and
primitives, in the link frame) and joints (type, origin, axis, limits), with mesh paths resolved
(``package://`` and relative). The asset's own world frame is kept."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from structuregs.errors import AssetError
from structuregs.geometry import rpy_to_matrix


@dataclass
class UrdfVisual:
    origin: np.ndarray  # [4, 4] visual frame in the link frame
    kind: str  # "mesh" | "box" | "cylinder" | "sphere"
    filename: Path | None = None
    scale: np.ndarray = field(default_factory=lambda: np.ones(3))
    size: np.ndarray = field(
        default_factory=lambda: np.zeros(3)
    )  # box: full extents; cyl: r, length
    rgba: np.ndarray | None = None


@dataclass
class UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray  # [4, 4] child frame in the parent frame at q = 0
    axis: np.ndarray  # [3] in the child (joint) frame
    lower: float | None
    upper: float | None


@dataclass
class UrdfModel:
    path: Path
    name: str
    links: dict[str, list[UrdfVisual]]
    joints: list[UrdfJoint]
    root: str


def _floats(text: str | None, n: int, default: float, where: str) -> np.ndarray:
    if text is None:
        return np.full(n, default, dtype=np.float64)
    try:
        vals = np.array([float(v) for v in text.split()], dtype=np.float64)
    except ValueError as e:
        raise AssetError(f"{where}: cannot read numbers from {text!r}") from e
    if vals.size == 1 and n > 1:
        vals = np.full(n, vals[0])
    if vals.size != n:
        raise AssetError(f"{where}: expected {n} numbers, got {text!r}")
    return vals


def _origin(el, where: str) -> np.ndarray:
    T = np.eye(4)
    o = el.find("origin") if el is not None else None
    if o is not None:
        T[:3, :3] = rpy_to_matrix(_floats(o.get("rpy"), 3, 0.0, where))
        T[:3, 3] = _floats(o.get("xyz"), 3, 0.0, where)
    return T


def _resolve_mesh_path(urdf_dir: Path, filename: str) -> Path:
    f = filename
    if f.startswith("package://"):
        f = f[len("package://") :]
        # package://pkg/rel -> try rel beside the URDF, then the full path
        parts = f.split("/", 1)
        cand = urdf_dir / parts[1] if len(parts) == 2 else urdf_dir / f
        if cand.is_file():
            return cand
    f = f.removeprefix("file://")
    p = Path(f)
    return p if p.is_absolute() else (urdf_dir / p)


def parse_urdf(path: Path) -> UrdfModel:
    from lxml import etree

    path = Path(path)
    try:
        root = etree.parse(str(path)).getroot()
    except (OSError, etree.XMLSyntaxError) as e:
        raise AssetError(f"cannot parse URDF {path}: {e}") from e
    if root.tag != "robot":
        raise AssetError(f"{path} is not a URDF (root element <{root.tag}>, expected <robot>)")
    links: dict[str, list[UrdfVisual]] = {}
    for link in root.findall("link"):
        name = link.get("name")
        vis = []
        for i, v in enumerate(link.findall("visual")):
            where = f"{path.name}: link {name!r} visual {i}"
            geom = v.find("geometry")
            if geom is None or len(geom) == 0:
                continue
            g = geom[0]
            rgba = None
            mat = v.find("material")
            if mat is not None and mat.find("color") is not None:
                rgba = _floats(mat.find("color").get("rgba"), 4, 1.0, where)
            if g.tag == "mesh":
                fn = g.get("filename")
                if not fn:
                    raise AssetError(f"{where}: <mesh> without filename")
                mp = _resolve_mesh_path(path.parent, fn)
                if not mp.is_file():
                    raise AssetError(f"{where}: mesh file {mp} not found")
                vis.append(
                    UrdfVisual(
                        _origin(v, where),
                        "mesh",
                        filename=mp,
                        scale=_floats(g.get("scale"), 3, 1.0, where),
                        rgba=rgba,
                    )
                )
            elif g.tag == "box":
                vis.append(
                    UrdfVisual(
                        _origin(v, where),
                        "box",
                        size=_floats(g.get("size"), 3, 0.0, where),
                        rgba=rgba,
                    )
                )
            elif g.tag == "cylinder":
                size = np.array([float(g.get("radius", 0)), float(g.get("length", 0)), 0.0])
                vis.append(UrdfVisual(_origin(v, where), "cylinder", size=size, rgba=rgba))
            elif g.tag == "sphere":
                vis.append(
                    UrdfVisual(
                        _origin(v, where),
                        "sphere",
                        size=np.array([float(g.get("radius", 0)), 0, 0]),
                        rgba=rgba,
                    )
                )
        links[name] = vis
    joints = []
    for j in root.findall("joint"):
        name, jtype = j.get("name"), j.get("type")
        where = f"{path.name}: joint {name!r}"
        par, chi = j.find("parent"), j.find("child")
        if par is None or chi is None:
            raise AssetError(f"{where}: needs <parent> and <child>")
        axis = _floats(
            j.find("axis").get("xyz") if j.find("axis") is not None else None, 3, 0.0, where
        )
        if j.find("axis") is None:
            axis = np.array([1.0, 0.0, 0.0])
        if jtype in ("revolute", "prismatic", "continuous"):
            n = np.linalg.norm(axis)
            if n < 1e-12:
                raise AssetError(f"{where}: zero-length <axis>")
            axis = axis / n
        lim = j.find("limit")
        lower = upper = None
        if lim is not None and jtype in ("revolute", "prismatic"):
            lower, upper = float(lim.get("lower", 0.0)), float(lim.get("upper", 0.0))
        joints.append(
            UrdfJoint(
                name, jtype, par.get("link"), chi.get("link"), _origin(j, where), axis, lower, upper
            )
        )
    children = {j.child for j in joints}
    roots = [n for n in links if n not in children]
    if len(roots) != 1:
        raise AssetError(f"{path}: expected one root link, found {roots}")
    names = [j.name for j in joints]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise AssetError(f"{path}: duplicate joint names {dup}")
    return UrdfModel(path, root.get("name", path.stem), links, joints, roots[0])
