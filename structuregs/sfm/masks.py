"""Object masks without a learned model: 3D seeds from the SfM points, GrabCut per photo,
a visual hull vote across the photos of a state, then GrabCut again inside the hull.

1. The object's points: SfM points above the support plane, near the cameras' common look-at
   point, the DBSCAN cluster nearest it. Their box (upright, on the floor) bounds the object.
   Points under the floor around the object mean a model folded onto itself (look-alike sides
   matched to each other): that is an error, not a mask to make (``check_above_floor``).
2. Per photo, GrabCut (OpenCV) starts from: definite background outside the projected box and
   at the photo's own keypoints of room points (the floor around the object's foot above all);
   definite object at its keypoints of object points; probable object inside the hull of the
   projected object points; probable background elsewhere in the box.
3. Consistency: a voxel grid over the box keeps the voxels that project inside the masks of at
   least ``HULL_VOTE`` of the photos that see them (a vote, so one bad mask cannot carve the
   object away). Each photo's hull silhouette then re-seeds GrabCut: a region the other photos
   do not support becomes probable background, a region they do becomes probable object.
4. Reliability: each final mask against its hull silhouette, one way at a time. The voted
   hull holds the object, and more: the voxels of a concave place (the wedge between an open
   door and the body) and the coarse grid's rim stay in it, so even a right mask leaves part of
   its silhouette uncovered (6-25 % on PartNet 40147, whose masks are 0.97 IoU with the true
   ones). A mask is unreliable when more than ``OUTSIDE_MAX`` of it lies outside the hull (it
   took in something the other photos do not support) or when it leaves ``SHORT_EXCESS`` more
   of its silhouette uncovered than the state's median photo does (it lost a piece that the
   others see). Such photos are listed in the report; the whole set is flagged when many are.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from structuregs.errors import CaptureError

HULL_VOTE = 0.8
HULL_RESOLUTION = 72  # voxels along the box's longest side
OUTSIDE_MAX = 0.05  # share of a mask outside its hull silhouette (right masks: at most 0.019)
SHORT_EXCESS = 0.2  # uncovered share of the silhouette above the state's median photo's
UNRELIABLE_SHARE = 0.2  # the set is flagged when more photos than this are unreliable
GRABCUT_MAX_SIDE = 400  # GrabCut's window is downscaled to this size (masks are upsampled back)
SHEET_FILE = "sfm/masks.jpg"  # the contact sheet of every photo's mask, in the capture folder
BELOW_FLOOR_MAX = 0.2  # share of the points around the object's foot that may lie under the floor


@dataclass
class ObjectRegion:
    """Upright box of the object in the world frame (z up, the support plane at z = 0)."""

    center: np.ndarray  # [3]
    R: np.ndarray  # [3, 3] columns: box axes in world (the third is +z)
    half: np.ndarray  # [3] half extents
    point_index: np.ndarray  # indices of the object's SfM points

    def corners(self) -> np.ndarray:  # [8, 3]
        s = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        return self.center + (s * self.half) @ self.R.T

    def contains(self, X: np.ndarray, pad: float = 0.0) -> np.ndarray:
        local = (np.asarray(X) - self.center) @ self.R
        return np.all(np.abs(local) <= self.half * (1 + pad), axis=1)


@dataclass(frozen=True)
class HullAgreement:
    """A mask against its photo's hull silhouette: IoU, the share of the mask outside the
    silhouette, and the share of the silhouette the mask leaves uncovered."""

    iou: float
    outside: float
    short: float

    @staticmethod
    def of(mask: np.ndarray, silhouette: np.ndarray) -> HullAgreement:
        m, s = mask.sum(), silhouette.sum()
        return HullAgreement(
            iou(mask, silhouette),
            float((mask & ~silhouette).sum() / m) if m else 0.0,
            float((silhouette & ~mask).sum() / s) if s else 0.0,
        )


def disagreeing(agreement: dict[str, HullAgreement]) -> list[str]:
    """The photos of one state whose masks the others' hull does not support (module doc, 4)."""
    if not agreement:
        return []
    median_short = float(np.median([a.short for a in agreement.values()]))
    return sorted(
        n
        for n, a in agreement.items()
        if a.outside > OUTSIDE_MAX or a.short > median_short + SHORT_EXCESS
    )


@dataclass
class MaskReport:
    method: str
    agreement: dict[str, HullAgreement] = field(default_factory=dict)
    unreliable: list[str] = field(default_factory=list)
    reliable: bool = True
    user_masks: int = 0

    def to_dict(self) -> dict:
        items = sorted(self.agreement.items())
        ious = [a.iou for _, a in items]

        def per_photo(key: str) -> dict[str, float]:
            return {n: round(float(getattr(a, key)), 4) for n, a in items}

        return {
            "method": self.method,
            "reliable": self.reliable,
            "user_masks": self.user_masks,
            "unreliable_photos": self.unreliable,
            "iou_with_hull": per_photo("iou"),
            "outside_hull": per_photo("outside"),
            "short_of_hull": per_photo("short"),
            "iou_with_hull_mean": float(np.mean(ious)) if ious else None,
            "iou_with_hull_min": float(np.min(ious)) if ious else None,
        }


def object_region(
    points: np.ndarray, look_at: np.ndarray, scene_scale: float, seed: int = 0
) -> ObjectRegion:
    """The object's SfM points and upright box. ``points`` in the world frame (floor at z = 0);
    ``scene_scale``: the cameras' median distance to the look-at point (sets the radii)."""
    import cv2
    from sklearn.cluster import DBSCAN

    z_min = 0.01 * scene_scale
    foot = np.array([look_at[0], look_at[1]])
    horiz = np.linalg.norm(points[:, :2] - foot, axis=1)
    check_above_floor(points[horiz < 0.5 * scene_scale], scene_scale)
    cand = np.flatnonzero(
        (points[:, 2] > z_min) & (horiz < 0.8 * scene_scale) & (points[:, 2] < 1.5 * scene_scale)
    )
    if len(cand) < 20:
        raise CaptureError(
            f"only {len(cand)} SfM points stand above the floor near the photos' centre: the "
            "object is not textured enough or not in the middle of the photos; keep the object "
            "centred and fill a good part of each photo with it"
        )
    P = points[cand]
    # DBSCAN radius from the points' own spacing (8th neighbour), so it follows the SfM density
    from sklearn.neighbors import NearestNeighbors

    k = min(8, len(P) - 1)
    dk = NearestNeighbors(n_neighbors=k + 1).fit(P).kneighbors(P)[0][:, -1]
    eps = float(np.percentile(dk, 75)) * 2.0
    labels = DBSCAN(eps=eps, min_samples=5).fit_predict(P)
    best, best_score = None, np.inf
    for lab in set(labels) - {-1}:
        sel = labels == lab
        if sel.sum() < 10:
            continue
        d = np.linalg.norm(np.median(P[sel][:, :2], axis=0) - foot)
        score = d / np.sqrt(sel.sum())  # near the look-at point, and big
        if score < best_score:
            best, best_score = lab, score
    if best is None:
        raise CaptureError(
            "the SfM points near the photos' centre form no object cluster; "
            "photograph the object from closer, with more texture in view"
        )
    # parts of the object that DBSCAN split off (a sparse open drawer, a thin lid) join it when
    # they come within a few radii of it
    from scipy.spatial import cKDTree

    keep = labels == best
    tree = cKDTree(P[keep])
    for lab in set(labels) - {-1, best}:
        sel = labels == lab
        if sel.sum() >= 5 and tree.query(P[sel], k=1)[0].min() < 4 * eps:
            keep |= sel
    idx = cand[keep]
    Q = points[idx]
    lo, hi = np.percentile(Q, 0.5, axis=0), np.percentile(Q, 99.5, axis=0)
    core = Q[np.all((lo <= Q) & (hi >= Q), axis=1)]
    (cx, cy), (w, h), ang = cv2.minAreaRect(core[:, :2].astype(np.float32))
    a = np.deg2rad(ang)
    R = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    top = float(hi[2])
    margin = 0.06 * max(w, h, top)
    half = np.array([w / 2 + margin, h / 2 + margin, top / 2 + margin / 2])
    return ObjectRegion(np.array([cx, cy, top / 2]), R, half, idx)


def check_above_floor(points: np.ndarray, scene_scale: float) -> None:
    """The SfM points around the object's foot (world frame, floor at z = 0) stand on the floor,
    not under it. A model folded onto itself breaks this: when the object's sides look alike
    (the same texture or print on each) and the floor is too plain to tell the photos apart,
    photos of one side are matched to photos of another, half the cameras are posed on the wrong
    side, and the object's points are triangulated under the floor (78 % of them in a test-bed
    drawer on a plain floor; 0.3 % in a correct model)."""
    if len(points) < 20:
        return
    below = float(np.mean(points[:, 2] < -0.02 * scene_scale))
    if below > BELOW_FLOOR_MAX:
        raise CaptureError(
            f"{100 * below:.0f} % of the SfM points around the object lie under the floor: the "
            "photos were matched to look-alike views (sides of the object that look the same) "
            "and the camera poses are wrong; put something textured on the floor around the "
            "object (newspapers, a patterned rug) so that the photos of each side differ"
        )


def _polygon_mask(shape, pts: np.ndarray) -> np.ndarray:
    import cv2

    m = np.zeros(shape, np.uint8)
    if len(pts) >= 3:
        hull = cv2.convexHull(np.round(pts).astype(np.int32))
        cv2.fillConvexPoly(m, hull, 1)
    return m.astype(bool)


def _discs(shape, pts: np.ndarray, radius: int) -> np.ndarray:
    import cv2

    m = np.zeros(shape, np.uint8)
    for x, y in np.round(pts).astype(int):
        if 0 <= x < shape[1] and 0 <= y < shape[0]:
            cv2.circle(m, (int(x), int(y)), radius, 1, -1)
    return m.astype(bool)


def _grabcut(rgb: np.ndarray, seeds: np.ndarray, seed: int) -> np.ndarray:
    """GrabCut (OpenCV) from a seed label image (cv2.GC_*), on the window around the uncertain
    labels (plus a band of background for its colour model), at most GRABCUT_MAX_SIDE pixels."""
    import cv2

    H, W = seeds.shape
    unsure = seeds != cv2.GC_BGD
    if not ((seeds == cv2.GC_FGD) | (seeds == cv2.GC_PR_FGD)).any():
        return np.zeros((H, W), bool)
    ys, xs = np.nonzero(unsure)
    pad = int(0.25 * max(ys.max() - ys.min(), xs.max() - xs.min()) + 8)
    y0, y1 = max(0, ys.min() - pad), min(H, ys.max() + 1 + pad)
    x0, x1 = max(0, xs.min() - pad), min(W, xs.max() + 1 + pad)
    img, lab = rgb[y0:y1, x0:x1], seeds[y0:y1, x0:x1]
    h, w = lab.shape
    f = min(1.0, GRABCUT_MAX_SIDE / max(h, w))
    if f < 1.0:
        img = cv2.resize(img, (round(w * f), round(h * f)), interpolation=cv2.INTER_AREA)
        lab = cv2.resize(lab, (img.shape[1], img.shape[0]), interpolation=cv2.INTER_NEAREST)
    lab = np.ascontiguousarray(lab)
    cv2.setRNGSeed(int(seed))
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    # OpenCV's stub wants a rect; the binding takes None, as GC_INIT_WITH_MASK ignores it
    cv2.grabCut(np.ascontiguousarray(img[..., ::-1]), lab, None, bgd, fgd, 5, cv2.GC_INIT_WITH_MASK)  # type: ignore[call-overload]
    cut = ((lab == cv2.GC_FGD) | (lab == cv2.GC_PR_FGD)).astype(np.uint8)
    if f < 1.0:
        cut = cv2.resize(cut.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR) > 0.5
    out = np.zeros((H, W), bool)
    out[y0:y1, x0:x1] = cut.astype(bool)
    return _clean(out)


def _clean(mask: np.ndarray) -> np.ndarray:
    """Keep the largest connected region and fill its holes smaller than 1 % of it."""
    import cv2

    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return mask
    keep = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    m = lab == keep
    inv = (~m).astype(np.uint8)
    n2, lab2, stats2, _ = cv2.connectedComponentsWithStats(inv, connectivity=4)
    area = m.sum()
    for i in range(1, n2):
        x, y, w, h, a = stats2[i]
        touches = x == 0 or y == 0 or x + w == m.shape[1] or y + h == m.shape[0]
        if not touches and a < 0.01 * area:
            m[lab2 == i] = True
    return m


def _seeds(
    shape,
    box_px: np.ndarray,
    obj_px: np.ndarray,
    obj_kp: np.ndarray,
    bg_kp: np.ndarray,
    prior: np.ndarray | None,
) -> np.ndarray:
    import cv2

    H, W = shape
    r = max(2, round(0.006 * max(H, W)))
    box = _polygon_mask(shape, box_px)
    box = cv2.dilate(box.astype(np.uint8), np.ones((2 * r + 1, 2 * r + 1), np.uint8)).astype(bool)
    lab = np.full(shape, cv2.GC_BGD, np.uint8)
    lab[box] = cv2.GC_PR_BGD
    if prior is None:
        lab[box & _polygon_mask(shape, obj_px)] = cv2.GC_PR_FGD
    else:
        lab[box & prior] = cv2.GC_PR_FGD
    lab[_discs(shape, bg_kp, r) & box] = cv2.GC_BGD
    lab[_discs(shape, obj_kp, r)] = cv2.GC_FGD
    return lab


def _project(K: np.ndarray, V: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cam = X @ V[:3, :3].T + V[:3, 3]
    z = cam[:, 2]
    uv = cam @ K.T
    with np.errstate(divide="ignore", invalid="ignore"):
        return uv[:, :2] / uv[:, 2:3], z


def _hull_silhouettes(
    region: ObjectRegion, views: list[tuple[np.ndarray, np.ndarray]], masks: list[np.ndarray]
) -> list[np.ndarray]:
    """Voted visual hull over the region's box, re-projected into every view."""
    import cv2

    n = HULL_RESOLUTION
    steps = np.maximum(2, np.round(n * region.half / region.half.max())).astype(int)
    axes = [np.linspace(-1, 1, s) * h for s, h in zip(steps, region.half)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    X = region.center + g @ region.R.T
    inside = np.zeros(len(X), int)
    seen = np.zeros(len(X), int)
    H, W = masks[0].shape
    for (K, V), m in zip(views, masks):
        uv, z = _project(K, V, X)
        u, v = np.floor(uv[:, 0]).astype(int), np.floor(uv[:, 1]).astype(int)
        ok = (z > 0) & (u >= 0) & (v >= 0) & (u < W) & (v < H)
        seen += ok
        inside[ok] += m[v[ok], u[ok]]
    occ = X[(seen > 0) & (inside >= HULL_VOTE * np.maximum(seen, 1))]
    voxel = float(2 * region.half.max() / (n - 1))
    out = []
    for K, V in views:
        sil: np.ndarray = np.zeros((H, W), np.uint8)
        uv, z = _project(K, V, occ)
        ok = z > 0
        if ok.any():
            u = np.round(uv[ok, 0]).astype(int)
            v = np.round(uv[ok, 1]).astype(int)
            keep = (u >= 0) & (v >= 0) & (u < W) & (v < H)
            sil[v[keep], u[keep]] = 1
            # close the gaps between voxel centres: a disc of the median projected voxel size
            r = int(np.clip(np.ceil(0.75 * K[0, 0] * voxel / np.median(z[ok])), 1, 50))
            disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
            sil = cv2.dilate(sil, disc)
        out.append(sil.astype(bool))
    return out


def iou(a: np.ndarray, b: np.ndarray) -> float:
    u = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / u) if u else 1.0


def auto_masks(
    images: dict[str, np.ndarray],
    cams: dict[str, tuple[np.ndarray, np.ndarray]],
    region: ObjectRegion,
    points: np.ndarray,
    keypoints: dict[str, tuple[np.ndarray, np.ndarray]],
    seed: int = 0,
    progress=None,
) -> tuple[dict[str, np.ndarray], dict[str, HullAgreement]]:
    """Masks for the photos of ONE state -> ({name: mask [H, W] bool}, {name: the mask against
    the voted hull}). ``points``: world-frame SfM points; ``keypoints``: per photo (pixels [M, 2],
    point index [M]) of its observations."""
    names = sorted(images)
    obj = np.zeros(len(points), bool)
    obj[region.point_index] = True
    # room points near the object may be parts of it that the cluster missed, so they seed no
    # background; except on the floor, where the object's foot meets the room
    floor = points[:, 2] < 0.02 * 2 * region.center[2]
    near = region.contains(points, pad=0.5) & ~floor
    first: dict[str, np.ndarray] = {}
    ctx = {}
    for k, name in enumerate(names):
        K, V = cams[name]
        img = images[name]
        box_px, _ = _project(K, V, region.corners())
        obj_px, zo = _project(K, V, points[obj])
        obj_px = obj_px[zo > 0]
        xy, idx = keypoints.get(name, (np.zeros((0, 2)), np.zeros(0, int)))
        obj_kp = xy[obj[idx]]
        bg_kp = xy[~obj[idx] & ~near[idx]]
        ctx[name] = (box_px, obj_px, obj_kp, bg_kp)
        first[name] = _grabcut(
            img, _seeds(img.shape[:2], box_px, obj_px, obj_kp, bg_kp, None), seed + k
        )
        if progress:
            progress(k + 1, 2 * len(names))
    views = [cams[n] for n in names]
    sils = _hull_silhouettes(region, views, [first[n] for n in names])
    final, scores = {}, {}
    for k, (name, sil) in enumerate(zip(names, sils)):
        img = images[name]
        box_px, obj_px, obj_kp, bg_kp = ctx[name]
        m = _grabcut(img, _seeds(img.shape[:2], box_px, obj_px, obj_kp, bg_kp, sil), seed + k)
        final[name] = m
        scores[name] = HullAgreement.of(m, sil)
        if progress:
            progress(len(names) + k + 1, 2 * len(names))
    return final, scores


def user_mask(
    masks_dir: Path, state: str, photo_name: str, size: tuple[int, int]
) -> np.ndarray | None:
    """The user's mask of a photo (``masks/<state>/<stem>.png``, resized to ``size`` (W, H)),
    or None when there is none."""
    from PIL import Image

    stem = Path(photo_name).stem
    for cand in (masks_dir / state / f"{stem}.png", masks_dir / state / f"{photo_name}.png"):
        if cand.is_file():
            try:
                with Image.open(cand) as im:
                    m = im.convert("L").resize(size, Image.Resampling.NEAREST)
            except OSError as e:
                raise CaptureError(f"mask {cand} cannot be read ({e})") from e
            arr = np.asarray(m) > 127
            if not arr.any():
                raise CaptureError(
                    f"mask {cand} is empty: every photo needs the object marked "
                    "white (> 127); remove the file to segment it automatically"
                )
            return arr
    return None


def contact_sheet(
    images: dict[str, np.ndarray],
    masks: dict[str, np.ndarray],
    scores: dict[str, float],
    unreliable: set[str],
    path: Path,
    thumb: int = 160,
    cols: int = 8,
) -> None:
    """Thumbnails with the background darkened and tinted blue; unreliable masks framed red."""
    import cv2
    from PIL import Image, ImageDraw

    names = sorted(images)
    H, W = next(iter(images.values())).shape[:2]
    tw, th = thumb, max(1, round(thumb * H / W))
    rows = (len(names) + cols - 1) // cols
    sheet = Image.new("RGB", (cols * tw, rows * (th + 14)), (30, 30, 30))
    draw = ImageDraw.Draw(sheet)
    for k, n in enumerate(names):
        img = cv2.resize(images[n], (tw, th), interpolation=cv2.INTER_AREA).astype(np.float32)
        m = cv2.resize(masks[n].astype(np.uint8), (tw, th), interpolation=cv2.INTER_NEAREST) > 0
        img[~m] = img[~m] * 0.3 + np.array([20, 40, 120]) * 0.7
        x, y = (k % cols) * tw, (k // cols) * (th + 14)
        sheet.paste(Image.fromarray(img.clip(0, 255).astype(np.uint8)), (x, y))
        col = (255, 80, 80) if n in unreliable else (200, 200, 200)
        if n in unreliable:
            draw.rectangle([x, y, x + tw - 1, y + th - 1], outline=col, width=3)
        label = n if n not in scores else f"{n} {scores[n]:.2f}"
        draw.text((x + 2, y + th + 1), label[-26:], fill=col)
    path.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(path, quality=88)
