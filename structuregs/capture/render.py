"""MuJoCo renderer for two-state captures with exact ground truth.

``render_capture(asset, out_dir, cfg)`` renders the asset with every movable joint at its start
value (default: lower limit) and at its end value (default: lower + end_fraction * range), from
cameras on the upper hemisphere around the object (PARIS protocol by default: 100 views per
state, 800x800, fx = fy = 1111.1, distance 3 bounding radii), and writes our capture format
(see ``structuregs.capture.io``) plus ``gt.json`` and per-part meshes at state 0.

Alpha is the exact object mask from MuJoCo's segmentation pass (no anti-aliasing); RGB comes
from the multisampled color pass. Lights are fixed in the world and cast no shadows, so the
shading of a surface does not depend on the viewpoint or on where the moving parts are.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from structuregs.capture.render_cameras import (
    cameras_from_file,
    state_cameras,
)
from structuregs.capture.render_config import (
    MAX_IMAGE_SIDE,
    MAX_VIEWS,
    RenderConfig,
)
from structuregs.capture.types import STATE_NAMES, Camera, GroundTruth, GTJoint, GTPart
from structuregs.errors import AssetError, CaptureError
from structuregs.io_utils import atomic_output_dir, check_replaceable, write_json
from structuregs.safety import locks_output

if TYPE_CHECKING:
    from structuregs.capture.assets import LoadedAsset
    from structuregs.capture.room import RoomLayout

# ----------------------------------------------------------------------------------------------
# MuJoCo helpers


def _set_camera(model, cam_id: int, cam: Camera) -> None:
    """Place the model's capture camera at an OpenCV camera (pose + intrinsics).

    MuJoCo cameras look along -z with y up (OpenGL axes). Principal point offsets are given to
    MuJoCo as (W/2 - cx, H/2 - cy): checked against projections in tests/capture.
    """
    import mujoco

    c2w = cam.camtoworld
    R_gl = c2w[:3, :3] @ np.diag([1.0, -1.0, -1.0])
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R_gl).reshape(-1))
    model.cam_pos[cam_id] = c2w[:3, 3]
    model.cam_quat[cam_id] = q
    W, H = cam.width, cam.height
    model.cam_resolution[cam_id] = [W, H]
    model.cam_sensorsize[cam_id] = [W, H]  # 1 length unit = 1 pixel
    K = cam.K
    model.cam_intrinsic[cam_id] = [K[0, 0], K[1, 1], W / 2 - K[0, 2], H / 2 - K[1, 2]]


def _joint_values(asset, cfg: RenderConfig) -> tuple[dict[str, float], dict[str, float]]:
    start = {j.name: j.lower for j in asset.joints}
    end = {j.name: j.lower + cfg.end_fraction * (j.upper - j.lower) for j in asset.joints}
    for name, s, e in cfg.joint_values:
        j = asset.joint(name)  # AssetError naming the valid joints
        for label, v in (("start", s), ("end", e)):
            inside = j.lower - 1e-9 <= v <= j.upper + 1e-9 if v is not None else True
            if j.limited and not inside and not cfg.beyond_limits:
                raise AssetError(
                    f"joint {name!r}: {label} value {v} is outside its range [{j.lower}, "
                    f"{j.upper}]; pass --beyond-limits to render it anyway"
                )
        if s is not None:
            start[name] = float(s)
        end[name] = float(e)
    same = [n for n in start if abs(end[n] - start[n]) < 1e-12]
    if len(same) == len(start):
        raise AssetError(
            f"no joint moves between start and end (joints {list(start)}); set --joint NAME=VALUE"
        )
    return start, end


def _pose(asset, data, values: dict[str, float]) -> None:
    import mujoco

    m = asset.model
    data.qpos[:] = m.qpos0
    for j in asset.joints:
        data.qpos[j.qpos_adr] = values[j.name]
    mujoco.mj_kinematics(m, data)


def _bounds(asset, datas) -> tuple[np.ndarray, float, float, float]:
    """Center (bbox center), bounding radius, lowest z and largest y (the back of an object
    that faces -y) of the object over the given poses."""
    from structuregs.capture.assets import part_meshes

    pts = []
    for d in datas:
        for v, _ in part_meshes(asset, d).values():
            pts.append(v)
    if not pts:
        raise AssetError(f"asset {asset.source} has no visible geometry")
    P = np.vstack(pts)
    center = 0.5 * (P.min(0) + P.max(0))
    radius = float(np.linalg.norm(P - center, axis=1).max())
    return center, radius, float(P[:, 2].min()), float(P[:, 1].max())


def _save_photo(path: Path, rgb: np.ndarray, K: np.ndarray, quality: int) -> None:
    """A phone-like JPEG: EXIF make/model and the 35 mm equivalent focal length."""
    from PIL import Image

    img = Image.fromarray(rgb)
    exif = Image.Exif()
    exif[0x010F], exif[0x0110] = "structuregs", "room test bed"  # Make, Model
    from structuregs.sfm.photos import FULL_FRAME_DIAGONAL_MM

    # the 35 mm equivalent keeps the diagonal field of view (the reader inverts this)
    f35 = float(K[0, 0]) / np.hypot(*rgb.shape[:2]) * FULL_FRAME_DIAGONAL_MM
    exif[0x8769] = {0xA405: int(round(f35))}  # FocalLengthIn35mmFilm (Exif IFD)
    img.save(path, quality=int(quality), exif=exif)


def _padded(cam: Camera, pad: tuple[int, int]) -> Camera:
    """The pinhole camera of ``cam`` with ``pad`` (x, y) pixels more on each side."""
    if pad == (0, 0):
        return cam
    K = cam.K.copy()
    K[0, 2] += pad[0]
    K[1, 2] += pad[1]
    return Camera(
        K=K, viewmat=cam.viewmat, width=cam.width + 2 * pad[0], height=cam.height + 2 * pad[1]
    )


def _crop(img: np.ndarray, pad: tuple[int, int]) -> np.ndarray:
    px, py = pad
    return img[py : img.shape[0] - py, px : img.shape[1] - px] if pad != (0, 0) else img


def phone_photo(big: np.ndarray, draw, K: np.ndarray, pad: tuple[int, int], k1: float, seed):
    """A padded pinhole render -> (the capture's pinhole image, the phone's photo), both with
    the photo's blur, exposure, vignetting and noise; the photo through the lens too."""
    from structuregs.capture.phone import blur_and_expose, distort, sensor, to_linear, to_srgb

    lin = blur_and_expose(to_linear(big), draw)
    pinhole = to_srgb(sensor(_crop(lin, pad), draw, [*seed, 0]))
    lens = distort(lin, K, pad, k1) if k1 else _crop(lin, pad)
    return pinhole, to_srgb(sensor(lens, draw, [*seed, 0]))


def _write_obj(path: Path, verts: np.ndarray, faces: np.ndarray) -> None:
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in verts]
    lines += [f"f {a} {b} {c}" for a, b, c in (np.asarray(faces) + 1)]
    path.write_text("\n".join(lines) + "\n")


# ----------------------------------------------------------------------------------------------


def _render_inputs(cfg: RenderConfig, out_dir: str | Path, overwrite: bool):
    """Check the settings -> (cameras from ``cfg.cameras_file`` or None, render width and
    height, the room's marker or None). CaptureError before anything is rendered."""
    if Path(out_dir).exists() and not overwrite:
        raise CaptureError(f"output folder {out_dir} exists; pass --overwrite or choose another")
    if cfg.views < 1 and not cfg.cameras_file:
        raise CaptureError(f"views must be >= 1, got {cfg.views}")
    for key in ("width", "height", "fx", "fy", "radius"):
        value = getattr(cfg, key)
        if value is not None and not (np.isfinite(value) and value > 0):
            raise CaptureError(f"--{key} must be a positive number, got {value}")
    if not (np.isfinite(cfg.end_fraction) and 0.0 <= cfg.end_fraction <= 1.0):
        raise CaptureError(
            f"--end-fraction {cfg.end_fraction}: must be within [0, 1] (a fraction of each "
            "joint's range); for other values name the joint with --joint NAME=VALUE"
        )
    if cfg.views > MAX_VIEWS:
        raise CaptureError(f"--views {cfg.views}: at most {MAX_VIEWS}")
    check_replaceable(out_dir, overwrite, error=CaptureError, kind="capture")  # not another kind
    file_cams = cameras_from_file(Path(cfg.cameras_file)) if cfg.cameras_file else None
    W = max([c.width for c in file_cams]) if file_cams else cfg.width
    H = max([c.height for c in file_cams]) if file_cams else cfg.height
    for key, side in (("width", W), ("height", H)):
        if side > MAX_IMAGE_SIDE:
            raise CaptureError(f"--{key} {side}: at most {MAX_IMAGE_SIDE} pixels a side")
    if cfg.scene not in SCENES:
        raise CaptureError(f"scene must be one of {', '.join(SCENES)}, got {cfg.scene!r}")
    marker = None
    if cfg.marker:
        if cfg.scene == "none":
            raise CaptureError("--marker needs --scene room (the marker lies on the room's floor)")
        from structuregs.capture.markers import MarkerSpec

        marker = MarkerSpec.parse(cfg.marker)
    from structuregs.capture.phone import PhoneEffects

    if PhoneEffects.parse(cfg.effects) and cfg.scene == "none":
        raise CaptureError("--effects needs --scene room (they act on the room's photos)")
    return file_cams, W, H, marker


@dataclass
class _PosedScene:
    """The loaded asset (in its room, if any) posed at both states."""

    asset: LoadedAsset
    data: tuple  # (MjData at start, MjData at end)
    joint_values: tuple[dict[str, float], dict[str, float]]  # (start, end) by joint name
    center: np.ndarray  # [3] the object's center (m)
    radius: float  # its bounding radius over both states (m)
    layout: RoomLayout | None  # with scene="room", "wall" or "desk"


def _posed_scene(asset, cfg: RenderConfig, W: int, H: int, marker) -> _PosedScene:
    import mujoco

    from structuregs.capture.assets import load_asset

    la = load_asset(asset, width=W, height=H)
    m = la.model
    start_q, end_q = _joint_values(la, cfg)
    d0, d1 = mujoco.MjData(m), mujoco.MjData(m)
    _pose(la, d0, start_q)
    _pose(la, d1, end_q)
    center, bradius, zmin, back = _bounds(la, (d0, d1))
    layout = None
    if cfg.scene != "none":
        from structuregs.capture.phone import PhoneEffects
        from structuregs.capture.room import room_layout

        effects = PhoneEffects.parse(cfg.effects)
        layout = room_layout(
            center,
            bradius,
            zmin,
            marker,
            effects.level("floor"),
            back=back if cfg.scene == "wall" else None,
            desk=cfg.scene == "desk",
        )
        levels = {k: effects.level(k) for k in ("clutter", "hand", "light")}
        layout = replace(
            layout, clutter=levels["clutter"], hand=levels["hand"], light=levels["light"]
        )
        if effects.level("lens") > 0:  # the pinhole render is padded for the lens' corners
            W, H = 2 * W, 2 * H
        la = load_asset(asset, width=W, height=H, room=layout, room_seed=cfg.seed)
        m = la.model
        d0, d1 = mujoco.MjData(m), mujoco.MjData(m)
        _pose(la, d0, start_q)
        _pose(la, d1, end_q)
        center = layout.object_center
    return _PosedScene(la, (d0, d1), (start_q, end_q), center, bradius, layout)


def _gt_joints(scene: _PosedScene) -> list[GTJoint]:
    """Ground truth at state 0, read from the compiled model (URDF and MJCF alike)."""
    la, d0 = scene.asset, scene.data[0]
    m = la.model
    start_q, end_q = scene.joint_values
    gt_joints = []
    for j in la.joints:
        axis = np.asarray(d0.xaxis[j.joint_id], float)
        axis = axis / np.linalg.norm(axis)
        pivot = np.asarray(d0.xanchor[j.joint_id], float)
        if j.type == "prismatic":  # MuJoCo's anchor is before the slide: carry it with the part
            pivot = pivot + axis * (start_q[j.name] - float(m.qpos0[j.qpos_adr]))
        gt_joints.append(
            GTJoint(
                name=j.name,
                type=j.type,
                axis=axis,
                pivot=pivot,
                amount=float(end_q[j.name] - start_q[j.name]),
                child=j.body_name,
                lower=(j.lower - start_q[j.name]) if j.limited else None,
                upper=(j.upper - start_q[j.name]) if j.limited else None,
            )
        )
    return gt_joints


def _write_ground_truth(tmp: Path, scene: _PosedScene, gt_joints: list[GTJoint]) -> None:
    """``gt.json`` and the parts' meshes at state 0 in ``gt_meshes/``."""
    from structuregs.capture.assets import part_meshes
    from structuregs.capture.our_format import gt_to_json

    la = scene.asset
    meshes = part_meshes(la, scene.data[0])
    (tmp / "gt_meshes").mkdir()
    parts = []
    for p in range(len(la.part_names)):
        mesh_path = None
        if p in meshes:
            mesh_path = tmp / "gt_meshes" / f"{la.part_names[p]}.obj"
            _write_obj(mesh_path, *meshes[p])
        parts.append(
            GTPart(la.part_names[p], mesh_path, p > 0, la.joints[p - 1].name if p > 0 else None)
        )
    gt = GroundTruth(joints=gt_joints, parts=parts, source=str(la.source))
    gtj = gt_to_json(gt, root=tmp)
    start_q, end_q = scene.joint_values
    gtj["joint_values"] = {"start": start_q, "end": end_q}
    write_json(tmp / "gt.json", gtj)


def _part_label_table(la) -> np.ndarray:
    """[ngeom + 1] uint8: MuJoCo geom id + 1 -> part label (0 = background, k + 1 = part k)."""
    geom_part = la.geom_part()
    lut = np.zeros(la.model.ngeom + 1, dtype=np.uint8)
    lut[1:] = np.where(geom_part >= 0, geom_part + 1, 0).astype(np.uint8)
    return lut


def _render_states(
    tmp: Path,
    scene: _PosedScene,
    cams,
    lut: np.ndarray,  # [ngeom + 1] part label of each geom, see _part_label_table
    cfg: RenderConfig,
    asset,
    H: int,
    W: int,
) -> None:
    """Every view of both states: images (RGBA), depth and part labels where asked for,
    ``cameras.json``; the phone photos too in the room."""
    import mujoco
    from PIL import Image

    from structuregs.capture.clutter import (
        hand_shown,
        lamp_for_state,
        place_hand,
        set_lamp,
        shadow_map,
    )
    from structuregs.capture.our_format import save_rgba, view_record
    from structuregs.capture.phone import PhoneEffects, draw_photo, lens_k1, lens_padding

    la, layout = scene.asset, scene.layout
    m = la.model
    effects = PhoneEffects.parse(cfg.effects if layout is not None else "")
    k1 = lens_k1(effects, cfg.seed)
    draws: dict[str, dict] = {}
    shadow_map(m)  # the lamp of --effects light, where there is one
    renderer = mujoco.Renderer(m, H, W)
    total = sum(len(c) for c in cams)
    bar = None
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc=f"render {Path(str(asset)).name}", unit="view")
    try:
        for si, (state, data, state_cams) in enumerate(zip(STATE_NAMES, scene.data, cams)):
            sdir = tmp / state
            (sdir / "images").mkdir(parents=True)
            if layout is not None:
                (tmp / "photos" / state).mkdir(parents=True)
            if cfg.depth:
                (sdir / "depth").mkdir()
            if cfg.part_labels:
                (sdir / "parts").mkdir()
            recs = []
            if layout is not None and layout.light > 0:
                c, r = layout.object_center, layout.object_radius
                set_lamp(m, data, lamp_for_state(layout.light, cfg.seed, si, c, r))
            for i, cam in enumerate(state_cams):
                stem = f"{i:04d}"
                pad = lens_padding(cam.K, cam.width, cam.height, k1)
                rcam = _padded(cam, pad)
                if (rcam.width, rcam.height) != (renderer.width, renderer.height):
                    renderer.close()
                    renderer = mujoco.Renderer(m, rcam.height, rcam.width)
                _set_camera(m, la.camera_id, rcam)
                if layout is not None and layout.hand > 0:
                    shown = hand_shown(layout.hand, cfg.seed, si, i)
                    grip = data.geom_xpos[np.flatnonzero(lut[1:] > 1)] if shown else None
                    place_hand(m, data, grip, layout.object_center, layout.object_radius)
                mujoco.mj_camlight(m, data)
                renderer.update_scene(data, camera=la.camera_id)
                big = renderer.render().copy()
                rgb = _crop(big, pad)
                renderer.enable_segmentation_rendering()
                seg = _crop(renderer.render(), pad)
                renderer.disable_segmentation_rendering()
                is_geom = seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM
                ids = np.where(is_geom & (seg[..., 0] >= 0), seg[..., 0] + 1, 0)
                labels = lut[ids]
                mask = labels > 0
                if layout is None:
                    rgb[~mask] = 0
                else:  # the photo as a phone takes it; the capture keeps the true mask
                    quality = cfg.jpeg_quality
                    if effects:
                        draw = draw_photo(effects, cfg.seed, si, i, cam.width)
                        rgb, photo = phone_photo(big, draw, cam.K, pad, k1, (cfg.seed, si, i))
                        draws[f"{state}/{stem}"] = draw.to_dict()
                        quality = draw.jpeg_quality or quality
                    else:
                        photo = rgb
                    _save_photo(tmp / "photos" / state / f"{stem}.jpg", photo, cam.K, quality)
                save_rgba(sdir / "images" / f"{stem}.png", rgb, mask)
                depth_file = parts_file = None
                if cfg.depth:
                    renderer.enable_depth_rendering()
                    depth = _crop(renderer.render(), pad).astype(np.float32)
                    renderer.disable_depth_rendering()
                    depth[~mask] = 0.0
                    depth_file = f"depth/{stem}.npy"
                    np.save(sdir / depth_file, depth)
                if cfg.part_labels:
                    parts_file = f"parts/{stem}.png"
                    Image.fromarray(labels, "L").save(sdir / parts_file)
                recs.append(view_record(f"images/{stem}.png", cam, depth_file, parts_file))
                if bar is not None:
                    bar.update(1)
            write_json(sdir / "cameras.json", {"views": recs})
        if effects:
            write_json(
                tmp / "photos_effects.json", {"effects": str(effects), "k1": k1, "photos": draws}
            )
    finally:
        renderer.close()
        if bar is not None:
            bar.close()


def _capture_meta(cfg: RenderConfig, scene: _PosedScene, marker) -> dict:
    """``capture.json``: the format, the source asset, the renderer and its settings, the object."""
    import mujoco

    from structuregs.capture.our_format import FORMAT_NAME, FORMAT_VERSION

    la, layout = scene.asset, scene.layout
    cfg_json = asdict(cfg)
    return {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "states": list(STATE_NAMES),
        "source": str(la.source),
        "renderer": "mujoco " + mujoco.__version__,
        "render_config": cfg_json,
        "object_center": np.asarray(scene.center).tolist(),
        "object_radius": scene.radius,
        "part_names": la.part_names,
        **({"floor_z": 0.0} if layout is not None else {}),
        # the wall behind a built-in object: (nx, ny, nz, d) with n.x + d >= 0 in front of it
        **(
            {"wall": [0.0, -1.0, 0.0, float(layout.wall_y)]}
            if layout is not None and layout.wall_y is not None
            else {}
        ),
        **(
            {
                "scene": {
                    "kind": cfg.scene,
                    "object_offset": layout.object_offset.tolist(),
                    "marker": str(marker) if marker else None,
                    "photos": "photos",
                    **_effects_meta(cfg),
                    "floor_z": 0.0,
                    # the desk of ``--scene desk``: its top is z = 0, the room's floor below
                    **(
                        {"desk": list(layout.desk), "room_floor_z": layout.floor_z}
                        if layout.desk is not None
                        else {}
                    ),
                    **(
                        {"wall": [0.0, -1.0, 0.0, float(layout.wall_y)]}
                        if layout.wall_y is not None
                        else {}
                    ),
                }
            }
            if layout is not None
            else {}
        ),
    }


def _effects_meta(cfg: RenderConfig) -> dict:
    """The phone effects of a room capture (none: nothing), with the lens' k1: the photos are
    distorted, the capture's cameras are the pinhole; each photo's draw in photos_effects.json."""
    from structuregs.capture.phone import PhoneEffects, lens_k1

    effects = PhoneEffects.parse(cfg.effects)
    if not effects:
        return {}
    return {
        "effects": str(effects),
        "lens": {"model": "OPENCV", "k1": lens_k1(effects, cfg.seed), "k2": 0.0},
        "effects_file": "photos_effects.json",
    }


_DEFAULT_CONFIG = RenderConfig()
SCENES = ("none", "room", "wall", "desk")


# one writer at a time, from the start: a second command into the folder stops before any work
@locks_output("out_dir")
def render_capture(
    asset: str | Path,
    out_dir: str | Path,
    cfg: RenderConfig = _DEFAULT_CONFIG,
    overwrite: bool = False,
) -> Path:
    """Render a two-state capture of ``asset`` (URDF, MJCF or builtin:NAME) into ``out_dir``.

    Returns ``out_dir``. Raises AssetError (no movable joint, unknown joint name, value out of
    range) or CaptureError (bad camera file) before anything is written.
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    file_cams, W, H, marker = _render_inputs(cfg, out_dir, overwrite)
    scene = _posed_scene(asset, cfg, W, H, marker)
    cams = state_cameras(cfg, file_cams, scene.layout, scene.center, scene.radius)
    gt_joints = _gt_joints(scene)
    lut = _part_label_table(scene.asset)
    out_dir = Path(out_dir)
    source = None if str(asset).startswith("builtin:") else asset
    with atomic_output_dir(out_dir, overwrite=overwrite, kind="capture", inputs=[source]) as tmp:
        _write_ground_truth(tmp, scene, gt_joints)
        _render_states(tmp, scene, cams, lut, cfg, asset, H, W)
        write_json(tmp / "capture.json", _capture_meta(cfg, scene, marker))
    return out_dir
