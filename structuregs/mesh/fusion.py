"""TSDF fusion of one part's rendered views in a voxel grid laid in the part's box (open3d), and
the closing of the field: never-seen voxels are solid inside the box and empty outside it."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from structuregs.capture.types import Camera
from structuregs.errors import MissingDependencyError
from structuregs.mesh.config import MeshConfig, MeshExtractionError
from structuregs.mesh.part_render import RenderedView
from structuregs.model.types import OrientedBox


@dataclass
class _Grid:
    """Cubic voxel grid in the part's box frame: local = R^T (world - center)."""

    box: OrientedBox
    origin: np.ndarray  # [3] local coordinates of the grid corner
    voxel: float
    resolution: int
    trunc: float

    def to_world(self, local: np.ndarray) -> np.ndarray:  # [N, 3] -> [N, 3]
        return local @ np.asarray(self.box.rotation, float).T + np.asarray(self.box.center, float)

    def box_to_world(self) -> np.ndarray:  # [4, 4]: grid frame (origin at corner) -> world
        M = np.eye(4)
        R = np.asarray(self.box.rotation, float)
        M[:3, :3] = R
        M[:3, 3] = np.asarray(self.box.center, float) + R @ self.origin
        return M


def _make_grid(box: OrientedBox, cfg: MeshConfig) -> _Grid:
    h = np.asarray(box.half_extents, float)
    if not (np.isfinite(h).all() and (h > 0).all()):
        raise MeshExtractionError(f"part box has invalid half extents {h.tolist()}")
    longest = 2 * float(h.max())
    voxel = max(cfg.voxel_fraction * longest, cfg.min_voxel_size)
    trunc = cfg.sdf_trunc_voxels * voxel
    half = float(h.max()) + cfg.box_pad * longest + trunc + 2 * voxel
    res = math.ceil(2 * half / voxel)
    if res > cfg.max_resolution:
        res = cfg.max_resolution
        voxel = 2 * half / res
        trunc = cfg.sdf_trunc_voxels * voxel
    length = res * voxel
    return _Grid(box=box, origin=-np.full(3, length / 2), voxel=voxel, resolution=res, trunc=trunc)


def _far_depth(cam: Camera, grid: _Grid) -> float:
    """A depth beyond every voxel of the grid from this camera (background pixels carve)."""
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    local = grid.origin + corners * grid.resolution * grid.voxel
    z = (grid.to_world(local) @ cam.viewmat[:3, :3].T + cam.viewmat[:3, 3])[:, 2]
    return float(z.max() + 2 * grid.trunc + grid.voxel)


def _background(fg: np.ndarray, close_px: int) -> np.ndarray:
    """Pixels taken as background (they carve free space): outside the silhouette after a
    morphological closing of ``close_px`` px, so that low-alpha gaps between Gaussians inside a
    silhouette (narrower than 2 x close_px) do not bore tunnels into the part. Closing leaves the
    convex outline where it is: an outward margin would leave a ring of never-carved (hence
    solid) voxels around the part."""
    if close_px <= 0:
        return ~fg
    from scipy.ndimage import binary_closing

    p = close_px + 1
    closed = binary_closing(np.pad(fg, p), structure=np.ones((3, 3), bool), iterations=close_px)[
        p:-p, p:-p
    ]
    return ~(closed | fg)


def _agrees(v: RenderedView, voxel: float, cfg: MeshConfig, floating: bool = False):
    """Pixels of ``v`` where the part renders opaque and the measured depth lies within
    ``measured_tol_voxels`` of its rendered depths (front to expected): [H, W] bool; with
    ``floating``, also those where the part renders in front of the measured surface."""
    dm = np.asarray(v.measured_depth, dtype=np.float64)
    known = np.isfinite(dm) & (dm > 0)
    opaque = (v.alpha >= cfg.alpha_threshold) & np.isfinite(v.depth) & (v.depth > 0)
    front = v.front_depth if v.front_depth is not None else v.depth
    front = np.where(np.isfinite(front), front, v.depth)
    tol = cfg.measured_tol_voxels * voxel
    with np.errstate(invalid="ignore"):
        lo = np.minimum(front, v.depth) - tol
        hi = np.maximum(front, v.depth) + tol
        agree = opaque & known & (dm >= lo) & (dm <= hi)
        if not floating:
            return agree
        return agree, opaque & known & (dm > hi)


def _with_measured(
    v: RenderedView, fg: np.ndarray, carve: np.ndarray, grid: _Grid, cfg: MeshConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pixels of view ``v`` that integrate a depth, those that carve, and the depth, where
    the capture measured a depth (``RenderedView.measured_depth`` > 0).

    A pixel where the part is opaque and the measured depth lies within
    ``measured_tol_voxels`` of the part's rendered depths (between its front depth and its
    expected depth) sees this part's surface: it integrates the measured depth, whatever the
    spread of the blended Gaussian depths (a door seen at a grazing angle through large
    Gaussians). Where the part renders in front of the measured surface it floats in space seen
    empty: no depth (``_carve_observed`` empties it). Where the part renders behind it, it is
    occluded and keeps its rendered depth. A pixel where the part is transparent but a surface
    was measured does not carve behind that surface (a translucent patch of the part's own
    surface, or another part in front): the space in front of it is carved by
    ``_carve_observed``, the space behind it is unknown."""
    dm = np.asarray(v.measured_depth, dtype=np.float64)
    known = np.isfinite(dm) & (dm > 0)
    if not known.any():
        return fg, carve, v.depth
    agree, floating = _agrees(v, grid.voxel, cfg, floating=True)
    fg = (fg & ~agree & ~floating) | agree
    depth = np.where(agree, dm, v.depth)
    if not cfg.carve_behind_measured:
        carve = carve & ~known
    return fg, carve, depth


def _integrate(vol, views: Sequence[RenderedView], grid: _Grid, cfg: MeshConfig) -> tuple[int, int]:
    """Integrate every view into the open3d volume ``vol`` -> (pixels that gave a depth,
    opaque pixels); background pixels carve with a depth beyond the grid."""
    import open3d as o3d

    to_world = grid.box_to_world()
    n_fg = n_opaque = 0
    for v in views:
        cam = v.camera
        fg = (v.alpha >= cfg.alpha_threshold) & np.isfinite(v.depth) & (v.depth > 0)
        carve = _background(fg, cfg.carve_close_px)
        n_opaque += int(fg.sum())
        if v.depth_std is not None:  # blends of a front and a back surface: no depth there
            fg &= v.depth_std <= cfg.max_depth_std_voxels * grid.voxel
        depth = v.depth
        if v.measured_depth is not None:
            fg, carve, depth = _with_measured(v, fg, carve, grid, cfg)
        n_fg += int(fg.sum())
        depth = np.where(fg, depth, np.where(carve, _far_depth(cam, grid), 0.0)).astype(np.float32)
        color = (np.clip(v.rgb, 0, 1) * 255 + 0.5).astype(np.uint8)
        # open3d's stub takes a Buffer, which numpy's stubs declare for ndarray only on 3.12+
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(np.ascontiguousarray(color)), o3d.geometry.Image(np.ascontiguousarray(depth)),  # type: ignore[call-overload]
            depth_scale=1.0, depth_trunc=1e9, convert_rgb_to_intensity=False,
        )  # fmt: skip
        K = cam.K
        # open3d rounds projections to the nearest integer pixel (pixel centers at integers);
        # our K puts pixel centers at +0.5, hence the half-pixel shift of the principal point.
        intr = o3d.camera.PinholeCameraIntrinsic(
            cam.width,
            cam.height,
            float(K[0, 0]),
            float(K[1, 1]),
            float(K[0, 2]) - 0.5,
            float(K[1, 2]) - 0.5,
        )
        vol.integrate(rgbd, intr, cam.viewmat @ to_world)
    return n_fg, n_opaque


def _carve_in_front(
    unseen: np.ndarray, views: Sequence[RenderedView], grid: _Grid, cfg: MeshConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Truncated distances, in front of the views' front depths, of the voxels of ``unseen``
    [R, R, R] that some view sees in front of its first surface -> (mask [R, R, R], values [M]).

    TSDF integration updates the voxels along the rays of the pixels it integrates. A pixel
    whose blended depths spread too much gives no depth, so a cavity seen only through such
    pixels (the inside of a drawer, fitted with Gaussians spread in depth) stays unseen, and
    unseen is solid. The space in front of such a pixel's first surface is still empty: an
    unseen voxel that projects onto an opaque pixel in front of its front depth
    (``RenderedView.front_depth``, the soft minimum of the blended depths; the depth itself
    where a view has none) gets (front - z) / truncation, at most 1, the largest over the
    views, so the surface closes at the front depth."""
    # beyond the part's (grown) box the field is cut to empty anyway (``_clip_to_box``); the
    # grid's axes are the box's, so the box is a product of index ranges
    c = grid.origin[0] + (np.arange(grid.resolution) + 0.5) * grid.voxel
    h = np.asarray(grid.box.half_extents, float) + cfg.box_clip_voxels * grid.voxel
    inx, iny, inz = (np.abs(c) <= h[k] for k in range(3))
    idx = np.argwhere(unseen & inx[:, None, None] & iny[None, :, None] & inz[None, None, :])
    world = grid.to_world(grid.origin + (idx + 0.5) * grid.voxel)  # [M, 3]
    active = np.arange(len(idx))  # voxels still below 1
    value = np.full(len(idx), -1.0)
    for v in views:
        if not len(active):
            break
        front = v.front_depth if v.front_depth is not None else v.depth
        opaque = (v.alpha >= cfg.alpha_threshold) & np.isfinite(front) & (front > 0)
        if not opaque.any():
            continue
        cam = v.camera
        pc = world[active] @ cam.viewmat[:3, :3].T + cam.viewmat[:3, 3]
        z = pc[:, 2]
        zs = np.where(z > 1e-6, z, 1.0)
        u = np.floor((pc[:, 0] * cam.K[0, 0] + z * cam.K[0, 2]) / zs).astype(np.int64)
        w = np.floor((pc[:, 1] * cam.K[1, 1] + z * cam.K[1, 2]) / zs).astype(np.int64)
        inside = (z > 1e-6) & (u >= 0) & (u < cam.width) & (w >= 0) & (w < cam.height)
        rows, u, w = active[inside], u[inside], w[inside]
        d = np.where(opaque[w, u], (front[w, u] - z[inside]) / grid.trunc, -1.0)
        value[rows] = np.maximum(value[rows], np.minimum(d, 1.0))
        active = active[value[active] < 1.0]
    keep = value > 0
    mask = np.zeros_like(unseen)
    mask[tuple(idx[keep].T)] = True
    return mask, value[keep].astype(np.float32)


def _carve_observed(
    field: np.ndarray,
    seen: np.ndarray,
    observed: Sequence[tuple[Camera, np.ndarray]],
    grid: _Grid,
    cfg: MeshConfig,
) -> int:
    """Carve the voxels inside the part's grown box that a measured depth map sees in front of
    its surface: space seen empty in a state is empty for every part in that state, whatever
    its Gaussians say (a translucent haze inside a drawer that the photos show empty). A voxel
    at depth z in front of a measured depth d gets at least (d - voxel - z) / truncation, at most
    1 (the largest over the maps), so the surface closes within a voxel of the measured one.
    ``observed``: (camera in the part's state-0 frame, z-depth map in meters, 0 where
    unknown). Returns the voxels emptied entirely."""
    c = grid.origin[0] + (np.arange(grid.resolution) + 0.5) * grid.voxel
    h = np.asarray(grid.box.half_extents, float) + cfg.box_clip_voxels * grid.voxel
    inx, iny, inz = (np.flatnonzero(np.abs(c) <= h[k]) for k in range(3))
    if not (len(inx) and len(iny) and len(inz)):
        return 0
    ii, jj, kk = np.meshgrid(inx, iny, inz, indexing="ij")
    idx = np.stack([ii.ravel(), jj.ravel(), kk.ravel()], 1)
    world = grid.to_world(grid.origin + (idx + 0.5) * grid.voxel)  # [M, 3]
    value = np.full(len(idx), -1.0)
    margin = cfg.observed_margin_voxels * grid.voxel
    for cam, depth in observed:
        d_img = np.asarray(depth, float)
        pc = world @ cam.viewmat[:3, :3].T + cam.viewmat[:3, 3]
        z = pc[:, 2]
        zs = np.where(z > 1e-6, z, 1.0)
        sx, sy = d_img.shape[1] / cam.width, d_img.shape[0] / cam.height  # depth at its own size
        u = np.floor((pc[:, 0] * cam.K[0, 0] + z * cam.K[0, 2]) / zs * sx).astype(np.int64)
        w = np.floor((pc[:, 1] * cam.K[1, 1] + z * cam.K[1, 2]) / zs * sy).astype(np.int64)
        ok = (z > 1e-6) & (u >= 0) & (u < d_img.shape[1]) & (w >= 0) & (w < d_img.shape[0])
        rows = np.flatnonzero(ok)
        d = d_img[w[rows], u[rows]]
        known = np.isfinite(d) & (d > 0)
        rows, d = rows[known], d[known]
        value[rows] = np.maximum(value[rows], (d - margin - z[rows]) / grid.trunc)
    front = value > 0
    sel = tuple(idx[front].T)
    field[sel] = np.maximum(field[sel], np.minimum(value[front], 1.0).astype(np.float32))
    seen[sel] = True
    return int((value >= 1).sum())


def _check_integrated(n_fg: int, n_opaque: int, grid: _Grid, cfg: MeshConfig, part: str) -> None:
    if n_fg == 0 and n_opaque > 0:
        raise MeshExtractionError(
            f"part {part!r}: {n_opaque} pixels have alpha >= {cfg.alpha_threshold}, but at every "
            f"one the blended Gaussian depths spread more than {cfg.max_depth_std_voxels:g} voxels "
            f"({cfg.max_depth_std_voxels * grid.voxel:.3g} m): the Gaussians are too spread out "
            "or translucent for a depth. Train longer, or raise MeshConfig.max_depth_std_voxels"
        )
    if n_fg == 0:
        raise MeshExtractionError(
            f"part {part!r}: no pixel of any view has alpha >= {cfg.alpha_threshold}; its Gaussians "
            "are not visible from the cameras (wrong cameras, or a part without opaque Gaussians)"
        )


def _box_sdf(box: OrientedBox, grid: _Grid, grow: float) -> np.ndarray:
    """Exact signed distance [R, R, R] (m, negative inside) of the voxel centers to ``box``
    grown by ``grow`` m on every side; ``box`` has the axes of the grid's box (broadcast)."""
    idx = ((np.arange(grid.resolution) + 0.5) * grid.voxel + grid.origin[0]).astype(np.float32)
    off = np.asarray(grid.box.rotation, float).T @ (
        np.asarray(box.center, float) - np.asarray(grid.box.center, float)
    )
    h = np.asarray(box.half_extents, float) + grow
    qx = (np.abs(idx - off[0]) - h[0])[:, None, None]
    qy = (np.abs(idx - off[1]) - h[1])[None, :, None]
    qz = (np.abs(idx - off[2]) - h[2])[None, None, :]
    outside = np.sqrt(np.maximum(qx, 0) ** 2 + np.maximum(qy, 0) ** 2 + np.maximum(qz, 0) ** 2)
    return outside + np.minimum(np.maximum(np.maximum(qx, qy), qz), 0)


def _measured_points(views: Sequence[RenderedView], voxel: float, cfg: MeshConfig) -> np.ndarray:
    """World points [N, 3] of the measured depths that the views see on this part (the pixels
    where ``_with_measured`` integrates the measured depth)."""
    out = []
    for v in views:
        if v.measured_depth is None:
            continue
        w, u = np.nonzero(_agrees(v, voxel, cfg))
        if not len(w):
            continue
        cam = v.camera
        z = np.asarray(v.measured_depth, float)[w, u]
        pc = np.stack(
            [
                (u + 0.5 - cam.K[0, 2]) / cam.K[0, 0] * z,
                (w + 0.5 - cam.K[1, 2]) / cam.K[1, 1] * z,
                z,
            ],
            1,
        )
        out.append((pc - cam.viewmat[:3, 3]) @ cam.viewmat[:3, :3])  # camera -> world
    return np.concatenate(out) if out else np.zeros((0, 3))


def measured_extent(
    views: Sequence[RenderedView], box: OrientedBox, grid: _Grid, cfg: MeshConfig
) -> OrientedBox | None:
    """The part's box with each face moved in to the surface measured on the part, where that
    surface stops short of it (the box of a cabinet shot from above reaches below the lowest
    surface its depth maps show; what lies below is never seen): faces move to the
    ``extent_percentile`` / (100 - it) percentile of the measured points' box coordinates
    (``_clip_to_box`` cuts ``box_clip_voxels`` beyond it, ``measured_clip_voxels`` for the
    voxels near a surface, so a surface's last few measured points stay); None without enough measured points (fewer than
    ``min_extent_points``)."""
    pts = _measured_points(views, grid.voxel, cfg)
    if len(pts) < cfg.min_extent_points:
        return None
    R = np.asarray(box.rotation, float)
    local = (pts - np.asarray(box.center, float)) @ R
    h = np.asarray(box.half_extents, float)
    inside = np.all(np.abs(local) <= h + cfg.measured_clip_voxels * grid.voxel, axis=1)
    if inside.sum() < cfg.min_extent_points:
        return None
    q = cfg.extent_percentile
    lo = np.maximum(np.percentile(local[inside], q, axis=0), -h)
    hi = np.minimum(np.percentile(local[inside], 100 - q, axis=0), h)
    if np.any(hi - lo <= 0):
        return None
    center = np.asarray(box.center, float) + R @ ((lo + hi) / 2)
    return OrientedBox(center=center, rotation=R, half_extents=(hi - lo) / 2)


def _clip_to_box(
    field: np.ndarray,
    box: OrientedBox,
    grid: _Grid,
    cfg: MeshConfig,
    near_surface: np.ndarray | None = None,
) -> np.ndarray:
    """Intersect with the part's box dilated by ``box_clip_voxels``: a part's Gaussians live in
    its box, so solid beyond it is only the unseen band behind observed surfaces (e.g. the
    underside of an object shot from above) and never-seen space.

    ``near_surface`` [R, R, R] (given where the capture measured depth): voxels that a view
    updated at most ``shell_voxels`` behind a surface, which are clipped to the box dilated by
    ``measured_clip_voxels`` instead. A fitted box is only as good as the Gaussians that shaped
    it: a thin part's (a door's) may sit a centimetre or two behind the surface the depth maps
    measured on it, which the tight box would cut off."""
    clip = _box_sdf(box, grid, cfg.box_clip_voxels * grid.voxel)
    if near_surface is not None and cfg.measured_clip_voxels > cfg.box_clip_voxels:
        loose = _box_sdf(box, grid, cfg.measured_clip_voxels * grid.voxel)
        clip = np.where(near_surface, loose, clip)
    return np.maximum(field, np.clip(clip / grid.trunc, -1.0, 1.0).astype(np.float32))


def fuse_views(
    views: Sequence[RenderedView],
    box: OrientedBox,
    cfg: MeshConfig,
    part: str = "part",
    observed: Sequence[tuple[Camera, np.ndarray]] | None = None,
):
    """Fuse rendered views into a closed TSDF field; return (field, colors, seen, grid).

    ``observed``: measured depth maps (camera in the part's state-0 frame, z-depth) whose
    free space is carved out of the field (``_carve_observed``).

    field [R, R, R] float (negative inside) with a +1 border, colors [R, R, R, 3] in [0, 1],
    seen [R, R, R] bool (voxels some view updated), all with the one-voxel border.
    """
    try:
        import open3d as o3d
    except ImportError as e:  # pragma: no cover - environment
        raise MissingDependencyError(
            f"open3d is needed for TSDF meshes ({e}); pip install open3d==0.20.0 and, on Debian/"
            "Ubuntu, apt-get install -y libusb-1.0-0"
        ) from e

    grid = _make_grid(box, cfg)
    res = grid.resolution
    vol = o3d.pipelines.integration.UniformTSDFVolume(
        length=res * grid.voxel, resolution=res, sdf_trunc=grid.trunc,
        color_type=o3d.pipelines.integration.TSDFVolumeColorType.RGB8,
        origin=np.zeros((3, 1)),
    )  # fmt: skip
    n_fg, n_opaque = _integrate(vol, views, grid, cfg)
    _check_integrated(n_fg, n_opaque, grid, cfg, part)
    tw = np.asarray(vol.extract_volume_tsdf(), dtype=np.float32).reshape(
        res, res, res, 2
    )  # [x, y, z], z fastest
    weight = tw[..., 1]
    seen = weight > 0
    field = np.where(seen, tw[..., 0], np.float32(-1.0))  # never updated -> solid (see below)
    del tw, weight
    if cfg.carve_front:  # unseen, but in front of a pixel's first surface: empty
        free, value = _carve_in_front(~seen, views, grid, cfg)
        field[free] = value  # same order: np.argwhere and boolean indexing are both C order
        seen |= free
    if observed:
        _carve_observed(field, seen, observed, grid, cfg)
    colors = (
        np.asarray(vol.extract_volume_color(), dtype=np.float32).reshape(res, res, res, 3) / 255.0
    )
    del vol
    measured = any(v.measured_depth is not None for v in views)
    near = seen & (field > -cfg.shell_voxels / cfg.sdf_trunc_voxels) if measured else None
    field = _clip_to_box(field, box, grid, cfg, near)
    extent = measured_extent(views, box, grid, cfg) if measured and cfg.clip_to_measured else None
    if extent is not None:
        field = _clip_to_box(field, extent, grid, cfg, near)
    field = np.pad(field, 1, constant_values=np.float32(1.0))
    colors = np.pad(colors, ((1, 1), (1, 1), (1, 1), (0, 0)), mode="edge")
    seen = np.pad(seen, 1, constant_values=False)
    return field, colors, seen, grid
