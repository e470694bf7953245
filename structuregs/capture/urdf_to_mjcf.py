"""URDF -> MJCF conversion into the cache, for rendering a URDF with MuJoCo (XML built with lxml)::

    <cache>/urdf/<name>-<key>/model.xml   per-link bodies and joints mirroring the URDF
                              meshes/     one OBJ per (visual, material), vertices in the visual frame
                              textures/   PNG textures (JPG converted: MuJoCo 4 reads PNG only)

trimesh drops PartNet textures unless it is given ``FilePathResolver(obj, allow_anywhere=True)``;
MuJoCo needs one material per mesh, so multi-material OBJs are split; visual-only meshes get
``contype=0 conaffinity=0`` and ``inertia="shell"`` (see docs/capture_format.md).
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path
from typing import cast

import numpy as np
from lxml import etree

from structuregs.capture.obj_files import ObjGroup, _obj_materials, _write_obj, load_obj_groups
from structuregs.capture.urdf_reader import UrdfJoint, UrdfModel, UrdfVisual, parse_urdf
from structuregs.errors import AssetError
from structuregs.geometry import matrix_to_quat
from structuregs.io_utils import atomic_output_dir, cache_dir

CONVERTER_VERSION = 8  # bump when the URDF -> MJCF conversion changes (invalidates the cache)
MATERIAL_SPECULAR = 0.05  # low: view-dependent highlights hurt photometric fitting
DOUBLE_SIDED_SUFFIX = "_2s"  # mesh assets whose second half of faces/vertices is a reversed copy
BACK_FACE_OFFSET = 5e-4  # asset units (PartNet objects are ~1-2 units): >> depth-buffer resolution


def _fmt(a) -> str:
    return " ".join(f"{float(x):.17g}" for x in np.ravel(a))


class _MeshConverter:
    """Splits visual meshes per material into MuJoCo-ready OBJ + PNG files, deduplicating
    textures, and declares each texture, mesh and material in the MJCF ``<asset>`` element."""

    def __init__(self, out: Path, asset):
        self.out = out
        (out / "meshes").mkdir(parents=True, exist_ok=True)
        (out / "textures").mkdir(parents=True, exist_ok=True)
        self.textures: dict[Path, str] = {}  # source image -> texture name
        self.asset = asset  # the <asset> element
        self.n_mesh = 0

    def texture(self, src: Path) -> str | None:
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
        etree.SubElement(self.asset, "texture", name=name, type="2d", file=f"{name}.png")
        return name

    def material(self, tex: str | None, rgba) -> str:
        name = f"mat{self.n_mesh}"
        attrs = {"name": name} | ({"texture": tex} if tex else {})
        attrs |= {"rgba": _fmt(rgba), "specular": f"{MATERIAL_SPECULAR}", "shininess": "0.1"}
        etree.SubElement(self.asset, "material", attrs)
        return name

    def convert(self, vis: UrdfVisual, where: str) -> list[tuple[str, str]]:
        """-> [(mesh asset name, material name)] for one URDF mesh visual."""
        import trimesh

        obj = vis.filename
        assert obj is not None  # a mesh visual names its file
        groups: list[ObjGroup]
        mtl: dict[str, dict] = {}
        if obj.suffix.lower() == ".obj":
            groups = load_obj_groups(obj)
            mtl = _obj_materials(obj)
        else:
            try:
                m = cast("trimesh.Trimesh", trimesh.load(str(obj), force="mesh", process=False))
            except Exception as e:  # trimesh raises many types
                raise AssetError(f"{where}: cannot load mesh {obj}: {e}") from e
            color = None
            if getattr(m.visual, "kind", None) in ("face", "vertex"):  # ColorVisuals only
                vis_c = cast("trimesh.visual.ColorVisuals", m.visual)
                color = np.asarray(vis_c.main_color, dtype=np.float64) / 255.0
            groups = [
                ObjGroup(
                    None, np.asarray(m.vertices, float), None, np.asarray(m.faces, np.int64), color
                )
            ]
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
            _write_obj(
                self.out / "meshes" / f"{mesh_name}.obj",
                np.vstack([verts, back]),
                np.vstack([faces, faces[:, ::-1] + nv]),
                None if uv is None else np.vstack([uv, uv]),
            )
            etree.SubElement(
                self.asset, "mesh", name=mesh_name, file=f"{mesh_name}.obj", inertia="shell"
            )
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


class _BodyTree:
    """Writes the URDF's link tree as nested MJCF bodies, with visual-only geoms."""

    def __init__(self, urdf: UrdfModel, meshes: _MeshConverter):
        self.urdf, self.meshes = urdf, meshes
        self.children: dict[str, list[UrdfJoint]] = {}
        for j in urdf.joints:
            if j.type in ("floating", "planar"):
                raise AssetError(
                    f"{urdf.path.name}: joint {j.name!r} has unsupported type {j.type!r}"
                )
            self.children.setdefault(j.parent, []).append(j)

    def body(self, parent, joint: UrdfJoint | None, link: str) -> None:
        """``<body>`` for ``link`` (placed by ``joint``; the root when None) and its subtree."""
        attrs = {"name": link}
        if joint is not None:
            T = joint.origin
            attrs |= {"pos": _fmt(T[:3, 3]), "quat": _fmt(matrix_to_quat(T[:3, :3]))}
        el = etree.SubElement(parent, "body", attrs)
        etree.SubElement(el, "inertial", pos="0 0 0", mass="1", diaginertia="0.01 0.01 0.01")
        if joint is not None and self._movable(joint):
            self._joint(el, joint)
        self._geoms(el, link)
        for child in self.children.get(link, []):
            self.body(el, child, child.child)

    def _movable(self, joint: UrdfJoint) -> bool:
        if joint.type == "continuous":
            return True
        if joint.type not in ("revolute", "prismatic"):
            return False
        if joint.lower is None or joint.upper is None:
            raise AssetError(
                f"{self.urdf.path.name}: {joint.type} joint {joint.name!r} has no <limit>; "
                "MuJoCo would make it unlimited (add lower/upper or make it continuous)"
            )
        return joint.upper > joint.lower  # a zero range is a locked joint: rigid, like a fixed one

    @staticmethod
    def _joint(body, joint: UrdfJoint) -> None:
        attrs = {
            "name": joint.name,
            "type": "slide" if joint.type == "prismatic" else "hinge",
            "pos": "0 0 0",
            "axis": _fmt(joint.axis),
        }
        if joint.type == "continuous":
            attrs["limited"] = "false"
        else:
            attrs |= {"limited": "true", "range": f"{joint.lower:.17g} {joint.upper:.17g}"}
        etree.SubElement(body, "joint", attrs)

    def _geoms(self, body, link: str) -> None:
        for i, v in enumerate(self.urdf.links.get(link, [])):
            where = f"{self.urdf.path.name}: link {link!r} visual {i}"
            pose = {"pos": _fmt(v.origin[:3, 3]), "quat": _fmt(matrix_to_quat(v.origin[:3, :3]))}
            visual_only = {"contype": "0", "conaffinity": "0", "group": "1"}
            if v.kind == "mesh":
                for mesh, mat in self.meshes.convert(v, where):
                    shape = {"type": "mesh", "mesh": mesh, "material": mat}
                    etree.SubElement(body, "geom", shape | pose | visual_only)
                continue
            rgba = v.rgba if v.rgba is not None else np.array([0.7, 0.7, 0.7, 1.0])
            if v.kind == "box":
                size = v.size / 2
            elif v.kind == "cylinder":
                size = np.array([v.size[0], v.size[1] / 2])
            else:
                size = v.size[:1]
            shape = {"type": v.kind, "size": _fmt(size), "rgba": _fmt(rgba)}
            etree.SubElement(body, "geom", shape | pose | visual_only)


def urdf_to_mjcf(urdf_path: Path, out_root: Path | None = None) -> Path:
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
        root = etree.Element("mujoco", model=urdf.name)
        root.append(
            etree.Comment(
                f" converted from {urdf.path} by structuregs.capture.assets v{CONVERTER_VERSION} "
            )
        )
        etree.SubElement(
            root,
            "compiler",
            angle="radian",
            meshdir="meshes",
            texturedir="textures",
            autolimits="false",
        )
        tree = _BodyTree(urdf, _MeshConverter(tmp, etree.SubElement(root, "asset")))
        tree.body(etree.SubElement(root, "worldbody"), None, urdf.root)
        (tmp / "model.xml").write_bytes(etree.tostring(root, pretty_print=True, encoding="utf-8"))
    return final / "model.xml"
