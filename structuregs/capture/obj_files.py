"""Wavefront OBJ + MTL files as MuJoCo can use them: one vertex/UV/face group per material
(MuJoCo takes one material per mesh), the MTL fields rendering needs (``map_Kd``, ``Kd``, ``d``),
and a plain OBJ writer."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from structuregs.errors import AssetError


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
            with contextlib.suppress(ValueError):
                cur["Kd"] = [float(v) for v in rest.split()[:3]]
        elif key == "d":
            with contextlib.suppress(ValueError, IndexError):
                cur["d"] = float(rest.split()[0])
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


def _write_obj(path: Path, verts: np.ndarray, faces: np.ndarray, uv: np.ndarray | None) -> None:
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

    material: str | None
    verts: np.ndarray  # [V, 3]
    uv: np.ndarray | None  # [V, 2] or None
    faces: np.ndarray  # [F, 3] indices into verts
    color: np.ndarray | None = None  # [4] RGBA, for non-OBJ meshes with colors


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
        c = np.asarray(
            [[(vi, ti if has_uv else 0) for vi, ti in t] for t in groups[key]], dtype=np.int64
        )  # [F, 3, 2]
        if c.size == 0:
            continue
        if c[..., 0].max() >= len(Va) or (has_uv and c[..., 1].max() >= len(VTa)):
            raise AssetError(f"mesh {path}: face index out of range")
        pairs, inv = np.unique(c.reshape(-1, 2), axis=0, return_inverse=True)
        out.append(
            ObjGroup(mat, Va[pairs[:, 0]], VTa[pairs[:, 1]] if has_uv else None, inv.reshape(-1, 3))
        )
    return out
