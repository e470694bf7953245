"""Point clouds as PLY files (``x y z`` and optional ``red green blue``): read with trimesh,
written as binary little-endian with double coordinates (trimesh's own export writes floats).
"""

from __future__ import annotations

from pathlib import Path
from typing import cast

import numpy as np

from structuregs.errors import CaptureError


def read_points_ply(path: Path | str) -> tuple[np.ndarray, np.ndarray | None]:
    """A PLY file's vertices -> (points [M, 3] float64, colors [M, 3] uint8 or None), read with
    trimesh (ASCII or binary; a mesh's faces are ignored; float colours in [0, 1] are scaled).
    Raises CaptureError naming the file when it is missing or not a readable PLY."""
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise CaptureError(f"point file not found: {path}")
    with open(path, "rb") as f:
        first = f.readline().strip()
    if first != b"ply":
        raise CaptureError(f"{path} is not a PLY file (first line {first[:20]!r}, expected 'ply')")
    try:
        # a PLY loads as a point cloud, or as a mesh when it has faces
        geom = cast(
            "trimesh.PointCloud | trimesh.Trimesh",
            trimesh.load(path, file_type="ply", process=False),
        )
    except Exception as e:  # trimesh's parser raises many kinds
        raise CaptureError(
            f"{path}: cannot read this PLY ({type(e).__name__}: {e}); expected vertices with "
            "x y z and optional red green blue"
        ) from e
    points = np.asarray(geom.vertices, dtype=np.float64).reshape(-1, 3)
    if isinstance(geom, trimesh.PointCloud):
        cols = geom.colors
    else:  # a mesh: its vertex colours, when it has some
        vis = geom.visual  # only ColorVisuals are of kind "vertex"
        cols = (
            vis.vertex_colors
            if isinstance(vis, trimesh.visual.ColorVisuals) and vis.kind == "vertex"
            else None
        )
    if cols is None or len(cols) != len(points) or len(points) == 0:
        return points, None
    return points, np.asarray(cols)[:, :3].astype(np.uint8)


def write_points_ply(
    path: Path | str, points: np.ndarray, colors: np.ndarray | None = None
) -> None:
    """points [M, 3] (written as double), colors [M, 3] uint8 or None -> binary little-endian PLY."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    fields = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    header = [
        "ply",
        "format binary_little_endian 1.0",
        f"element vertex {len(points)}",
        "property double x",
        "property double y",
        "property double z",
    ]
    if colors is not None:
        colors = np.asarray(colors, dtype=np.uint8).reshape(-1, 3)
        if len(colors) != len(points):
            raise ValueError(f"{len(colors)} colors for {len(points)} points")
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        header += ["property uchar red", "property uchar green", "property uchar blue"]
    header.append("end_header")
    arr = np.zeros(len(points), dtype=np.dtype(fields))
    arr["x"], arr["y"], arr["z"] = points.T
    if colors is not None:
        arr["red"], arr["green"], arr["blue"] = colors.T
    with open(path, "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        f.write(arr.tobytes())
