"""Metric scale and a gravity-aligned world frame for a structure-from-motion model.

Structure-from-motion knows neither the scale, nor which way is up, nor where the origin is.
In order of preference:

- an ArUco marker of known printed size seen in the photos: its four corners are detected in
  every photo (OpenCV's aruco module), triangulated from the registered cameras, and one
  similarity maps them onto the marker's own frame: origin at its centre, z out of the printed
  face, x along its first edge. Scale and frame are then exact up to the detection noise;
- the support plane (floor or table), found by RANSAC among the SfM points as the largest plane
  whose normal is within ``UP_TOLERANCE_DEG`` of the cameras' mean up direction: z is its
  normal, the origin the foot of the object's centre on it, x the long side of the object's
  footprint. ``object_height`` (meters, the object's highest point above the plane) sets the
  scale; without it the asset stays in SfM units and a warning says so.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace

import numpy as np

from structuregs.errors import CaptureError

log = logging.getLogger(__name__)

UP_TOLERANCE_DEG = 35.0
MIN_MARKER_VIEWS = 2


@dataclass
class WorldFrame:
    """x_world = scale * R @ x_sfm + t (a similarity), and how it was found."""

    scale: float
    R: np.ndarray  # [3, 3]
    t: np.ndarray  # [3]
    source: str  # "marker", "plane+height" or "plane"
    metric: bool
    details: dict = field(default_factory=dict)

    def matrix(self) -> np.ndarray:  # [4, 4]
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.scale * self.R, self.t
        return T

    def apply(self, X: np.ndarray) -> np.ndarray:  # [N, 3] -> [N, 3]
        return self.scale * np.asarray(X, float) @ self.R.T + self.t

    def camera(self, V: np.ndarray) -> np.ndarray:
        """World-to-camera [4, 4] in the SfM frame -> in the world frame (rotation R_c R^T,
        translation scale * t_c - R_c R^T t)."""
        Rc, tc = V[:3, :3], V[:3, 3]
        out = np.eye(4)
        out[:3, :3] = Rc @ self.R.T
        out[:3, 3] = self.scale * tc - out[:3, :3] @ self.t
        return out


def similarity(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Least-squares similarity dst ~ s R src + t (Umeyama, via scikit-image)."""
    from skimage.transform import SimilarityTransform

    src, dst = np.asarray(src, float), np.asarray(dst, float)
    if hasattr(SimilarityTransform, "from_estimate"):
        tf = SimilarityTransform.from_estimate(src, dst)
        M = np.asarray(tf.params)
    else:  # scikit-image < 0.26
        tf = SimilarityTransform(dimensionality=3)
        if not tf.estimate(src, dst):
            raise CaptureError("the similarity between the two point sets is degenerate")
        M = np.asarray(tf.params)
    A = M[:3, :3]
    s = float(np.cbrt(np.linalg.det(A)))
    return s, A / s, M[:3, 3]


# ----------------------------------------------------------------------------------------------
# marker


def detect_marker(images: dict[str, np.ndarray], marker) -> dict[str, np.ndarray]:
    """{image name: corners [4, 2] in pixels} for the photos where ``marker`` is found."""
    import cv2

    from structuregs.capture.markers import aruco_dictionary

    params = cv2.aruco.DetectorParameters()
    # AprilTag's edge refinement: 0.14 px mean corner error on 60 px markers in the room test
    # bed, against 0.7 px for sub-pixel corners (which shifted the scale by 1.5 %)
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
    det = cv2.aruco.ArucoDetector(aruco_dictionary(marker.dictionary), params)
    found = {}
    for name, img in images.items():
        gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if img.ndim == 3 else img
        corners, ids, _ = det.detectMarkers(gray)
        if ids is None:
            continue
        for c, i in zip(corners, np.asarray(ids).ravel()):
            if int(i) == marker.id:
                found[name] = np.asarray(c, float).reshape(4, 2)
    return found


def triangulate(cams: list[tuple[np.ndarray, np.ndarray]], pixels: np.ndarray) -> np.ndarray:
    """One point from its pixels [M, 2] in cameras [(K, world-to-camera [4, 4])] (pycolmap)."""
    from structuregs.sfm.reconstruct import load_pycolmap

    load_pycolmap()
    import pycolmap

    poses, rays = [], []
    for (K, V), uv in zip(cams, pixels):
        ray = np.linalg.solve(K, np.array([uv[0], uv[1], 1.0]))
        rays.append(ray / np.linalg.norm(ray))
        poses.append(np.ascontiguousarray(V[:3, :4]))
    X = pycolmap.triangulate_multi_view_point(poses, np.asarray(rays))
    if X is None:
        raise CaptureError(
            "the marker's corners could not be triangulated (too little parallax "
            "between the photos that see it); photograph it from more places"
        )
    return np.asarray(X, float).ravel()


def _reprojection_errors(
    X: np.ndarray, cams: list[tuple[np.ndarray, np.ndarray]], pixels: np.ndarray
) -> np.ndarray:  # [M]
    out = []
    for (K, V), uv in zip(cams, pixels):
        c = V[:3, :3] @ X + V[:3, 3]
        p = K @ c
        out.append(np.linalg.norm(p[:2] / p[2] - uv) if c[2] > 0 else np.inf)
    return np.asarray(out)


def marker_corners_3d(
    detections: dict[str, np.ndarray],
    cams: dict[str, tuple[np.ndarray, np.ndarray]],
    max_error_px: float = 2.0,
) -> tuple[np.ndarray, list[str]]:
    """The marker's corners [4, 3] in the SfM frame, triangulated from every photo that sees
    it; a photo whose corners reproject worse than ``max_error_px`` (a false or partial
    detection) is dropped, worst first, while two remain."""
    names = [n for n in sorted(detections) if n in cams]
    while True:
        X = np.stack(
            [
                triangulate([cams[n] for n in names], np.stack([detections[n][k] for n in names]))
                for k in range(4)
            ]
        )
        err = np.max(
            [
                _reprojection_errors(
                    X[k], [cams[n] for n in names], np.stack([detections[n][k] for n in names])
                )
                for k in range(4)
            ],
            axis=0,
        )
        if err.max() <= max_error_px or len(names) <= MIN_MARKER_VIEWS:
            return X, names
        names.pop(int(np.argmax(err)))


def marker_frame(
    detections: dict[str, np.ndarray],
    cams: dict[str, tuple[np.ndarray, np.ndarray]],
    marker,
    n_photos: int,
    plane: tuple[np.ndarray, float] | None = None,
) -> WorldFrame:
    """The similarity from the SfM frame to the marker's frame.

    plane: the support plane (n, d) in the SfM frame. The marker lies on it, and its normal,
    fitted to thousands of floor points, is steadier than the one of four corners: when the two
    agree within 10 degrees and the marker's centre lies on the plane (within a quarter of its
    side), z is the plane's normal and the origin the marker's centre dropped onto the plane;
    the marker still gives x and the scale. A plane the marker is not on (a worktop or a
    table top that has more points than a plain floor) is not used.
    """
    names = [n for n in sorted(detections) if n in cams]
    if len(names) < MIN_MARKER_VIEWS:
        raise CaptureError(
            f"marker {marker} was found in {len(names)} of {n_photos} registered photos (at least "
            f"{MIN_MARKER_VIEWS} needed): check --marker (dictionary, id), print it larger or "
            "keep it in view in more photos, flat on the floor beside the object"
        )
    sfm_corners, used = marker_corners_3d(detections, cams)
    s, R, t = similarity(sfm_corners, marker.corners())
    details = {"marker": str(marker), "photos_with_marker": len(names), "photos_used": len(used)}
    side = float(
        np.mean([np.linalg.norm(sfm_corners[k] - sfm_corners[(k + 1) % 4]) for k in range(4)])
    )
    if plane is not None:
        n, d = plane
        zm = R.T @ np.array([0.0, 0.0, 1.0])  # the marker's normal in the SfM frame
        tilt = float(np.degrees(np.arccos(np.clip(abs(zm @ n), -1, 1))))
        details["marker_tilt_to_plane_deg"] = tilt
        off = float(abs(sfm_corners.mean(axis=0) @ n + d)) / side  # in marker sides
        details["marker_off_plane_sides"] = off
        if off > 0.25:
            log.warning(
                "the support plane lies %.1f marker sides from the marker: not the floor it "
                "lies on; the frame comes from the marker alone",
                off,
            )
        elif tilt <= 10.0:
            z = n if zm @ n > 0 else -n
            xm = R.T @ np.array([1.0, 0.0, 0.0])
            x = xm - (xm @ z) * z
            x /= np.linalg.norm(x)
            R = np.stack([x, np.cross(z, x), z])
            c = sfm_corners.mean(axis=0)
            c = c - (c @ n + d) * n  # onto the plane
            t = -s * R @ c
            details["z_from"] = "support plane"
        else:
            log.warning("the marker is tilted %.1f deg to the floor plane: is it lying flat?", tilt)
    world = s * sfm_corners @ R.T + t
    details["corner_residual_m"] = float(np.linalg.norm(world - marker.corners(), axis=1).max())
    details["marker_side_sfm_units"] = side
    return WorldFrame(s, R, t, "marker", True, details)


# ----------------------------------------------------------------------------------------------
# support plane


def camera_up(viewmats: list[np.ndarray]) -> np.ndarray:
    """Mean up direction of upright photos (-y of OpenCV cameras), unit."""
    up = -np.mean([V[1, :3] for V in viewmats], axis=0)
    return up / np.linalg.norm(up)


def _largest_plane(
    points: np.ndarray, threshold: float, centers: np.ndarray
) -> tuple[np.ndarray, float, np.ndarray]:
    """(unit normal toward most of the cameras ``centers``, offset, inlier indices) of the
    largest plane (open3d RANSAC; its seed is set by the caller)."""
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    (a, b, c, d), inl = pcd.segment_plane(
        distance_threshold=float(threshold), ransac_n=3, num_iterations=2000
    )
    n = np.array([a, b, c], float)
    scale = float(np.linalg.norm(n))
    n, d = n / scale, float(d) / scale
    if np.median(centers @ n + d) < 0:
        n, d = -n, -d
    return n, d, np.asarray(inl, dtype=int)


def support_plane(
    points: np.ndarray, up: np.ndarray, centers: np.ndarray, threshold: float, seed: int
) -> tuple[np.ndarray, float, np.ndarray]:
    """(unit normal n pointing to the cameras, offset d with n.x + d = 0, inlier mask) of the
    largest near-horizontal plane (open3d RANSAC, planes tried in order of size)."""
    import open3d as o3d

    o3d.utility.random.seed(int(seed))
    remaining = np.arange(len(points))
    for _ in range(5):
        if len(remaining) < 30:
            break
        n, d, inl = _largest_plane(points[remaining], threshold, centers)
        angle = np.degrees(np.arccos(np.clip(n @ up, -1, 1)))
        if angle <= UP_TOLERANCE_DEG:
            mask = np.zeros(len(points), bool)
            mask[remaining[np.asarray(inl)]] = True
            return n, float(d), mask
        remaining = np.delete(remaining, np.asarray(inl))
    raise CaptureError(
        "no floor or table plane was found under the object among the SfM points: photograph "
        "the object standing on a textured floor or table with some of it in view, or pass "
        "--marker with a printed ArUco marker on the floor (built-in furniture: on the floor "
        "in front of it, in view in most photos)"
    )


def plane_frame(
    n: np.ndarray, d: float, object_points: np.ndarray, object_height: float | None, details: dict
) -> WorldFrame:
    """z = n, origin = the foot of the object's centre, x = its footprint's long side, scaled so
    the object's top is ``object_height`` meters above the plane (if given)."""
    import cv2

    z = n / np.linalg.norm(n)
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x0 = np.cross(helper, z)
    x0 /= np.linalg.norm(x0)
    y0 = np.cross(z, x0)
    heights = object_points @ z + d
    flat = np.stack([object_points @ x0, object_points @ y0], axis=1)
    (cx, cy), (w, h), ang = cv2.minAreaRect(flat.astype(np.float32))
    a = np.deg2rad(ang + (90.0 if h > w else 0.0))
    x = np.cos(a) * x0 + np.sin(a) * y0
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    foot = cx * x0 + cy * y0 - d * z  # on the plane
    top = float(np.percentile(heights, 99.5))
    if object_height is not None:
        if top <= 0:
            raise CaptureError(
                "the object's points do not rise above the support plane; "
                "--object-height cannot set the scale"
            )
        s, source, metric = float(object_height) / top, "plane+height", True
    else:
        s, source, metric = 1.0, "plane", False
    details = dict(details, object_height_sfm_units=top)
    return WorldFrame(s, R, -s * R @ foot, source, metric, details)


# ----------------------------------------------------------------------------------------------
# built-in furniture: a wall behind the object, photos from its front


FRONT_GAP_DEG = 150.0
"""Photos whose azimuths around the object leave a gap this wide cover its front only."""
WALL_MAX_TILT_DEG = 20.0  # a wall's normal is within this of horizontal
WALL_FRONT_SHARE = 0.95  # this share of the cameras stand in front of a wall


def azimuth_gap(centers: np.ndarray, look: np.ndarray) -> float:
    """The widest gap (degrees) between the cameras' azimuths around ``look`` (world, z up):
    360 minus the arc a walk around the object covered."""
    d = np.asarray(centers, float)[:, :2] - np.asarray(look, float)[:2]
    az = np.sort(np.degrees(np.arctan2(d[:, 1], d[:, 0])))
    if len(az) < 2:
        return 360.0
    gaps = np.diff(np.concatenate([az, az[:1] + 360.0]))
    return float(gaps.max())


@dataclass
class Wall:
    """The wall behind a built-in object, in the world frame: n.x + d >= 0 in front of it."""

    normal: np.ndarray  # [3] unit, horizontal, toward the cameras
    d: float
    inliers: int

    def distance(self, X: np.ndarray) -> np.ndarray:  # [N, 3] -> [N], > 0 in front
        return np.asarray(X, float) @ self.normal + self.d

    def to_list(self) -> list[float]:
        return [*(float(v) for v in self.normal), float(self.d)]


def wall_plane(
    points: np.ndarray,
    centers: np.ndarray,
    look: np.ndarray,
    threshold: float,
    reach: float,
    seed: int,
) -> Wall | None:
    """The wall behind an object photographed from its front (world frame, z up, floor at
    z = 0): among the large planes of the SfM points (open3d RANSAC, tried in order of size),
    the first that is vertical, has the cameras (``WALL_FRONT_SHARE`` of them) and the look-at
    point in front of it and lies within ``reach`` behind that point. The fronts of the object
    fail the look-at test (the object's centre is behind them), its sides the camera test.
    None when the photos go round the object (``azimuth_gap`` under ``FRONT_GAP_DEG``) or no
    plane qualifies."""
    import open3d as o3d

    if azimuth_gap(centers, look) < FRONT_GAP_DEG:
        return None
    o3d.utility.random.seed(int(seed))
    remaining = np.flatnonzero(points[:, 2] > threshold)  # not the floor
    for _ in range(8):
        if len(remaining) < 50:
            break
        n, d, inl = _largest_plane(points[remaining], threshold, centers)
        tilt = float(np.degrees(np.arcsin(np.clip(abs(n[2]), 0, 1))))
        front = float(np.mean(centers @ n + d > 0))
        behind = float(look @ n + d)
        if len(inl) < 50:
            break
        if tilt <= WALL_MAX_TILT_DEG and front >= WALL_FRONT_SHARE and 0 < behind < reach:
            n = np.array([n[0], n[1], 0.0])  # upright: gravity comes from the floor or marker
            n /= np.linalg.norm(n)
            d = float(-(points[remaining[inl]] @ n).mean())
            return Wall(n, d, len(inl))
        remaining = np.delete(remaining, inl)
    return None


def in_front_of_wall(points: np.ndarray, wall: Wall | None, margin: float) -> np.ndarray:
    """[N] bool: the points more than ``margin`` in front of the wall (all, without one)."""
    if wall is None:
        return np.ones(len(points), bool)
    return wall.distance(points) > margin


def clip_to_wall(region, wall: Wall | None):
    """The object's box (``structuregs.sfm.masks.ObjectRegion``) cut back to end at the wall,
    when one of its horizontal axes faces the wall (within 30 degrees); else unchanged."""
    if wall is None:
        return region
    R, half = region.R, region.half.copy()
    dots = np.array([R[:, a] @ wall.normal for a in (0, 1)])
    a = int(np.argmax(np.abs(dots)))
    if abs(dots[a]) < np.cos(np.radians(30.0)):
        return region
    u = R[:, a] * np.sign(dots[a])  # the box axis toward the front
    back = wall.distance((region.center - half[a] * u)[None])[0]
    if back >= 0:
        return region
    cut = -back / abs(dots[a])  # along u, behind the wall
    cut = min(cut, 1.8 * half[a])
    half[a] -= cut / 2
    return replace(region, center=region.center + u * cut / 2, half=half)
