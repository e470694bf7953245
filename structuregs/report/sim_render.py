"""Render an exported MJCF in MuJoCo (offscreen, EGL) sweeping its joints from lower to upper limit."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from structuregs.errors import AssetError


def _free_camera(model, data):
    import mujoco

    cam = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(model, cam)
    # Frame the object, not the floor: world corners of every non-plane geom's local AABB.
    corners = []
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    for g in range(model.ngeom):
        if int(model.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_PLANE):
            continue
        center, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        local = center + signs * half
        R = data.geom_xmat[g].reshape(3, 3)
        corners.append(local @ R.T + data.geom_xpos[g])
    if corners:
        pts = np.concatenate(corners)
        lo, hi = pts.min(0), pts.max(0)
        cam.lookat[:] = 0.5 * (lo + hi)
        cam.distance = 1.3 * float(np.linalg.norm(hi - lo)) + 1e-3
    cam.azimuth = 135.0
    cam.elevation = -25.0
    return cam


def joint_sweep_frames(
    model_path: Path | str,
    n_frames: int = 8,
    width: int = 320,
    height: int = 240,
    azimuth: float = 135.0,
    elevation: float = -25.0,
    azimuth_from_motion: bool = True,
) -> list[np.ndarray]:
    """Frames [H, W, 3] uint8 with every limited hinge/slide joint moved together from its lower to
    its upper limit. With ``azimuth_from_motion`` the camera faces the side the parts move toward
    (``azimuth`` is used when nothing moves sideways). Raises AssetError if it does not compile."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco

    path = Path(model_path)
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except Exception as e:  # mujoco raises ValueError with the compiler message
        raise AssetError(f"{path}: MuJoCo could not compile it for the report: {e}") from e
    data = mujoco.MjData(model)
    movable = [
        j
        for j in range(model.njnt)
        if int(model.jnt_type[j])
        in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        and model.jnt_limited[j]
    ]
    mujoco.mj_forward(model, data)
    cam = _free_camera(model, data)
    cam.azimuth, cam.elevation = azimuth, elevation
    if azimuth_from_motion and movable:
        # Look from the side the parts move toward (a drawer's front, a door's swing side).
        def _pose(s: float) -> np.ndarray:
            for j in movable:
                lo, hi = model.jnt_range[j]
                data.qpos[model.jnt_qposadr[j]] = lo + s * (hi - lo)
            mujoco.mj_forward(model, data)
            return data.geom_xpos.copy()

        d = (_pose(1.0) - _pose(0.0)).sum(0)
        if np.hypot(d[0], d[1]) > 1e-6:
            cam.azimuth = float(np.degrees(np.arctan2(-d[1], -d[0]))) + 35.0
    frames = []
    with mujoco.Renderer(model, height, width) as renderer:
        for s in np.linspace(0.0, 1.0, n_frames):
            for j in movable:
                lo, hi = model.jnt_range[j]
                data.qpos[model.jnt_qposadr[j]] = lo + s * (hi - lo)
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=cam)
            frames.append(renderer.render().copy())
    return frames
