import numpy as np
import pytest
from _init_synth import aabb, box_capture, box_state, sphere_cameras
from scipy.spatial.transform import Rotation

from structuregs.errors import FitError
from structuregs.model.types import OrientedBox
from structuregs.model.visual_hull import (
    backproject_depth,
    carve,
    convex_silhouette,
    estimate_bounds,
    visible_voxels,
)

BOX = OrientedBox(
    np.array([0.1, -0.05, 0.2]),
    Rotation.from_rotvec([0.0, 0.0, 0.5]).as_matrix(),
    np.array([0.2, 0.12, 0.08]),
)


@pytest.fixture(scope="module")
def box_views():
    cams = sphere_cameras(24, BOX.center, 1.5, 64, 64)
    return box_state("start", [BOX], cams, depth=True).views


def test_convex_silhouette_of_a_box_matches_dense_point_projection(box_views):
    cam = box_views[0].camera
    mask = convex_silhouette(BOX.corners(), cam)
    # every projected point of the solid box lands on a mask pixel (up to boundary pixels)
    u = np.random.default_rng(0).uniform(-1, 1, (20000, 3))
    pts = BOX.center + (u * BOX.half_extents) @ BOX.rotation.T
    pix, _ = cam.project(pts)
    ij = np.floor(pix).astype(int)
    hit = mask[ij[:, 1], ij[:, 0]]
    assert hit.mean() > 0.98
    # and the mask has no pixel that no point reaches (area agrees)
    seen = np.zeros_like(mask)
    seen[ij[:, 1], ij[:, 0]] = True
    assert (mask & ~seen).sum() <= 0.1 * mask.sum()


def test_hull_of_a_box_contains_it_and_is_tight(box_views):
    lo, hi = estimate_bounds(box_views)
    corners = BOX.corners()
    assert np.all(corners.min(0) >= lo) and np.all(corners.max(0) <= hi)
    hull = carve(box_views, lo, hi, resolution=48)
    vox = hull.voxel_size
    # a hull is a superset: voxel centers inside the box (shrunk by a voxel) are all kept
    g = np.random.default_rng(1).uniform(-1, 1, (3000, 3))
    inside = BOX.center + (g * (BOX.half_extents - vox)) @ BOX.rotation.T
    keys = np.round((inside - hull.origin) / vox).astype(int)
    assert hull.occupancy[keys[:, 0], keys[:, 1], keys[:, 2]].mean() > 0.995
    # ... and tight: volume within 2x of the box (24 views at 64 px), points near the box
    volume = len(hull.points) * vox**3
    assert np.prod(2 * BOX.half_extents) <= volume * 1.05
    assert volume < 2.0 * np.prod(2 * BOX.half_extents)
    assert BOX.contains(hull.points, pad=3 * vox).mean() > 0.95
    assert hull.surface.any() and not hull.surface.all()


def test_tolerance_recovers_a_bad_mask(box_views):
    lo, hi = estimate_bounds(box_views)
    bad = list(box_views)
    v0 = bad[0]
    mask = v0.mask.copy()
    mask[:, : mask.shape[1] // 2 + 4] = False  # half the object cut away in one view
    bad[0] = type(v0)(name=v0.name, rgb=v0.rgb, mask=mask, camera=v0.camera)
    strict = carve(bad, lo, hi, resolution=32, tolerance=0)
    tolerant = carve(bad, lo, hi, resolution=32, tolerance=1)
    good = carve(box_views, lo, hi, resolution=32, tolerance=0)
    assert len(strict.points) < 0.8 * len(good.points)
    assert len(tolerant.points) >= len(good.points)


def test_backprojected_depth_lies_on_the_box(box_views):
    pts = backproject_depth(box_views[3])
    assert len(pts) > 200
    local = np.abs((pts - BOX.center) @ BOX.rotation) / BOX.half_extents
    # on the surface: the largest normalized coordinate is 1
    assert np.abs(local.max(1) - 1).max() < 1e-3


def test_bounds_errors():
    cams = sphere_cameras(4, np.zeros(3), 2.0)
    st = box_state("start", [aabb((-0.1, -0.1, -0.1), (0.1, 0.1, 0.1))], cams)
    with pytest.raises(FitError, match="fewer than two views"):
        estimate_bounds(st.views[:1])
    with pytest.raises(FitError, match="invalid carving bounds"):
        carve(st.views, np.ones(3), np.zeros(3))


def test_depth_of_box_capture_is_consistent_with_masks():
    cap = box_capture([BOX], [BOX], n_views=3, depth=True)
    for v in cap.start.views:
        assert ((v.depth > 0) == v.mask).mean() > 0.97


def test_visible_voxels_drop_the_phantom_under_the_object():
    # cameras well above the object (polar 20-60 deg): a large phantom below it
    cams = sphere_cameras(16, BOX.center, 1.5, 64, 64, polar_deg=(20.0, 60.0))
    views = box_state("start", [BOX], cams).views
    lo, hi = estimate_bounds(views)
    hull = carve(views, lo, hi, resolution=48)
    vis = visible_voxels(hull, views)
    vox = hull.voxel_size
    bottom = BOX.corners()[:, 2].min()
    # the cameras are above the object: the hull reaches below its bottom, the visible part not
    assert hull.points[:, 2].min() < bottom - 6 * vox
    assert hull.points[vis, 2].min() > bottom - 3 * vox
    # first hits are surface voxels, and every side of the box that cameras see is found
    # first hits lie on the surface (or one voxel in: a ray may step past a surface voxel's corner)
    from scipy.spatial import cKDTree

    gap, _ = cKDTree(hull.points[hull.surface]).query(hull.points[vis])
    assert gap.max() <= np.sqrt(3) * vox + 1e-9 and hull.surface[vis].mean() > 0.8
    assert vis.sum() > 0.3 * hull.surface.sum()
    top = hull.points[vis][hull.points[vis, 2] > BOX.corners()[:, 2].max() - vox]
    assert len(top) > 20
