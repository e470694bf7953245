"""Visual hull carving from object masks, and small projective helpers (numpy, no learned models).

Frames: world z-up, meters; cameras OpenCV (viewmat world-to-camera, K in pixels, pixel (i, j)
covers [i, i + 1) x [j, j + 1) so its center is at (i + 0.5, j + 0.5)).

Carving. A voxel (tested at its center) is kept when it projects inside the object mask in at
least ``n_views - tolerance`` views; projecting outside the image or behind the camera counts as
"not in the mask" (the captures this project reads show the whole object in every view). The
grid covers the given bounds with cubic voxels, ``resolution`` voxels along the longest side,
and is processed in chunks; a voxel is dropped as soon as it misses more than ``tolerance``
views, so most of the work happens on the shrinking set of candidates.

Bounds. :func:`estimate_bounds` needs no user input: the least-squares intersection of the rays
through each mask's centroid gives a center, each silhouette's pixel radius at that depth a
radius; a coarse carve inside that cube is grown until nothing survives on its boundary, and the
bounding box of what survives (padded) is the working volume of the fine carve.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from structuregs.capture.types import Camera, View
from structuregs.errors import FitError

NEAR = 1e-6  # points with camera z below this are "behind the camera"


@dataclass
class VisualHull:
    """Occupied voxels of a carved hull.

    occupancy: [nx, ny, nz] bool; voxel (i, j, k) has center origin + voxel_size * (i, j, k).
    points: [M, 3] world centers of the occupied voxels (C order of occupancy);
    surface: [M] bool, occupied voxels with an empty 6-neighbour (or on the grid boundary).
    """

    occupancy: np.ndarray  # [nx, ny, nz] bool
    origin: np.ndarray  # [3] center of voxel (0, 0, 0)
    voxel_size: float
    points: np.ndarray  # [M, 3]
    surface: np.ndarray  # [M] bool
    misses: np.ndarray  # [M] int, views in which each kept voxel fell outside the mask


def project(camera: Camera, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points [N, 3] -> (pixel coords [N, 2] (x, y), camera-frame z [N])."""
    return camera.project(points)


def pixel_rays(camera: Camera, pix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rays through pixel coordinates [N, 2] (continuous, centers at +0.5) ->
    (origin [3], unit directions [N, 3]) in world."""
    pix = np.asarray(pix, dtype=np.float64).reshape(-1, 2)
    h = np.concatenate([pix, np.ones((len(pix), 1))], axis=1)
    d_cam = h @ np.linalg.inv(camera.K).T
    R = camera.viewmat[:3, :3]
    d = d_cam @ R  # R^T d_cam, row-wise
    return camera.center, d / np.linalg.norm(d, axis=1, keepdims=True)


def backproject_depth(view: View, use_mask: bool = True, with_colors: bool = False):
    """World points [M, 3] of a view's depth map (z-depth along the optical axis; 0 = unknown),
    restricted to its mask when ``use_mask``; with ``with_colors``, (points, their RGB [M, 3]
    in [0, 1])."""
    if view.depth is None:
        raise FitError(f"view {view.name!r} has no depth map")
    depth = np.asarray(view.depth, dtype=np.float64)
    if depth.shape != view.mask.shape:
        raise FitError(
            f"view {view.name!r}: depth {depth.shape} and mask {view.mask.shape} differ in size"
        )
    valid = np.isfinite(depth) & (depth > 0)
    if use_mask:
        valid &= np.asarray(view.mask, dtype=bool)
    v, u = np.nonzero(valid)
    z = depth[v, u]
    pix = np.stack([u + 0.5, v + 0.5, np.ones_like(z)], axis=1)
    cam = (pix @ np.linalg.inv(view.camera.K).T) * z[:, None]
    R, t = view.camera.viewmat[:3, :3], view.camera.viewmat[:3, 3]
    points = (cam - t) @ R  # R^T (cam - t)
    if with_colors:
        return points, np.asarray(view.rgb, dtype=np.float64)[v, u, :3] / 255.0
    return points


def convex_silhouette(points: np.ndarray, camera: Camera) -> np.ndarray:
    """Mask [H, W] bool of the pixels whose centers lie in the convex hull of the projected
    points [N, 3] (the exact silhouette of a convex solid given its vertices, e.g. a box's 8
    corners). All points must be in front of the camera."""
    from scipy.spatial import ConvexHull, QhullError

    pix, z = camera.project(points)
    if (z <= NEAR).any():
        raise ValueError("convex_silhouette: some points are behind the camera")
    H, W = camera.height, camera.width
    try:
        hull = ConvexHull(pix)
    except QhullError:  # degenerate (collinear) projection: empty silhouette
        return np.zeros((H, W), dtype=bool)
    x0, y0 = np.floor(pix.min(0)).astype(int)
    x1, y1 = np.ceil(pix.max(0)).astype(int)
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, W - 1), min(y1, H - 1)
    mask = np.zeros((H, W), dtype=bool)
    if x0 > x1 or y0 > y1:
        return mask
    xs, ys = np.meshgrid(np.arange(x0, x1 + 1) + 0.5, np.arange(y0, y1 + 1) + 0.5)
    q = np.stack([xs.ravel(), ys.ravel()], axis=1)
    # hull.equations: [F, 3] with normal . x + offset <= 0 inside
    inside = np.all(q @ hull.equations[:, :2].T + hull.equations[:, 2] <= 1e-9, axis=1)
    mask[y0 : y1 + 1, x0 : x1 + 1] = inside.reshape(xs.shape)
    return mask


def _in_mask(view: View, points: np.ndarray) -> np.ndarray:
    """[N] bool: the point projects (in front of the camera) onto an object pixel of the view."""
    cam = view.camera
    P = (cam.K @ cam.viewmat[:3, :]).astype(np.float32)  # [3, 4] projection
    uvw = points @ P[:, :3].T + P[:, 3]
    z = (points @ cam.viewmat[2, :3].astype(np.float32)) + np.float32(cam.viewmat[2, 3])
    H, W = view.mask.shape
    front = z > NEAR
    w = np.where(front, uvw[:, 2], 1.0)
    u = np.floor(uvw[:, 0] / w)
    v = np.floor(uvw[:, 1] / w)
    ok = front & (u >= 0) & (u < W) & (v >= 0) & (v < H)
    out = np.zeros(len(points), dtype=bool)
    idx = np.nonzero(ok)[0]
    out[idx] = view.mask[v[idx].astype(np.int64), u[idx].astype(np.int64)]
    return out


class FreeSpace:
    """Where a state's views saw empty space. ``FreeSpace(views, depth_tol, pixel_tol)(points)``
    -> [N] int: in how many views each world point projects (in front of the camera, inside the
    image) onto background, or onto pixels whose surface lies more than ``depth_tol`` (m) beyond
    it. With ``pixel_tol`` px of slack: the mask is dilated and the depth taken as the nearest
    within that radius (pixels without depth tell nothing), so points on a silhouette edge or a
    grazing surface are not counted. Points behind a surface, or outside a view, are not counted:
    nothing was seen there.

    ``noisy_depth`` (depth maps from stereo, with outliers and holes): a view counts a point as
    seen through by its depth only where the point's own pixel has a depth (on a sparse map the
    nearest depth within the slack is often another surface's, behind), and those views count
    only where they outnumber the views whose depth puts a surface at the point (within
    ``depth_tol``): an outlier beyond the true surface in a few of many views does not empty
    the surface. The masks' votes count as without it. On the stereo points of a state seen by
    that state's own views (PartNet 45780, 100 views at 160 px, stereo on 21-23 % of the
    object's pixels), 61-66 % of the points are seen through at least twice by depth as exact
    depth is read, 4-7 % with this.

    ``slack_m`` with ``center``: the slack is at least ``slack_m`` metres at the distance of
    ``center`` from each camera (in pixels, ``fx * slack_m / z``), so that the test asks the
    same accuracy of a moved point at any image size; ``pixel_tol`` stays the minimum."""

    def __init__(
        self,
        views: Sequence[View],
        depth_tol: float,
        pixel_tol: int = 2,
        noisy_depth: bool = False,
        slack_m: float = 0.0,
        center: np.ndarray | None = None,
    ) -> None:
        from scipy.ndimage import binary_dilation, minimum_filter

        self.depth_tol = float(depth_tol)
        self.noisy_depth = bool(noisy_depth)
        self.pixel_tols: list[int] = []
        self.views = []
        for view in views:
            tol = int(pixel_tol)
            if slack_m > 0 and center is not None:
                _, z = view.camera.project(np.asarray(center, dtype=np.float64).reshape(1, 3))
                if np.isfinite(z[0]) and z[0] > NEAR:
                    tol = max(tol, int(np.ceil(view.camera.K[0, 0] * slack_m / z[0] - 1e-9)))
            self.pixel_tols.append(tol)
            size = 2 * tol + 1
            mask = np.asarray(view.mask, dtype=bool)
            near = binary_dilation(mask, np.ones((size, size), bool)) if tol > 0 else mask
            far = own = None
            if view.depth is not None:
                dep = np.asarray(view.depth, dtype=np.float64)
                dep = np.where(np.isfinite(dep) & (dep > 0) & mask, dep, np.inf)
                far = minimum_filter(dep, size=size) if tol > 0 else dep
                own = dep if noisy_depth else None
            self.views.append((view.camera, near, far, own))

    def __call__(self, points: np.ndarray) -> np.ndarray:
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        count = np.zeros(len(points), dtype=np.int64)
        past = np.zeros(len(points), dtype=np.int64)  # noisy depth: seen through by depth
        at = np.zeros(len(points), dtype=np.int64)  # noisy depth: a surface at the point
        for cam, near, far, own in self.views:
            uv, z = cam.project(points)
            H, W = near.shape
            with np.errstate(invalid="ignore"):
                u, v = np.floor(uv[:, 0]), np.floor(uv[:, 1])
                ok = (z > NEAR) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
            idx = np.nonzero(ok)[0]
            ui, vi = u[idx].astype(np.int64), v[idx].astype(np.int64)
            empty = ~near[vi, ui]
            if far is not None:
                surface = far[vi, ui]
                beyond = np.isfinite(surface) & (z[idx] < surface - self.depth_tol)
                if own is None:
                    empty |= beyond
                else:
                    beyond &= ~empty & np.isfinite(own[vi, ui])
                    on = ~empty & (np.abs(surface - z[idx]) <= self.depth_tol)
                    past[idx[beyond]] += 1
                    at[idx[on]] += 1
            count[idx[empty]] += 1
        if self.noisy_depth:
            count += np.where(past > at, past, 0)
        return count


def _grid(bounds_min: np.ndarray, bounds_max: np.ndarray, resolution: int):
    extent = bounds_max - bounds_min
    voxel = float(extent.max()) / resolution
    dims = np.maximum(1, np.ceil(extent / voxel - 1e-9).astype(int))
    origin = bounds_min + 0.5 * voxel
    return voxel, dims, origin


def _in_front(points: np.ndarray, halfspace: Sequence[float], voxel: float) -> np.ndarray:
    """[N] bool: the voxel centres in front of the plane (n.x + d >= 0), within half a voxel."""
    h = np.asarray(halfspace, dtype=np.float64).ravel()
    if h.shape != (4,) or not np.all(np.isfinite(h)) or np.linalg.norm(h[:3]) < 1e-9:
        raise FitError(f"invalid carving half-space {list(h)}: expected (nx, ny, nz, d)")
    n = h[:3] / np.linalg.norm(h[:3])
    return points @ n + h[3] / np.linalg.norm(h[:3]) >= -0.5 * voxel


def carve(
    views: Sequence[View],
    bounds_min: np.ndarray,  # [3]
    bounds_max: np.ndarray,  # [3]
    resolution: int = 64,
    tolerance: int = 0,
    chunk: int = 1 << 18,
    halfspace: Sequence[float] | None = None,
) -> VisualHull:
    """Carve the visual hull of ``views`` on a grid over [bounds_min, bounds_max].

    halfspace: (nx, ny, nz, d), the voxels with n.x + d < 0 (behind the wall of a built-in
    object, photographed from its front only: no view carves the space behind it) are empty."""
    from scipy import ndimage

    views = list(views)
    if not views:
        raise FitError("cannot carve a visual hull from zero views")
    bounds_min = np.asarray(bounds_min, dtype=np.float64)
    bounds_max = np.asarray(bounds_max, dtype=np.float64)
    if not np.all(bounds_max > bounds_min):
        raise FitError(f"invalid carving bounds {bounds_min} .. {bounds_max}")
    voxel, dims, origin = _grid(bounds_min, bounds_max, resolution)
    n_total = int(np.prod(dims))
    occupancy = np.zeros(n_total, dtype=bool)
    misses_all = np.zeros(n_total, dtype=np.int32)
    for start in range(0, n_total, chunk):
        flat = np.arange(start, min(start + chunk, n_total))
        ijk = np.stack(np.unravel_index(flat, dims), axis=1)
        pts = (origin + voxel * ijk).astype(np.float32)
        alive = np.arange(len(flat))
        if halfspace is not None:
            alive = alive[_in_front(pts, halfspace, voxel)]
        misses = np.zeros(len(flat), dtype=np.int32)
        for view in views:
            if len(alive) == 0:
                break
            hit = _in_mask(view, pts[alive])
            misses[alive] += ~hit
            alive = alive[misses[alive] <= tolerance]
        occupancy[flat[alive]] = True
        misses_all[flat[alive]] = misses[alive]
    occ3 = occupancy.reshape(tuple(dims))
    interior = ndimage.binary_erosion(
        occ3, structure=ndimage.generate_binary_structure(3, 1), border_value=0
    )
    surface3 = occ3 & ~interior
    idx = np.nonzero(occupancy)[0]
    ijk = np.stack(np.unravel_index(idx, dims), axis=1)
    return VisualHull(
        occupancy=occ3,
        origin=origin,
        voxel_size=voxel,
        points=origin + voxel * ijk,
        surface=surface3.reshape(-1)[idx],
        misses=misses_all[idx],
    )


def _mask_centroid_rays(views: Sequence[View]):
    origins, dirs, radii_pix, cams = [], [], [], []
    for view in views:
        v, u = np.nonzero(view.mask)
        if len(u) == 0:
            continue
        pix = np.stack([u + 0.5, v + 0.5], axis=1)
        c = pix.mean(0)
        o, d = pixel_rays(view.camera, c[None])
        origins.append(o)
        dirs.append(d[0])
        radii_pix.append(float(np.sqrt(((pix - c) ** 2).sum(1)).max()) + 1.0)
        cams.append(view.camera)
    return np.array(origins), np.array(dirs), radii_pix, cams


def estimate_bounds(
    views: Sequence[View],
    coarse_resolution: int = 32,
    tolerance: int = 0,
    max_grow: int = 4,
    halfspace: Sequence[float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds (min [3], max [3]) of the object seen by ``views``, from the cameras and
    masks alone (see the module docstring). Raises FitError when the rays through the mask
    centroids do not meet (e.g. fewer than two views, or all parallel). ``halfspace``: the
    wall behind a built-in object, see :func:`carve` (views from its front alone leave the
    hull unbounded behind it)."""
    origins, dirs, radii_pix, cams = _mask_centroid_rays(views)
    if len(origins) < 2:
        raise FitError(
            "cannot estimate the object's bounds: fewer than two views have a non-empty mask; "
            "pass explicit bounds (InitConfig.bounds)"
        )
    P = np.eye(3)[None] - dirs[:, :, None] * dirs[:, None, :]  # [V, 3, 3]
    A = P.sum(0)
    b = (P @ origins[:, :, None]).sum(0)[:, 0]
    if np.linalg.cond(A) > 1e8:
        raise FitError(
            "cannot estimate the object's bounds: the camera rays through the mask centroids are "
            "(nearly) parallel; pass explicit bounds (InitConfig.bounds)"
        )
    center = np.linalg.solve(A, b)
    radius = 0.0
    for cam, rp in zip(cams, radii_pix):
        z = (cam.viewmat[:3, :3] @ center + cam.viewmat[:3, 3])[2]
        if z <= NEAR:
            continue
        f = 0.5 * (cam.K[0, 0] + cam.K[1, 1])
        radius = max(radius, rp * z / f)
    if radius <= 0:
        raise FitError("cannot estimate the object's bounds: the object lies behind the cameras")
    radius *= 1.5
    for _ in range(max_grow):
        lo, hi = center - radius, center + radius
        hull = carve(views, lo, hi, coarse_resolution, tolerance, halfspace=halfspace)
        if len(hull.points) == 0:
            raise FitError(
                "visual hull is empty inside the estimated bounds: masks and cameras disagree "
                "(check the camera convention: OpenCV world-to-camera viewmats)"
            )
        occ = hull.occupancy
        touches = (
            occ[0].any()
            or occ[-1].any()
            or occ[:, 0].any()
            or occ[:, -1].any()
            or occ[:, :, 0].any()
            or occ[:, :, -1].any()
        )
        if not touches:
            break
        radius *= 2.0
    pad = 1.5 * hull.voxel_size
    return hull.points.min(0) - pad, hull.points.max(0) + pad


def visible_voxels(
    hull: VisualHull,
    views: Sequence[View],
    step: float = 0.5,
    ray_spacing: float = 1.0,
    block: int = 16,
) -> np.ndarray:
    """[M] bool over ``hull.points``: voxels that some view sees first along one of its rays.

    Rays are cast through the views' object pixels, subsampled so that neighbouring rays are
    about ``ray_spacing`` voxels apart at the object, and marched through the occupancy grid in
    steps of ``step`` voxels (``block`` steps at a time, dropping rays once they hit); the first
    occupied voxel of each ray is visible. When the pixels are coarser than the voxels (rays
    further apart than a voxel), the hull's surface voxels within one ray spacing of a visible
    voxel are visible too, so that the visible set is a connected surface. Why: the "phantom"
    volume a hull adds where
    silhouettes cannot carve (under an object seen only from above, behind a pulled-out drawer)
    lies behind the points where the silhouette rays graze the object, so the input cameras
    never see it; the visible voxels are the object's observed surface.
    """
    occ = hull.occupancy
    dims = np.array(occ.shape)
    M = len(hull.points)
    visible = np.zeros(M, dtype=bool)
    if M == 0:
        return visible
    index = -np.ones(occ.shape, dtype=np.int64)
    index[occ] = np.arange(M)
    vox = hull.voxel_size
    lo = hull.origin - 0.5 * vox
    hi = lo + vox * dims
    center = 0.5 * (lo + hi)
    dt = step * vox
    spacing = vox
    for view in views:
        cam = view.camera
        z_c = (cam.viewmat[:3, :3] @ center + cam.viewmat[:3, 3])[2]
        f = 0.5 * (cam.K[0, 0] + cam.K[1, 1])
        stride = max(1, int(ray_spacing * vox * f / max(z_c, NEAR)))
        spacing = max(spacing, stride * max(z_c, NEAR) / f)
        v, u = np.nonzero(view.mask[::stride, ::stride])
        if len(u) == 0:
            continue
        pix = np.stack([u * stride + 0.5 * stride, v * stride + 0.5 * stride], 1)
        o, d = pixel_rays(cam, pix)
        with np.errstate(divide="ignore", invalid="ignore"):  # ray / grid-box slabs
            t1 = (lo - o) / d
            t2 = (hi - o) / d
        t = np.nanmax(np.minimum(t1, t2), axis=1).clip(min=0.0)
        tf = np.nanmin(np.maximum(t1, t2), axis=1)
        active = np.nonzero(tf > t)[0]
        offsets = dt * np.arange(block)
        while len(active):
            ts = t[active, None] + offsets[None, :]  # [R, B]
            pts = o + d[active, None, :] * ts[..., None]
            ijk = np.floor((pts - lo) / vox).astype(np.int64)
            inside = np.all((ijk >= 0) & (ijk < dims), axis=-1) & (ts <= tf[active, None])
            ijk = np.where(inside[..., None], ijk, 0)
            hit = inside & occ[ijk[..., 0], ijk[..., 1], ijk[..., 2]]
            any_hit = hit.any(1)
            rows = np.nonzero(any_hit)[0]
            sel = ijk[rows, hit[rows].argmax(1)]
            visible[index[sel[:, 0], sel[:, 1], sel[:, 2]]] = True
            t[active] += block * dt
            active = active[~any_hit & (t[active] <= tf[active])]
    if spacing > 1.5 * vox and visible.any():
        from scipy.spatial import cKDTree

        cand = np.nonzero(hull.surface & ~visible)[0]
        if len(cand):
            gap, _ = cKDTree(hull.points[visible]).query(
                hull.points[cand], distance_upper_bound=0.75 * spacing
            )
            visible[cand[np.isfinite(gap)]] = True
    return visible
