"""The capture's depth maps in fusion: a part's pixels integrate the measured depth where it
agrees with the part's render, floating renders give no depth, transparent pixels do not carve
behind a measured surface, and a thin part's surface a little outside its fitted box is kept."""

import dataclasses

import numpy as np
import pytest
import trimesh

from structuregs.capture.types import Camera
from structuregs.mesh import MeshConfig, hemisphere_cameras, mesh_from_views
from structuregs.mesh.cameras import intrinsics
from structuregs.mesh.fusion import _make_grid, _with_measured
from structuregs.mesh.part_render import RenderedView
from structuregs.mesh.synthetic import raycast_views
from structuregs.mesh.tsdf import resample_depth
from structuregs.model.types import OrientedBox


def _view(depth: np.ndarray, alpha: np.ndarray, measured: np.ndarray) -> RenderedView:
    h, w = depth.shape
    cam = Camera(K=intrinsics(w, h, 40.0), viewmat=np.eye(4), width=w, height=h)
    return RenderedView(cam, np.zeros((h, w, 3)), depth, alpha, measured_depth=measured)


def test_measured_depth_replaces_agreeing_pixels_only():
    cfg = MeshConfig()
    box = OrientedBox(np.array([0, 0, 1.0]), np.eye(3), np.full(3, 0.5))
    grid = _make_grid(box, cfg)
    tol = cfg.measured_tol_voxels * grid.voxel
    depth = np.full((4, 4), 1.0)
    alpha = np.ones((4, 4))
    alpha[3] = 0.0  # the last row: the part is transparent there
    dm = np.zeros((4, 4))
    dm[0] = 1.0 + 0.5 * tol  # agrees: the part's own surface, measured
    dm[1] = 1.0 - 3 * tol  # nearer: another surface occludes the part
    dm[2] = 1.0 + 3 * tol  # farther: the part floats in space seen empty
    dm[3, :2] = 1.2  # transparent, a surface measured behind: no carving there
    v = _view(depth, alpha, dm)
    fg0 = alpha >= cfg.alpha_threshold
    carve0 = ~fg0
    fg, carve, d = _with_measured(v, fg0, carve0, grid, cfg)
    assert fg[0].all() and np.allclose(d[0], dm[0])
    assert fg[1].all() and np.allclose(d[1], 1.0)  # occluded: keeps its rendered depth
    assert not fg[2].any()
    assert not carve[3, :2].any() and carve[3, 2:].all()  # unknown depth: carves as before
    off = dataclasses.replace(cfg, carve_behind_measured=True)
    assert _with_measured(v, fg0, carve0, grid, off)[1][3].all()


def test_resample_depth_keeps_unknown_pixels_unknown():
    d = np.array([[1.0, 0.0], [np.nan, 2.0]])
    r = resample_depth(d, 4, 4)
    assert r.shape == (4, 4)
    assert np.allclose(r[:2, :2], 1.0) and np.allclose(r[2:, 2:], 2.0)
    assert (r[:2, 2:] == 0).all() and (r[2:, :2] == 0).all()


def test_thin_part_surface_outside_its_box_is_kept():
    # a door 2 cm thick; its Gaussians (hence its render and its fitted box) sit 2 cm behind
    # the surface that the capture's depth maps measure
    true = trimesh.creation.box(extents=[0.4, 0.02, 0.5]).apply_translation([0, 0, 0.25])
    shifted = true.copy().apply_translation([0, 0.02, 0])
    box = OrientedBox(np.array([0, 0.02, 0.25]), np.eye(3), np.array([0.2, 0.01, 0.25]))
    cams = hemisphere_cameras(16, center=(0, 0, 0.25), radius=1.2, width=48, height=48)
    views = raycast_views(shifted, cams)
    for v, m in zip(views, raycast_views(true, cams)):
        v.measured_depth = m.depth
    cfg = MeshConfig(voxel_fraction=1 / 48, face_budget=0)
    mesh = mesh_from_views(views, box, cfg)
    voxel = mesh.metadata["structuregs"]["voxel_size"]
    assert mesh.bounds[0][1] < -0.01 + voxel  # the measured front face, not the box's
    pts = trimesh.sample.sample_surface(true, 3000, seed=0)[0]
    _, dist, _ = trimesh.proximity.closest_point(mesh, pts)
    assert np.mean(dist) < voxel
    cut = mesh_from_views(views, box, dataclasses.replace(cfg, measured_clip_voxels=0.5))
    assert cut.bounds[0][1] > 0.01 - voxel  # the tight box cuts the front face off


def test_never_seen_underside_closes_at_the_lowest_measured_surface():
    # a block shot from above, in a fitted box that reaches 5 cm below it: the underside is
    # never seen; with depth maps it closes at the lowest measured surface, not the box face
    src = trimesh.creation.box(extents=[0.3, 0.3, 0.2]).apply_translation([0, 0, 0.1])
    box = OrientedBox(np.array([0, 0, 0.075]), np.eye(3), np.array([0.15, 0.15, 0.125]))
    cams = hemisphere_cameras(16, center=(0, 0, 0.1), radius=1.2, width=48, height=48)
    cams = [c for c in cams if c.center[2] > 0.45]  # high views: the block's foot hides
    views = raycast_views(src, cams)
    for v in views:
        v.measured_depth = v.depth.copy()
    cfg = MeshConfig(voxel_fraction=1 / 48, face_budget=0)
    mesh = mesh_from_views(views, box, cfg)
    voxel = mesh.metadata["structuregs"]["voxel_size"]
    # the band behind the lowest measured side-wall pixels reaches a few voxels lower
    assert -4 * voxel < mesh.bounds[0][2] < voxel
    boxed = mesh_from_views(views, box, dataclasses.replace(cfg, clip_to_measured=False))
    assert boxed.bounds[0][2] < -0.05 + voxel  # 8 voxels below


def test_thin_wall_seen_from_both_sides_survives_the_measured_carving():
    # a panel thinner than a voxel, seen from both sides: oblique rays pass within a voxel of it
    # in front of the measured surface; carving those would dissolve it
    wall = trimesh.creation.box(extents=[0.6, 0.01, 0.4]).apply_translation([0, 0, 0.2])
    box = OrientedBox(np.array([0, 0, 0.2]), np.eye(3), np.array([0.3, 0.005, 0.2]))
    cams = hemisphere_cameras(24, center=(0, 0, 0.2), radius=1.2, width=48, height=48)
    views = raycast_views(wall, cams)
    measured = [(v.camera, v.depth) for v in views]
    for v in views:
        v.measured_depth = v.depth.copy()
    cfg = MeshConfig(voxel_fraction=1 / 40, face_budget=0)
    pts = trimesh.sample.sample_surface(wall, 2000, seed=0)[0]

    def coverage(c: MeshConfig) -> float:
        mesh = mesh_from_views(views, box, c, observed=measured)
        _, dist, _ = trimesh.proximity.closest_point(mesh, pts)
        return float(np.mean(dist < mesh.metadata["structuregs"]["voxel_size"]))

    assert coverage(cfg) > 0.9
    assert coverage(dataclasses.replace(cfg, observed_margin_voxels=1.0)) < 0.8


def test_measured_depth_settings_are_checked():
    with pytest.raises(ValueError, match="extent_percentile"):
        MeshConfig(extent_percentile=50)
    with pytest.raises(ValueError, match="observed_margin_voxels"):
        MeshConfig(observed_margin_voxels=-1)
