"""Mesh files of an asset: one OBJ per visual mesh and per collision hull under ``meshes/``.

Basenames are unique across the asset (MuJoCo names mesh assets by basename). Every visual OBJ
has an MTL with its (mean) diffuse color; OBJs keep vertex colors (``v x y z r g b``) or UVs
with a PNG texture in the MTL (MuJoCo reads PNG, not JPG); identical textures are written once. Floats have fixed precision, so the files are
byte-identical for the same asset.
"""

from __future__ import annotations

import hashlib
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from exporters.asset import ArticulatedAsset
from exporters.inertia import fmt

MESH_DIR = "meshes"
OBJ_DIGITS = 9
COLOR_DIGITS = 4


@dataclass
class VisualFile:
    file: str  # basename under meshes/
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)
    texture: str | None = None  # PNG basename under meshes/
    mtl: str | None = None
    # MuJoCo ignores OBJ vertex colors: a vertex-colored mesh is also written split into a few
    # single-color pieces, (file, rgba) each, which model.xml uses instead of ``file``.
    color_parts: list[tuple[str, tuple[float, float, float, float]]] = field(default_factory=list)


@dataclass
class LinkFiles:
    visuals: list[VisualFile] = field(default_factory=list)
    collisions: list[str] = field(default_factory=list)


def _rgba(c: np.ndarray) -> tuple[float, float, float, float]:
    c = np.asarray(c, float).reshape(-1)[:4] / 255.0
    if c.size == 3:
        c = np.append(c, 1.0)
    return tuple(float(fmt(x, COLOR_DIGITS)) for x in c)  # type: ignore[return-value]


def _texture_png(image) -> bytes:
    from PIL import Image

    img = image if isinstance(image, Image.Image) else Image.fromarray(np.asarray(image))
    if img.mode not in ("RGB", "RGBA"):
        img = img.convert("RGBA" if "A" in img.mode else "RGB")
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=False, compress_level=6)
    return buf.getvalue()


def obj_text(
    mesh: trimesh.Trimesh,
    vertex_colors: np.ndarray | None = None,
    uv: np.ndarray | None = None,
    mtl: str | None = None,
    material: str | None = None,
) -> str:
    """OBJ text with fixed precision; ``vertex_colors`` [V, 3] in 0..1, ``uv`` [V, 2]."""
    lines = ["# written by structuregs exporters"]
    if mtl:
        lines.append(f"mtllib {mtl}")
    v = np.asarray(mesh.vertices, float)
    if vertex_colors is not None:
        for p, c in zip(v, vertex_colors):
            lines.append(
                "v "
                + " ".join(fmt(x, OBJ_DIGITS) for x in p)
                + " "
                + " ".join(fmt(x, COLOR_DIGITS) for x in c)
            )
    else:
        lines.extend("v " + " ".join(fmt(x, OBJ_DIGITS) for x in p) for p in v)
    if uv is not None:
        lines.extend("vt " + " ".join(fmt(x, OBJ_DIGITS) for x in t) for t in uv)
    if material:
        lines.append(f"usemtl {material}")
    f = np.asarray(mesh.faces, np.int64) + 1
    if uv is not None:
        lines.extend(f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in f)
    else:
        lines.extend(f"f {a} {b} {c}" for a, b, c in f)
    return "\n".join(lines) + "\n"


# A planar visual mesh (glass pane, label) has zero volume, and MuJoCo's URDF import cannot be
# told inertia="shell": such meshes are written as two layers this far apart (m), which also
# makes them visible from both sides.
FLAT_LAYER_GAP = 1e-5


def _thicken_if_flat(mesh: trimesh.Trimesh, uv, colors):
    v = np.asarray(mesh.vertices, float)
    sv = np.linalg.svd(v - v.mean(0), compute_uv=False) if len(v) >= 3 else np.zeros(3)
    if len(sv) == 3 and sv[2] > 1e-7 * max(sv[0], 1e-300):
        return mesh, uv, colors
    if len(sv) == 3 and sv[1] <= 1e-7 * max(sv[0], 1e-300):
        return mesh, uv, colors  # a line: nothing to draw either way
    normal = np.linalg.svd(v - v.mean(0))[2][2]
    n = len(v)
    faces = np.asarray(mesh.faces, np.int64)
    thick = trimesh.Trimesh(
        np.concatenate([v, v - FLAT_LAYER_GAP * normal]),
        np.concatenate([faces, faces[:, ::-1] + n]),
        process=False,
    )
    uv2 = None if uv is None else np.concatenate([uv, uv])
    c2 = None if colors is None else np.concatenate([colors, colors])
    return thick, uv2, c2


# Colors per vertex-colored mesh in model.xml; more pieces look better and load slower.
MJCF_COLOR_PARTS = 8
# Below this spread (0..1 RGB std) a mesh is one color and is not split.
COLOR_SPREAD = 2.0 / 255.0


def _color_parts(mesh: trimesh.Trimesh, vertex_colors: np.ndarray, k: int = MJCF_COLOR_PARTS):
    """Faces grouped into <= k colors (seeded k-means): [(sub-mesh, rgba)], or [] if uniform."""
    from scipy.cluster.vq import kmeans2

    faces = np.asarray(mesh.faces, np.int64)
    face_rgb = vertex_colors[faces][:, :, :3].mean(1)  # [F, 3] in 0..1
    if len(faces) < 2 * k or float(face_rgb.std(0).max()) < COLOR_SPREAD:
        return []
    quantized = np.round(face_rgb * 255.0)
    distinct, labels = np.unique(quantized, axis=0, return_inverse=True)
    labels = labels.reshape(-1)
    if len(distinct) > k:
        import warnings

        with warnings.catch_warnings():  # empty-cluster notices; the seed keeps it reproducible
            warnings.simplefilter("ignore")
            _, labels = kmeans2(face_rgb, k, minit="++", seed=np.random.default_rng(0))
    parts = []
    for c in range(int(labels.max()) + 1):
        idx = np.flatnonzero(labels == c)
        if len(idx) == 0:
            continue
        used, inverse = np.unique(faces[idx].ravel(), return_inverse=True)
        sub = trimesh.Trimesh(
            np.asarray(mesh.vertices)[used], inverse.reshape(-1, 3), process=False
        )
        rgb = face_rgb[idx].mean(0)
        parts.append((sub, tuple(float(fmt(x, COLOR_DIGITS)) for x in (*rgb, 1.0))))
    return parts


def _mtl(name: str, rgba) -> str:
    r, g, b, a = rgba
    return f"newmtl {name}\nKd {fmt(r, 4)} {fmt(g, 4)} {fmt(b, 4)}\nd {fmt(a, 4)}\n"


def write_mesh_files(asset: ArticulatedAsset, out_dir: Path) -> dict[str, LinkFiles]:
    """Write ``out_dir/meshes/*`` for every link; returns the file names per link."""
    mesh_dir = out_dir / MESH_DIR
    mesh_dir.mkdir(parents=True, exist_ok=True)
    textures: dict[str, str] = {}  # png sha -> basename
    layout: dict[str, LinkFiles] = {}
    for link in asset.links:
        files = LinkFiles()
        for i, mesh in enumerate(link.visuals):
            base = f"{link.name}_visual_{i}"
            entry = VisualFile(file=f"{base}.obj")
            vis = mesh.visual
            colors = uv = None
            mtl_text = None
            if isinstance(vis, trimesh.visual.TextureVisuals):
                mat = vis.material
                image = getattr(mat, "image", None)
                main = getattr(mat, "main_color", None)
                if main is not None:
                    entry.rgba = _rgba(main)
                if image is not None and vis.uv is not None and len(vis.uv) == len(mesh.vertices):
                    # Named by a hash of the pixels; each distinct texture is encoded once.
                    raw = hashlib.sha256()
                    if not hasattr(image, "tobytes") or not hasattr(image, "mode"):
                        from PIL import Image

                        image = Image.fromarray(np.asarray(image))
                    raw.update(f"{image.mode} {image.size}".encode())
                    raw.update(image.tobytes())
                    sha = raw.hexdigest()[:12]
                    if sha not in textures:
                        textures[sha] = f"texture_{sha}.png"
                        (mesh_dir / textures[sha]).write_bytes(_texture_png(image))
                    entry.texture = textures[sha]
                    entry.mtl = f"{base}.mtl"
                    uv = np.asarray(vis.uv, float)
                    r, g, b, a = entry.rgba
                    mtl_text = (
                        f"newmtl {base}\nKd {fmt(r, 4)} {fmt(g, 4)} {fmt(b, 4)}\n"
                        f"d {fmt(a, 4)}\nmap_Kd {entry.texture}\n"
                    )
            elif isinstance(vis, trimesh.visual.ColorVisuals) and vis.defined:
                vc = np.asarray(vis.vertex_colors, float)[:, :4]
                colors = vc[:, :3] / 255.0
                entry.rgba = _rgba(np.append(vc[:, :3].mean(0), vc[:, 3].mean()))
            if colors is not None:
                for k, (sub, rgba) in enumerate(_color_parts(mesh, colors)):
                    sub, _, _ = _thicken_if_flat(sub, None, None)
                    part = f"{base}_c{k}"
                    (mesh_dir / f"{part}.obj").write_text(
                        obj_text(sub, mtl=f"{part}.mtl", material=part)
                    )
                    (mesh_dir / f"{part}.mtl").write_text(_mtl(part, rgba))
                    entry.color_parts.append((f"{part}.obj", rgba))
            if mtl_text is None and not entry.color_parts:
                # every loader reads an MTL's diffuse color (SAPIEN and ManiSkill crash on URDF
                # <material> colors without a render device, MuJoCo ignores vertex colors). A
                # mesh of several colors is referenced by its single-color pieces instead, and
                # keeps its vertex colors without a material (trimesh drops them for one)
                entry.mtl = f"{base}.mtl"
                mtl_text = _mtl(base, entry.rgba)
            mesh, uv, colors = _thicken_if_flat(mesh, uv, colors)
            text = obj_text(mesh, colors, uv, entry.mtl, base if entry.mtl else None)
            (mesh_dir / entry.file).write_text(text)
            if mtl_text:
                assert entry.mtl is not None  # set with mtl_text
                (mesh_dir / entry.mtl).write_text(mtl_text)
            files.visuals.append(entry)
        for i, hull in enumerate(link.collisions):
            name = f"{link.name}_collision_{i}.obj"
            (mesh_dir / name).write_text(obj_text(hull))
            files.collisions.append(name)
        layout[link.name] = files
    return layout
