"""Write and read the mesh stage's folder.

mesh/
  meshes.json     {"version", "frame", "units", "config", "parts": [{"name", "file", "faces",
                   "vertices", "watertight", "volume", "area", ...extraction stats}]}
  <part>.ply      one mesh per part (binary PLY with vertex colors; or .obj), world frame,
                  state 0; file names are the part names made filesystem-safe
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from structuregs.errors import StructureGSError
from structuregs.io_utils import read_json, write_json
from structuregs.run_layout import MESH_INDEX_FILE

if TYPE_CHECKING:
    import trimesh

MESHES_FORMAT_VERSION = 1
_SAFE = re.compile(r"[^A-Za-z0-9_.-]+")


def _safe_stem(name: str) -> str:
    stem = _SAFE.sub("_", name).strip("._") or "part"
    return stem


def write_part_meshes(
    meshes: Mapping[str, trimesh.Trimesh],
    out_dir: Path | str,
    fmt: str = "ply",
    config: dict | None = None,
) -> Path:
    """Write one mesh file per part and ``meshes.json`` into ``out_dir`` (created); returns it."""
    if fmt not in ("ply", "obj"):
        raise StructureGSError(f"mesh format must be 'ply' or 'obj', got {fmt!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    used: set[str] = set()
    records = []
    for name in meshes:
        mesh = meshes[name]
        stem, k = _safe_stem(name), 1
        while stem.lower() in used:
            k += 1
            stem = f"{_safe_stem(name)}_{k}"
        used.add(stem.lower())
        fname = f"{stem}.{fmt}"
        mesh.export(out / fname)
        stats = dict(mesh.metadata.get("structuregs", {}))
        stats.update(
            {
                "name": name,
                "file": fname,
                "faces": len(mesh.faces),
                "vertices": len(mesh.vertices),
                "watertight": bool(mesh.is_watertight),
                "area": float(mesh.area),
                "volume": float(mesh.volume) if mesh.is_watertight else None,
            }
        )
        records.append(stats)
    write_json(
        out / MESH_INDEX_FILE,
        {
            "version": MESHES_FORMAT_VERSION,
            "frame": "world, state 0",
            "units": "m",
            "config": config,
            "parts": records,
        },
    )
    return out


def read_part_meshes(mesh_dir: Path | str) -> dict:
    """Part name -> trimesh.Trimesh from a folder written by ``write_part_meshes``."""
    import trimesh

    d = Path(mesh_dir)
    data = read_json(d / MESH_INDEX_FILE, what="mesh index")
    out = {}
    for r in data.get("parts", []):
        f = d / r["file"]
        if not f.is_file():
            raise StructureGSError(
                f"mesh of part {r['name']!r} listed in {d / MESH_INDEX_FILE} not found: {f}"
            )
        out[r["name"]] = trimesh.load(f, force="mesh", process=False)
    return out
