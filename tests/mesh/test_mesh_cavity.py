"""The inside of a drawer seen only through pixels whose blended depths spread too much for a
depth (Gaussians spread in depth) is carved in front of their front depth, not left solid; and
the renderer's front depth sits on the first surface of opaque Gaussians."""

import dataclasses

import numpy as np
import trimesh

from structuregs.mesh import MeshConfig, hemisphere_cameras, mesh_from_views, render_part_views
from structuregs.mesh.fusion import fuse_views
from structuregs.mesh.synthetic import gaussians_on_mesh, raycast_views
from structuregs.model.types import OrientedBox

W, D, H, T = 0.30, 0.24, 0.12, 0.015


def _open_box() -> trimesh.Trimesh:
    outer = trimesh.creation.box(extents=[W, D, H]).apply_translation([0, 0, H / 2])
    inner = trimesh.creation.box(extents=[W - 2 * T, D - 2 * T, H]).apply_translation(
        [0, 0, H / 2 + T]
    )
    return outer.difference(inner)


def _cavity_solid_share(field, grid) -> float:
    """Share of probe points inside the drawer's inside (away from its walls) that are solid."""
    g = np.stack(
        np.meshgrid(
            np.linspace(-W / 2 + 2 * T, W / 2 - 2 * T, 8),
            np.linspace(-D / 2 + 2 * T, D / 2 - 2 * T, 6),
            np.linspace(2 * T, H - T, 5),
            indexing="ij",
        ),
        -1,
    ).reshape(-1, 3)
    local = (g - np.asarray(grid.box.center)) @ np.asarray(grid.box.rotation)
    idx = np.floor((local - grid.origin) / grid.voxel).astype(int) + 1  # +1: the padded border
    return float((field[idx[:, 0], idx[:, 1], idx[:, 2]] < 0).mean())


def test_cavity_behind_spread_pixels_is_carved():
    src = _open_box()
    box = OrientedBox(np.array([0, 0, H / 2]), np.eye(3), np.array([W / 2, D / 2, H / 2]) * 1.02)
    cams = hemisphere_cameras(12, center=box.center, radius=1.0, width=48, height=48, fov_deg=40)
    views = raycast_views(src, cams)
    for v in views:  # pixels that see the inside floor or the inner walls: spread too much
        cam = v.camera
        u, w = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
        rays = np.stack([u, w, np.ones_like(u)], -1) @ np.linalg.inv(cam.K).T
        pts = (rays * v.depth[..., None] - cam.viewmat[:3, 3]) @ cam.viewmat[:3, :3]
        inner = (
            (np.abs(pts[..., 0]) < W / 2 - T + 1e-3)
            & (np.abs(pts[..., 1]) < D / 2 - T + 1e-3)
            & (pts[..., 2] > T - 1e-3)
            & (v.depth > 0)
        )
        v.depth_std = np.where(inner, 1.0, 0.0)
        v.front_depth = v.depth.copy()
    cfg = MeshConfig(voxel_fraction=1 / 48, face_budget=2000)
    solid = fuse_views(views, box, dataclasses.replace(cfg, carve_front=False))
    carved = fuse_views(views, box, cfg)
    assert _cavity_solid_share(solid[0], solid[3]) > 0.5  # unseen: solid
    assert _cavity_solid_share(carved[0], carved[3]) < 0.05
    mesh = mesh_from_views(views, box, cfg)
    assert mesh.is_watertight
    assert mesh.volume < 1.5 * src.volume  # the walls, not the filled box (4.6x the walls)


def test_front_depth_is_the_first_surface_of_a_blend():
    # an opaque back plate and, 6 cm in front of it, a translucent one: the expected depth lies
    # between them, the front depth near the front plate
    back = trimesh.creation.box(extents=[0.3, 0.3, 0.004])
    front = back.copy().apply_translation([0, 0, 0.06])
    g_back = gaussians_on_mesh(back, 3000, seed=0)
    g_front = gaussians_on_mesh(front, 1000, seed=1, opacity=0.08)
    g = dataclasses.replace(
        g_back,
        means=np.vstack([g_back.means, g_front.means]),
        covars=np.vstack([g_back.covars, g_front.covars]),
        opacities=np.concatenate([g_back.opacities, g_front.opacities]),
        sh=np.vstack([g_back.sh, g_front.sh]),
    )
    cam = hemisphere_cameras(
        1, radius=1.0, width=32, height=32, fov_deg=10, min_elevation_deg=89, max_elevation_deg=89
    )[0]
    (v,) = render_part_views(g, [cam], MeshConfig())
    z_front, z_back = 1.0 - 0.062, 1.0 - 0.002  # the camera looks straight down from 1 m
    px = v.alpha > 0.9
    assert px.mean() > 0.9
    f, e = np.median(v.front_depth[px]), np.median(v.depth[px])
    assert z_front + 0.02 < e < z_back  # the blend: most of the weight behind the front plate
    assert abs(f - z_front) < 0.5 * (e - z_front), (f, e)  # the front depth: near the front
    assert np.all(v.front_depth[px] <= v.depth[px] + 1e-6)  # a soft minimum, never behind


def test_measured_depth_empties_a_filled_inside():
    # the part's renders say "solid block" (a haze of Gaussians filling the drawer), the
    # capture's depth maps see the open box: the space they see empty is carved out
    src = _open_box()
    block = trimesh.creation.box(extents=[W, D, H]).apply_translation([0, 0, H / 2])
    box = OrientedBox(np.array([0, 0, H / 2]), np.eye(3), np.array([W / 2, D / 2, H / 2]) * 1.02)
    cams = hemisphere_cameras(12, center=box.center, radius=1.0, width=48, height=48, fov_deg=40)
    views = raycast_views(block, cams)
    measured = [(v.camera, v.depth) for v in raycast_views(src, cams)]
    cfg = MeshConfig(voxel_fraction=1 / 48, face_budget=2000)
    filled = fuse_views(views, box, cfg)
    carved = fuse_views(views, box, cfg, observed=measured)
    assert _cavity_solid_share(filled[0], filled[3]) > 0.9
    assert _cavity_solid_share(carved[0], carved[3]) < 0.05
    mesh = mesh_from_views(views, box, cfg, observed=measured)
    assert mesh.is_watertight
    assert mesh.volume < 1.6 * src.volume < 0.5 * block.volume
