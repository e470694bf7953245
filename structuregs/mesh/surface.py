"""The surface of a fused TSDF field (marching cubes, vertex colours) and its cleanup: floaters
dropped, open3d conversions for smoothing, quadric decimation that keeps the mesh closed."""

from __future__ import annotations

import numpy as np

from structuregs.errors import MissingDependencyError
from structuregs.mesh.config import MeshExtractionError
from structuregs.mesh.fusion import _Grid


def _fill_colors(colors: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Give unknown voxels the color of the nearest known one (unseen faces stay plausible)."""
    from scipy.ndimage import distance_transform_edt

    if known.all() or not known.any():
        return colors
    _, ind = distance_transform_edt(~known, return_indices=True)
    return colors[ind[0], ind[1], ind[2]]


def _surface(field: np.ndarray, colors: np.ndarray, seen: np.ndarray, grid: _Grid, part: str):
    import trimesh

    try:
        from skimage.measure import marching_cubes
    except ImportError as e:  # pragma: no cover - environment
        raise MissingDependencyError(
            f"scikit-image is needed for marching cubes ({e}); pip install scikit-image"
        ) from e

    if field.min() >= 0 or field.max() <= 0:
        raise MeshExtractionError(
            f"part {part!r}: the fused TSDF has no surface (all empty or all solid)"
        )
    # no voxel exactly on the level: ties make coincident vertices that, once merged, pinch
    # the surface into non-manifold edges
    field = np.where(field == 0.0, 1e-6, field)
    verts, faces, _, _ = marching_cubes(
        field, level=0.0, spacing=(grid.voxel,) * 3, allow_degenerate=False
    )
    # padded index i -> voxel center (i - 1 + 0.5) * voxel + origin (grid/box frame)
    local = verts + grid.origin + (0.5 - 1.0) * grid.voxel
    world = grid.to_world(local)
    col = _fill_colors(colors, seen)
    vi = np.clip(np.rint(verts / grid.voxel).astype(int), 0, np.array(field.shape) - 1)
    vc = col[vi[:, 0], vi[:, 1], vi[:, 2]]
    # process=False: marching cubes already shares vertices; merging by position would glue
    # sheets that only touch (two cubes meeting at an edge) into non-manifold edges
    mesh = trimesh.Trimesh(
        world, faces, vertex_colors=(np.clip(vc, 0, 1) * 255).astype(np.uint8), process=False
    )
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def _keep_main_components(mesh, min_fraction: float):
    import trimesh

    parts = mesh.split(only_watertight=False)
    if len(parts) <= 1:
        return mesh, 1, 0
    areas = np.array([p.area for p in parts])
    keep = [p for p, a in zip(parts, areas) if a >= min_fraction * areas.max()]
    return trimesh.util.concatenate(keep), len(keep), len(parts) - len(keep)


def _to_o3d(mesh):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.asarray(mesh.vertices, float)),
        o3d.utility.Vector3iVector(np.asarray(mesh.faces, np.int32)),
    )
    vc = np.asarray(mesh.visual.vertex_colors)[:, :3] / 255.0
    m.vertex_colors = o3d.utility.Vector3dVector(vc)
    return m


def _from_o3d(m):
    import trimesh

    vc = (np.clip(np.asarray(m.vertex_colors), 0, 1) * 255).astype(np.uint8)
    out = trimesh.Trimesh(
        np.asarray(m.vertices),
        np.asarray(m.triangles),
        vertex_colors=vc if len(vc) else None,
        process=False,  # keep open3d's vertex sharing (see _surface)
    )
    out.remove_unreferenced_vertices()
    return out


def _decimate(mesh, budget: int):
    """Quadric decimation to ``budget`` faces keeping watertightness when the input had it."""
    import trimesh

    if budget <= 0 or len(mesh.faces) <= budget:
        return mesh
    target: float = budget
    for _ in range(4):
        dec = _from_o3d(
            _to_o3d(mesh).simplify_quadric_decimation(target_number_of_triangles=int(target))
        )
        if not mesh.is_watertight or dec.is_watertight:
            return dec
        trimesh.repair.fill_holes(dec)
        if dec.is_watertight:
            return dec
        target *= 1.5  # gentler decimation until it stays closed
        if target >= len(mesh.faces):
            break
    return mesh
