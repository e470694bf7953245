"""Per-part meshes by TSDF fusion of depth and color rendered from each part's Gaussians.

For one part (docs/post_processing.md):

1. Render that part's Gaussians alone ("RGB+ED") at every training camera of state 0 and,
   optionally, at every state-1 camera mapped into the part's state-0 frame (viewmat V1 @ T1),
   which fills what state 0 hides (the inside of an opened drawer, the back of a door).
2. Fuse into an open3d ``UniformTSDFVolume`` laid in the part's oriented box (padded): pixels
   with alpha >= ``alpha_threshold`` give their expected depth; the others are background and get
   a depth beyond the box, which carves the free space in front of it. Where the capture has
   depth maps, pixels whose measured depth agrees with the part's render integrate the
   measured depth instead.
3. Close the field: voxels that no integrated pixel reached but that lie in front of a view's
   front depth (the soft minimum of a pixel's blended depths; ``carve_front``) are empty, so a
   drawer's inside seen through Gaussians spread in depth is not filled; the other voxels that
   no view ever updated (occluded in every view or never seen, e.g. the underside of an object
   shot from above) are solid inside the part's box and empty outside it; a one-voxel empty border makes the zero level set closed, so marching cubes (scikit-image,
   Lewiner) gives a watertight surface.
4. Cleanup: keep the connected components whose area is at least ``min_component_fraction`` of
   the largest one (floaters go), optional Taubin smoothing, quadric decimation to
   ``face_budget`` (open3d), vertex colors from the fused color volume. A decimated mesh that lost
   watertightness is repaired or, failing that, replaced by a lighter decimation.

Everything is in the world frame at state 0, meters.

Where the steps live: settings and presets in :mod:`structuregs.mesh.config`, rendering in
:mod:`structuregs.mesh.part_render`, fusion in :mod:`structuregs.mesh.fusion`, the surface and
its cleanup in :mod:`structuregs.mesh.surface`; this module runs them per part and keeps their
public names importable.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from structuregs.capture.types import Camera
from structuregs.mesh.cameras import scaled_camera, state1_camera_in_state0
from structuregs.mesh.config import MESH_PRESETS, MeshConfig, MeshExtractionError, mesh_preset
from structuregs.mesh.fusion import fuse_views
from structuregs.mesh.part_render import RenderedView, RenderFn, render_part_views
from structuregs.mesh.surface import _decimate, _from_o3d, _keep_main_components, _surface, _to_o3d
from structuregs.model.types import FitResult, FittedPart, OrientedBox

__all__ = [
    "MESH_PRESETS",
    "MeshConfig",
    "MeshExtractionError",
    "RenderFn",
    "RenderedView",
    "extract_part_meshes",
    "fuse_views",
    "mesh_from_views",
    "mesh_preset",
    "part_cameras",
    "render_part_views",
]

_DEFAULT_CONFIG = MeshConfig()


def mesh_from_views(
    views: Sequence[RenderedView],
    box: OrientedBox,
    cfg: MeshConfig = _DEFAULT_CONFIG,
    part: str = "part",
    observed: Sequence[tuple[Camera, np.ndarray]] | None = None,
):
    """TSDF-fuse rendered views of one part (any depth source) into a cleaned trimesh;
    ``observed`` (camera in the part's state-0 frame, measured z-depth map) carves the space
    those depth maps see empty."""
    field, colors, seen, grid = fuse_views(views, box, cfg, part, observed)
    mesh = _surface(field, colors, seen, grid, part)
    mesh, kept, dropped = _keep_main_components(mesh, cfg.min_component_fraction)
    if cfg.smooth_iterations > 0:
        import open3d as o3d  # noqa: F401

        mesh = _from_o3d(
            _to_o3d(mesh).filter_smooth_taubin(number_of_iterations=cfg.smooth_iterations)
        )
    raw_faces = len(mesh.faces)
    mesh = _decimate(mesh, cfg.face_budget)
    if not mesh.is_watertight:
        import trimesh

        trimesh.repair.fill_holes(mesh)
    mesh.metadata["structuregs"] = {
        "part": part,
        "voxel_size": grid.voxel,
        "resolution": grid.resolution,
        "sdf_trunc": grid.trunc,
        "views": len(views),
        "components_kept": kept,
        "components_dropped": dropped,
        "faces_before_decimation": raw_faces,
        "faces": len(mesh.faces),
        "vertices": len(mesh.vertices),
        "watertight": bool(mesh.is_watertight),
        "volume": float(mesh.volume) if mesh.is_watertight else None,
        "area": float(mesh.area),
    }
    return mesh


def _picked(n_cams: int, cfg: MeshConfig) -> list[int]:
    """Indices of the cameras of one state that fusion uses: at most ``max_views_per_state``,
    evenly spaced in the capture's order."""
    n = cfg.max_views_per_state
    if n <= 0 or n_cams <= n:
        return list(range(n_cams))
    return [int(i) for i in np.linspace(0, n_cams - 1, n).round().astype(int)]


def _view_sources(
    n0: int, n1: int, cfg: MeshConfig
) -> list[tuple[int, int]]:  # (state, camera index) per fused view
    out = [(0, i) for i in _picked(n0, cfg)]
    if cfg.use_state1 and n1:
        out += [(1, i) for i in _picked(n1, cfg)]
    return out


def part_cameras(
    part: FittedPart,
    cameras_state0: Sequence[Camera],
    cameras_state1: Sequence[Camera] | None,
    cfg: MeshConfig,
) -> list[Camera]:
    """The cameras that see ``part`` in its state-0 frame (state-1 ones mapped through T1)."""
    cams1 = cameras_state1 or ()
    out = []
    for state, i in _view_sources(len(cameras_state0), len(cams1), cfg):
        c = cameras_state0[i] if state == 0 else state1_camera_in_state0(cams1[i], part.motion)
        out.append(scaled_camera(c, cfg.max_image_size))
    return out


def resample_depth(depth: np.ndarray, width: int, height: int) -> np.ndarray:
    """A z-depth map at another resolution of the same camera (nearest pixel center; unknown
    pixels, 0 or non-finite, stay 0): [h, w] -> [height, width]."""
    d = np.asarray(depth, dtype=np.float64)
    d = np.where(np.isfinite(d) & (d > 0), d, 0.0)
    if d.shape == (height, width):
        return d
    rows = np.minimum(((np.arange(height) + 0.5) * d.shape[0] / height).astype(int), d.shape[0] - 1)
    cols = np.minimum(((np.arange(width) + 0.5) * d.shape[1] / width).astype(int), d.shape[1] - 1)
    return d[rows[:, None], cols[None, :]]


def extract_part_meshes(
    fit: FitResult,
    cameras_state0: Sequence[Camera],
    cameras_state1: Sequence[Camera] | None = None,
    cfg: MeshConfig = _DEFAULT_CONFIG,
    *,
    render_fn: RenderFn | None = None,
    parts: Sequence[str] | None = None,
    workers: int | None = None,
    depth_state0: Sequence[np.ndarray | None] | None = None,
    depth_state1: Sequence[np.ndarray | None] | None = None,
) -> dict:
    """One watertight (where possible), decimated, vertex-colored mesh per part.

    Returns part name -> trimesh.Trimesh in the world frame at state 0. ``render_fn`` replaces
    the rasterizer (tests, other depth sources); ``parts`` restricts to some part names;
    ``workers``: parts fused at once (default: the cores given to this run,
    ``structuregs.batch.cores.cores_given``). ``depth_state0`` / ``depth_state1``: the
    capture's measured depth maps, one per camera of that state (None where a view has none):
    the space they see empty is empty in every part (state-1 maps through each part's T1), and
    with ``cfg.use_measured_depth`` a fused view's pixels that see the part's own surface
    integrate the measured depth (``fusion._with_measured``).
    """
    if not cameras_state0:
        raise MeshExtractionError(
            "no state-0 cameras given: TSDF fusion needs the training cameras"
        )
    from structuregs.batch.cores import parallel_map

    render_fn = render_fn or render_part_views
    selected = [p for p in fit.parts if parts is None or p.name in parts]
    for part in selected:
        g = part.gaussians
        if g is None or len(g) == 0:
            raise MeshExtractionError(
                f"part {part.name!r} has no Gaussians; load the fit with its gaussians/part_{part.id}.ply"
            )

    sources = _view_sources(len(cameras_state0), len(cameras_state1 or ()), cfg)

    def one(part: FittedPart):
        assert part.gaussians is not None  # checked above
        views = render_fn(
            part.gaussians, part_cameras(part, cameras_state0, cameras_state1, cfg), cfg
        )
        if cfg.use_measured_depth:
            maps = (depth_state0 or (), depth_state1 or ())
            for v, (state, i) in zip(views, sources):
                d = maps[state][i] if i < len(maps[state]) else None
                if d is not None:
                    v.measured_depth = resample_depth(d, v.camera.width, v.camera.height)
        return mesh_from_views(views, part.box, cfg, part.name, observed_depth(part))

    def observed_depth(part: FittedPart) -> list[tuple[Camera, np.ndarray]]:
        out = [(c, d) for c, d in zip(cameras_state0, depth_state0 or ()) if d is not None]
        if cameras_state1:
            out += [
                (state1_camera_in_state0(c, part.motion), d)
                for c, d in zip(cameras_state1, depth_state1 or ())
                if d is not None
            ]
        return out

    # parts are independent: fuse them side by side, within the cores given to this run
    meshes = parallel_map(one, selected, workers)
    return {part.name: mesh for part, mesh in zip(selected, meshes)}
