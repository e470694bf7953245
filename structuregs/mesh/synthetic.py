"""Synthetic inputs for the mesh stage: Gaussians laid on a known mesh, and exact depth views
ray-cast from a mesh (the "depth from any source" path of ``mesh_from_views``). Used by tests
and benchmarks; deterministic for a given seed."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from structuregs.capture.types import Camera
from structuregs.model.types import PartGaussians

SH_C0 = 0.28209479177387814  # degree-0 SH constant (gsplat / 3DGS)


def gaussians_on_mesh(
    mesh,
    n: int,
    color=(0.7, 0.7, 0.7),
    seed: int = 0,
    tangent_scale: float = 0.6,
    flatness: float = 0.1,
    opacity: float = 0.99,
) -> PartGaussians:
    """``n`` flat Gaussians on the surface of ``mesh``: means sampled uniformly by area, a disc
    covariance in the face plane with std ``tangent_scale`` x the mean sample spacing
    (sqrt(area / n)) and ``flatness`` x that along the normal, one color (SH degree 0)."""
    import trimesh

    pts, fi = trimesh.sample.sample_surface(mesh, n, seed=seed)
    nrm = np.asarray(mesh.face_normals)[fi]
    st = tangent_scale * np.sqrt(mesh.area / n)
    nn = nrm[:, :, None] * nrm[:, None, :]
    cov = st**2 * (np.eye(3)[None] - nn) + (flatness * st) ** 2 * nn
    sh = np.zeros((n, 1, 3))
    sh[:, 0] = (np.asarray(color, float) - 0.5) / SH_C0
    return PartGaussians(
        means=np.asarray(pts, float), covars=cov, opacities=np.full(n, opacity), sh=sh
    )


def raycast_views(mesh, cameras: Sequence[Camera], color=(0.7, 0.7, 0.7)):
    """Exact z-depth, a binary alpha and a flat color of ``mesh`` seen from each camera."""
    from structuregs.mesh.tsdf import RenderedView

    out = []
    for cam in cameras:
        H, W = cam.height, cam.width
        u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
        dirs = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(cam.K).T
        R, C = cam.viewmat[:3, :3], cam.center
        dw = (dirs @ R).reshape(-1, 3)
        dw /= np.linalg.norm(dw, axis=1, keepdims=True)
        loc, ray, _ = mesh.ray.intersects_location(
            np.repeat(C[None], H * W, 0), dw, multiple_hits=False
        )
        z: np.ndarray = np.zeros(H * W)
        z[ray] = ((loc - C) @ R.T)[:, 2]
        z = z.reshape(H, W)
        rgb = np.zeros((H, W, 3))
        rgb[z > 0] = color
        out.append(RenderedView(cam, rgb, z, (z > 0).astype(np.float64)))
    return out
