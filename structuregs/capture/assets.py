"""Articulated assets (URDF, MJCF, ``builtin:NAME``) as MuJoCo models for rendering.

A URDF (PartNet-Mobility style: many visual OBJ files per link, multi-material OBJs with MTL
files and JPG/PNG textures) is converted once into an MJCF folder in the cache::

    <cache>/urdf/<name>-<key>/model.xml   per-link bodies and joints mirroring the URDF
                              meshes/     one OBJ per (visual, material), vertices in the visual frame
                              textures/   PNG textures (JPG converted: MuJoCo 4 reads PNG only)

Facts this relies on (see docs/capture_format.md): trimesh drops PartNet textures unless it is
given ``FilePathResolver(obj, allow_anywhere=True)``; MuJoCo needs one material per mesh, so
multi-material OBJs are split; visual-only meshes get ``contype=0 conaffinity=0`` and
``inertia="shell"``. The asset's own world frame is kept: no rotation is added (PartNet URDFs
are z-up through their fixed ``base`` joint).

Everything the renderer needs (movable joints, which body belongs to which rigid part, which
geoms are the object) is then read from the *compiled* MuJoCo model, so URDF and MJCF inputs
take the same path afterwards.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional
from xml.sax.saxutils import quoteattr

import numpy as np

from structuregs.capture.room import SCENE_PREFIX
from structuregs.errors import AssetError
from structuregs.io_utils import atomic_output_dir
from structuregs.geometry import matrix_to_quat, rpy_to_matrix

CONVERTER_VERSION = 8  # bump when the URDF -> MJCF conversion changes (invalidates the cache)
DEFAULT_HINGE_RANGE = (0.0, np.pi / 2)  # used for hinges without limits (continuous)
DEFAULT_SLIDE_RANGE = (0.0, 0.1)  # meters, slides without limits
MATERIAL_SPECULAR = 0.05
DOUBLE_SIDED_SUFFIX = "_2s"
BACK_FACE_OFFSET = 5e-4  # asset units (PartNet objects are ~1-2 units): >> depth-buffer resolution  # mesh assets whose second half of faces/vertices is a reversed copy  # low: view-dependent highlights hurt photometric fitting


def cache_dir() -> Path:
    """Cache root: ``$STRUCTUREGS_CACHE`` or ``~/.cache/structuregs``."""
    env = os.environ.get("STRUCTUREGS_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "structuregs"


def resolve_asset(spec: str | Path) -> Path:
    """``builtin:NAME`` -> the materialized built-in URDF; a folder -> its single URDF/MJCF;
    a file -> itself. Raises AssetError with the valid choices when nothing matches."""
    s = str(spec)
    if s.startswith("builtin:"):
        from structuregs.capture.builtins import materialize

        return materialize(s.split(":", 1)[1])
    p = Path(s).expanduser()
    if p.is_dir():
        for name in ("mobility.urdf", "model.urdf", "model.xml", "scene.xml"):
            if (p / name).is_file():
                return p / name
        cands = sorted(p.glob("*.urdf")) + sorted(p.glob("*.xml"))
        if len(cands) == 1:
            return cands[0]
        raise AssetError(
            f"folder {p} holds {len(cands)} URDF/MJCF files ({[c.name for c in cands][:8]}); "
            "pass the file itself"
        )
    if not p.is_file():
        raise AssetError(f"asset {p} not found (give a .urdf/.xml path, a folder, or builtin:NAME)")
    if p.suffix.lower() not in (".urdf", ".xml", ".mjcf"):
        raise AssetError(f"asset {p}: unknown file type {p.suffix!r}; expected .urdf or .xml (MJCF)")
    return p


# ----------------------------------------------------------------------------------------------
# URDF parsing (only what rendering needs)


@dataclass
class UrdfVisual:
    origin: np.ndarray  # [4, 4] visual frame in the link frame
    kind: str  # "mesh" | "box" | "cylinder" | "sphere"
    filename: Optional[Path] = None
    scale: np.ndarray = field(default_factory=lambda: np.ones(3))
    size: np.ndarray = field(default_factory=lambda: np.zeros(3))  # box: full extents; cyl: r, length
    rgba: Optional[np.ndarray] = None


@dataclass
class UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray  # [4, 4] child frame in the parent frame at q = 0
    axis: np.ndarray  # [3] in the child (joint) frame
    lower: Optional[float]
    upper: Optional[float]


@dataclass
class UrdfModel:
    path: Path
    name: str
    links: dict[str, list[UrdfVisual]]
    joints: list[UrdfJoint]
    root: str


def _floats(text: Optional[str], n: int, default: float, where: str) -> np.ndarray:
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
        f = f[len("package://"):]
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
                vis.append(UrdfVisual(_origin(v, where), "mesh", filename=mp,
                                      scale=_floats(g.get("scale"), 3, 1.0, where), rgba=rgba))
            elif g.tag == "box":
                vis.append(UrdfVisual(_origin(v, where), "box", size=_floats(g.get("size"), 3, 0.0, where), rgba=rgba))
            elif g.tag == "cylinder":
                size = np.array([float(g.get("radius", 0)), float(g.get("length", 0)), 0.0])
                vis.append(UrdfVisual(_origin(v, where), "cylinder", size=size, rgba=rgba))
            elif g.tag == "sphere":
                vis.append(UrdfVisual(_origin(v, where), "sphere", size=np.array([float(g.get("radius", 0)), 0, 0]), rgba=rgba))
        links[name] = vis
    joints = []
    for j in root.findall("joint"):
        name, jtype = j.get("name"), j.get("type")
        where = f"{path.name}: joint {name!r}"
        par, chi = j.find("parent"), j.find("child")
        if par is None or chi is None:
            raise AssetError(f"{where}: needs <parent> and <child>")
        axis = _floats(j.find("axis").get("xyz") if j.find("axis") is not None else None, 3, 0.0, where)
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
        joints.append(UrdfJoint(name, jtype, par.get("link"), chi.get("link"), _origin(j, where), axis, lower, upper))
    children = {j.child for j in joints}
    roots = [n for n in links if n not in children]
    if len(roots) != 1:
        raise AssetError(f"{path}: expected one root link, found {roots}")
    names = [j.name for j in joints]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise AssetError(f"{path}: duplicate joint names {dup}")
    return UrdfModel(path, root.get("name", path.stem), links, joints, roots[0])


# ----------------------------------------------------------------------------------------------
# URDF -> MJCF conversion


def _fmt(a) -> str:
    return " ".join(f"{float(x):.17g}" for x in np.ravel(a))


def _parse_mtl(mtl_path: Path) -> dict[str, dict]:
    """Material name -> {"map_Kd": Path | None, "Kd": [3], "d": float} (just the fields we use)."""
    out: dict[str, dict] = {}
    cur = None
    if not mtl_path.is_file():
        return out
    for line in mtl_path.read_text(errors="replace").splitlines():
        parts = line.strip().split(None, 1)
        if not parts:
            continue
        key, rest = parts[0], (parts[1] if len(parts) > 1 else "")
        if key == "newmtl":
            cur = out.setdefault(rest.strip(), {"map_Kd": None, "Kd": [1.0, 1.0, 1.0], "d": 1.0})
        elif cur is None:
            continue
        elif key == "Kd":
            try:
                cur["Kd"] = [float(v) for v in rest.split()[:3]]
            except ValueError:
                pass
        elif key == "d":
            try:
                cur["d"] = float(rest.split()[0])
            except (ValueError, IndexError):
                pass
        elif key == "map_Kd":
            # the file name is the last token (options such as -s may precede it)
            cur["map_Kd"] = (mtl_path.parent / rest.split()[-1]).resolve() if rest else None
    return out


def _obj_materials(obj_path: Path) -> dict[str, dict]:
    mats: dict[str, dict] = {}
    for line in obj_path.read_text(errors="replace").splitlines():
        if line.startswith("mtllib"):
            for name in line.split()[1:]:
                mats.update(_parse_mtl(obj_path.parent / name))
    return mats


def _write_obj(path: Path, verts: np.ndarray, faces: np.ndarray, uv: Optional[np.ndarray]) -> None:
    """Minimal OBJ: v, optional vt (same indexing as v), f. verts [V, 3], faces [F, 3], uv [V, 2]."""
    lines = [f"v {x:.8g} {y:.8g} {z:.8g}" for x, y, z in verts]
    if uv is not None:
        lines += [f"vt {u:.8g} {v:.8g}" for u, v in uv]
        lines += [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in (faces + 1)]
    else:
        lines += [f"f {a} {b} {c}" for a, b, c in (faces + 1)]
    path.write_text("\n".join(lines) + "\n")


@dataclass
class ObjGroup:
    """Triangles of one OBJ material (faces with and without texture coordinates kept apart)."""

    material: Optional[str]
    verts: np.ndarray  # [V, 3]
    uv: Optional[np.ndarray]  # [V, 2] or None
    faces: np.ndarray  # [F, 3] indices into verts
    color: Optional[np.ndarray] = None  # [4] RGBA, for non-OBJ meshes with colors


def load_obj_groups(path: Path) -> list[ObjGroup]:
    """Parse an OBJ into one group per (material, has-texcoords), polygons fan-triangulated.

    Written here rather than via trimesh: trimesh 5.2 drops the UVs of a material group when
    the file mixes faces with and without ``vt`` indices (common in PartNet-Mobility), which
    silently loses textures (12 of 43 textured groups in 40147, 39 of 80 in 45780).
    """
    V: list[list[float]] = []
    VT: list[list[float]] = []
    groups: dict[tuple, list] = {}
    order: list[tuple] = []
    cur = None
    try:
        text = Path(path).read_text(errors="replace")
    except OSError as e:
        raise AssetError(f"cannot read mesh {path}: {e}") from e
    for line in text.splitlines():
        if line.startswith("v "):
            V.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("vt "):
            VT.append([float(x) for x in line.split()[1:3]])
        elif line.startswith("usemtl"):
            parts = line.split(None, 1)
            cur = parts[1].strip() if len(parts) > 1 else None
        elif line.startswith("f "):
            corners = []
            for tok in line.split()[1:]:
                s = tok.split("/")
                vi = int(s[0])
                vi = vi - 1 if vi > 0 else len(V) + vi
                ti = None
                if len(s) > 1 and s[1]:
                    ti = int(s[1])
                    ti = ti - 1 if ti > 0 else len(VT) + ti
                corners.append((vi, ti))
            if len(corners) < 3:
                continue
            has_uv = all(t is not None for _, t in corners)
            key = (cur, has_uv)
            if key not in groups:
                groups[key] = []
                order.append(key)
            tri = groups[key]
            for k in range(1, len(corners) - 1):
                tri.append((corners[0], corners[k], corners[k + 1]))
    Va = np.asarray(V, dtype=np.float64).reshape(-1, 3)
    VTa = np.asarray(VT, dtype=np.float64).reshape(-1, 2)
    out = []
    for key in order:
        mat, has_uv = key
        c = np.asarray([[(vi, ti if has_uv else 0) for vi, ti in t] for t in groups[key]], dtype=np.int64)  # [F, 3, 2]
        if c.size == 0:
            continue
        if c[..., 0].max() >= len(Va) or (has_uv and c[..., 1].max() >= len(VTa)):
            raise AssetError(f"mesh {path}: face index out of range")
        pairs, inv = np.unique(c.reshape(-1, 2), axis=0, return_inverse=True)
        out.append(ObjGroup(mat, Va[pairs[:, 0]], VTa[pairs[:, 1]] if has_uv else None, inv.reshape(-1, 3)))
    return out


class _MeshConverter:
    """Splits visual meshes per material into MuJoCo-ready OBJ + PNG files, deduplicating textures."""

    def __init__(self, out: Path):
        self.out = out
        (out / "meshes").mkdir(parents=True, exist_ok=True)
        (out / "textures").mkdir(parents=True, exist_ok=True)
        self.textures: dict[Path, str] = {}  # source image -> texture name
        self.asset_lines: list[str] = []
        self.n_mesh = 0

    def texture(self, src: Path) -> Optional[str]:
        if src in self.textures:
            return self.textures[src]
        if not src.is_file():
            return None
        from PIL import Image

        name = f"tex{len(self.textures)}"
        dst = self.out / "textures" / f"{name}.png"
        with Image.open(src) as im:
            im.convert("RGB").save(dst, compress_level=1)
        self.textures[src] = name
        self.asset_lines.append(f'<texture name="{name}" type="2d" file="{name}.png"/>')
        return name

    def material(self, tex: Optional[str], rgba) -> str:
        name = f"mat{self.n_mesh}"
        tex_attr = f' texture="{tex}"' if tex else ""
        self.asset_lines.append(
            f'<material name="{name}"{tex_attr} rgba="{_fmt(rgba)}" specular="{MATERIAL_SPECULAR}" shininess="0.1"/>'
        )
        return name

    def convert(self, vis: UrdfVisual, where: str) -> list[tuple[str, str]]:
        """-> [(mesh asset name, material name)] for one URDF mesh visual."""
        import trimesh

        obj = vis.filename
        groups: list[ObjGroup]
        mtl: dict[str, dict] = {}
        if obj.suffix.lower() == ".obj":
            groups = load_obj_groups(obj)
            mtl = _obj_materials(obj)
        else:
            try:
                m = trimesh.load(str(obj), force="mesh", process=False)
            except Exception as e:  # trimesh raises many types
                raise AssetError(f"{where}: cannot load mesh {obj}: {e}") from e
            color = None
            if getattr(m.visual, "kind", None) in ("face", "vertex"):
                color = np.asarray(m.visual.main_color, dtype=np.float64) / 255.0
            groups = [ObjGroup(None, np.asarray(m.vertices, float), None, np.asarray(m.faces, np.int64), color)]
        out = []
        for grp in groups:
            if len(grp.faces) == 0:
                continue
            verts = grp.verts * vis.scale
            faces = grp.faces
            uv, tex, rgba = None, None, np.array([0.7, 0.7, 0.7, 1.0])
            if vis.rgba is not None:
                rgba = vis.rgba
            if grp.color is not None:
                rgba = grp.color
            info = mtl.get(grp.material) if grp.material is not None else None
            if info is not None:
                rgba = np.array(list(info["Kd"]) + [info["d"]])
                if info["map_Kd"] is not None and grp.uv is not None:
                    tex = self.texture(info["map_Kd"])
                    if tex is not None:
                        uv = grp.uv
                        rgba = np.array([1.0, 1.0, 1.0, info["d"]])
            if len(verts) < 4:  # MuJoCo wants >= 4 vertices; an unused copy is harmless
                verts = np.vstack([verts, verts[:1] + 1e-9])
                uv = None if uv is None else np.vstack([uv, uv[:1]])
            # MuJoCo culls back faces; PartNet surfaces are often single planes seen from both
            # sides (Blender renders them double-sided). A reversed copy with its own vertices
            # (so normals do not cancel) makes them visible; part_meshes() drops the copy again.
            # The copy sits BACK_FACE_OFFSET behind (along the original normal) so that where two
            # coplanar surfaces of the asset overlap, the front-facing original wins the depth
            # test instead of z-fighting with the copy.
            mesh_name = f"m{self.n_mesh}{DOUBLE_SIDED_SUFFIX}"
            nv = len(verts)
            normals = trimesh.Trimesh(verts, faces, process=False).vertex_normals
            back = verts + BACK_FACE_OFFSET * np.asarray(normals)
            _write_obj(self.out / "meshes" / f"{mesh_name}.obj", np.vstack([verts, back]),
                       np.vstack([faces, faces[:, ::-1] + nv]), None if uv is None else np.vstack([uv, uv]))
            self.asset_lines.append(f'<mesh name="{mesh_name}" file="{mesh_name}.obj" inertia="shell"/>')
            mat = self.material(tex, rgba)
            self.n_mesh += 1
            out.append((mesh_name, mat))
        return out


def _urdf_cache_key(urdf: UrdfModel) -> str:
    h = hashlib.sha1()
    h.update(f"v{CONVERTER_VERSION}\n{urdf.path.resolve()}\n".encode())
    h.update(urdf.path.read_bytes())
    seen = set()
    for vis in urdf.links.values():
        for v in vis:
            if v.filename is not None and v.filename not in seen:
                seen.add(v.filename)
                st = v.filename.stat()
                h.update(f"{v.filename}:{st.st_size}:{st.st_mtime_ns}\n".encode())
    return h.hexdigest()[:16]


def urdf_to_mjcf(urdf_path: Path, out_root: Optional[Path] = None) -> Path:
    """Convert a URDF into an MJCF folder (cached); returns the path of its ``model.xml``.

    Bodies are named after links, joints after URDF joints; fixed joints become rigid nesting.
    Revolute -> hinge, prismatic -> slide (limited to the URDF range), continuous -> unlimited
    hinge; floating/planar joints are not supported (AssetError).
    """
    urdf = parse_urdf(Path(urdf_path))
    key = _urdf_cache_key(urdf)
    out_root = Path(out_root) if out_root is not None else cache_dir() / "urdf"
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", f"{urdf.path.parent.name}_{urdf.path.stem}")
    final = out_root / f"{safe}-{key}"
    if (final / "model.xml").is_file():
        return final / "model.xml"
    with atomic_output_dir(final) as tmp:
        conv = _MeshConverter(tmp)
        by_parent: dict[str, list[UrdfJoint]] = {}
        for j in urdf.joints:
            if j.type in ("floating", "planar"):
                raise AssetError(f"{urdf.path.name}: joint {j.name!r} has unsupported type {j.type!r}")
            by_parent.setdefault(j.parent, []).append(j)
        body_lines: list[str] = []

        def geoms_for(link: str, indent: str) -> None:
            for i, v in enumerate(urdf.links.get(link, [])):
                where = f"{urdf.path.name}: link {link!r} visual {i}"
                pos, quat = v.origin[:3, 3], matrix_to_quat(v.origin[:3, :3])
                common = f'pos="{_fmt(pos)}" quat="{_fmt(quat)}" contype="0" conaffinity="0" group="1"'
                if v.kind == "mesh":
                    for mesh, mat in conv.convert(v, where):
                        body_lines.append(f'{indent}<geom type="mesh" mesh="{mesh}" material="{mat}" {common}/>')
                else:
                    rgba = v.rgba if v.rgba is not None else np.array([0.7, 0.7, 0.7, 1.0])
                    if v.kind == "box":
                        size = v.size / 2
                    elif v.kind == "cylinder":
                        size = np.array([v.size[0], v.size[1] / 2])
                    else:
                        size = v.size[:1]
                    body_lines.append(
                        f'{indent}<geom type="{v.kind}" size="{_fmt(size)}" rgba="{_fmt(rgba)}" {common}/>'
                    )

        def body(joint: Optional[UrdfJoint], link: str, depth: int) -> None:
            ind = "  " * (depth + 2)
            if joint is None:
                body_lines.append(f"{ind}<body name={quoteattr(link)}>")
            else:
                T = joint.origin
                body_lines.append(
                    f'{ind}<body name={quoteattr(link)} pos="{_fmt(T[:3, 3])}" quat="{_fmt(matrix_to_quat(T[:3, :3]))}">'
                )
            body_lines.append(f'{ind}  <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>')
            movable = joint is not None and joint.type in ("revolute", "prismatic", "continuous")
            if movable and joint.type != "continuous":
                lo, hi = joint.lower, joint.upper
                if lo is None or hi is None:
                    raise AssetError(
                        f"{urdf.path.name}: {joint.type} joint {joint.name!r} has no <limit>; "
                        "MuJoCo would make it unlimited (add lower/upper or make it continuous)"
                    )
                movable = hi > lo  # a zero range is a locked joint: rigid, like a fixed one
            if movable:
                jt = "slide" if joint.type == "prismatic" else "hinge"
                if joint.type == "continuous":
                    lim = 'limited="false"'
                else:
                    lim = f'limited="true" range="{joint.lower:.17g} {joint.upper:.17g}"'
                body_lines.append(
                    f'{ind}  <joint name={quoteattr(joint.name)} type="{jt}" pos="0 0 0" axis="{_fmt(joint.axis)}" {lim}/>'
                )
            geoms_for(link, ind + "  ")
            for cj in by_parent.get(link, []):
                body(cj, cj.child, depth + 1)
            body_lines.append(f"{ind}</body>")

        body(None, urdf.root, 0)
        xml = "\n".join(
            [
                f"<mujoco model={quoteattr(urdf.name)}>",
                f"  <!-- converted from {urdf.path} by structuregs.capture.assets v{CONVERTER_VERSION} -->",
                '  <compiler angle="radian" meshdir="meshes" texturedir="textures" autolimits="false"/>',
                "  <asset>",
                *("    " + a for a in conv.asset_lines),
                "  </asset>",
                "  <worldbody>",
                *body_lines,
                "  </worldbody>",
                "</mujoco>",
                "",
            ]
        )
        (tmp / "model.xml").write_text(xml)
    return final / "model.xml"


# ----------------------------------------------------------------------------------------------
# Loaded asset: compiled MuJoCo model + articulation bookkeeping


@dataclass
class MovableJoint:
    """A hinge/slide joint of the compiled model. lower/upper in the asset's own joint units."""

    name: str
    type: str  # "revolute" | "prismatic"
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
    model: object  # mujoco.MjModel (with the capture camera and lights added)
    joints: list[MovableJoint]
    part_names: list[str]  # part 0 = "base", then one per movable joint
    body_part: np.ndarray  # [nbody] part index of each body (world -> 0)
    object_geom: np.ndarray  # [ngeom] bool: geoms that belong to the object (drawn, not planes)
    camera_id: int

    def joint(self, name: str) -> MovableJoint:
        for j in self.joints:
            if j.name == name:
                return j
        raise AssetError(f"{self.source}: unknown joint {name!r}; movable joints: {[j.name for j in self.joints]}")

    def geom_part(self) -> np.ndarray:  # [ngeom] part index (-1 = not object)
        part = self.body_part[np.asarray(self.model.geom_bodyid)]
        return np.where(self.object_geom, part, -1)


CAPTURE_CAMERA = "structuregs_capture"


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
            type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, dir=dv.tolist(), pos=(-3 * dv).tolist(),
            diffuse=[s, s, s], specular=[0.0, 0.0, 0.0], ambient=[0.0, 0.0, 0.0], castshadow=False,
        )


def _move_object(spec, offset: np.ndarray) -> None:
    """Translate everything the asset put into the world body (bodies, geoms, sites, frames)."""
    wb = spec.worldbody
    for el in list(wb.bodies) + list(wb.geoms) + list(wb.sites) + list(getattr(wb, "frames", [])):
        el.pos = (np.asarray(el.pos, float) + offset).tolist()


def load_asset(spec: str | Path, width: int = 800, height: int = 800, room=None,
               room_seed: int = 0) -> LoadedAsset:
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

    nbody = model.nbody
    joints: list[MovableJoint] = []
    body_joint: dict[int, int] = {}
    for jid in range(model.njnt):
        jt = int(model.jnt_type[jid])
        if jt not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
            continue
        kind = "revolute" if jt == mujoco.mjtJoint.mjJNT_HINGE else "prismatic"
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, jid) or f"joint{jid}"
        bid = int(model.jnt_bodyid[jid])
        bname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, bid) or f"body{bid}"
        limited = bool(model.jnt_limited[jid])
        if limited:
            lo, hi = (float(v) for v in model.jnt_range[jid])
        else:
            lo, hi = DEFAULT_HINGE_RANGE if kind == "revolute" else DEFAULT_SLIDE_RANGE
        joints.append(MovableJoint(name, kind, jid, int(model.jnt_qposadr[jid]), bid, bname, lo, hi, limited))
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
        if int(model.geom_type[g]) == mujoco.mjtGeom.mjGEOM_PLANE or model.geom_group[g] > 2 or model.geom_rgba[g, 3] == 0:
            object_geom[g] = False
        elif (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "").startswith(SCENE_PREFIX):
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
            if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_MESH, mid) or "").endswith(DOUBLE_SIDED_SUFFIX):
                vn, fn = vn // 2, fn // 2  # drop the reversed copy (see _MeshConverter.convert)
            v = np.asarray(m.mesh_vert[va:va + vn], dtype=np.float64)
            f = np.asarray(m.mesh_face[fa:fa + fn], dtype=np.int64)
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
