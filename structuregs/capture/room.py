"""A photo test bed: the object standing in a textured room, seen by hand-held cameras.

``structuregs render ASSET --scene room [--marker DICT:ID:SIZE_M]`` renders photos that behave
like a phone's for structure-from-motion: a floor and four walls with procedural textures and
random marks (SfM needs texture, and a texture whose pattern repeats every 90 degrees gives
confidently wrong poses), the object standing on the floor, an optional printed ArUco marker
on the floor, and camera paths that walk around the object at two heights with varying
distance, aim and roll.

``--scene wall`` is the built-in furniture test bed: the object's back stands against a wall
of the room (its carcass flush with it, as a kitchen unit is), and the cameras stay in the
front half-space, within ``FRONT_HALF_ANGLE_DEG`` of the front normal (-y), where a person
can stand; the marker lies on the floor in front of it.

``--scene desk`` is the table-top test bed: a desk (a wood top of at least DESK_MIN_HALF, on
four legs, DESK_HEIGHT above the floor) in a room of real size (at least ROOM_MIN_HALF on each
side of the desk), the object and the marker standing on the desk top, the cameras walking
around at the same 2.2-3.0 object radii (a small object is photographed close). The desk top
is the support plane: the world's z = 0, the room's floor lies DESK_HEIGHT below it.

World frame of a room scene: z up, the floor (the desk top) at z = 0. With a marker, the
origin is the marker's centre and x runs along its first edge (the marker's own frame, as
``structuregs sfm --marker`` recovers it); without one, the origin is below the object's centre.

The floor and walls carry non-repeating textures (``room_texture``): a texture tiled across a
floor, MuJoCo's procedural checker with its random marks included, repeats with the tile, and
structure-from-motion then matches photos to the wrong tile (poses 20 degrees off and more at a
low reprojection error).
The object is moved rigidly into that frame, and the ground truth is written in it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from structuregs.capture.markers import MarkerSpec, aruco_dictionary
from structuregs.capture.scene_names import SCENE_PREFIX
from structuregs.capture.types import Camera
from structuregs.errors import CaptureError
from structuregs.geometry import look_at

MARKER_BORDER = 0.25  # white quiet zone around the marker, as a fraction of its side
FRONT_HALF_ANGLE_DEG = 70.0  # ``--scene wall``: cameras within this angle of the front normal
DESK_HEIGHT = 0.75  # m, ``--scene desk``: the desk top above the room's floor
DESK_MIN_HALF = (0.6, 0.4)  # m, the desk top's least half extents (a 1.2 x 0.8 m desk)
DESK_THICKNESS = 0.03  # m, the desk top's board
ROOM_MIN_HALF = 2.5  # m, ``--scene desk``: the walls at least this far from the desk's centre
ROOM_MIN_HEIGHT = 2.6  # m, floor to ceiling
DESK_TEXTURE_SIZE = 2048  # texels across the desk top: ~0.6 mm each, a photo's pixel at 30 cm


def marker_image(marker: MarkerSpec, pixels: int = 480) -> np.ndarray:
    """The printed sheet [P, P] uint8: the marker with a white quiet zone of MARKER_BORDER."""
    import cv2

    inner = int(round(pixels / (1 + 2 * MARKER_BORDER)))
    img = cv2.aruco.generateImageMarker(aruco_dictionary(marker.dictionary), marker.id, inner)
    pad = (pixels - inner) // 2
    return cv2.copyMakeBorder(
        img, pad, pixels - inner - pad, pad, pixels - inner - pad, cv2.BORDER_CONSTANT, value=255
    )


@dataclass(frozen=True)
class RoomLayout:
    """Where the room's pieces go, in the scene's world frame (floor at z = 0)."""

    half_size: float  # walls at x, y = +-half_size
    height: float  # floor to ceiling
    object_offset: np.ndarray  # [3] translation applied to the asset (its world -> the scene's)
    object_center: np.ndarray  # [3] object's bounding-box centre in the scene frame
    object_radius: float
    marker: MarkerSpec | None = None
    plain_floor: float = 0.0  # 0: the confetti rug; 1: a low-contrast one with few marks
    clutter: float = 0.0  # level of the clutter around the object (structuregs.capture.clutter)
    hand: float = 0.0  # level of the hand holding the moving part (0: no hand geoms)
    light: float = 0.0  # level of the lamp that differs between the states (0: no lamp)
    wall_y: float | None = None  # ``--scene wall``: the wall behind the object, facing -y
    floor_z: float = 0.0  # the room's floor (below the desk top in ``--scene desk``)
    desk: tuple[float, float, float, float] | None = None  # desk top (cx, cy, half x, half y)

    @property
    def front_only(self) -> bool:
        """Cameras in the front half-space only (a built-in object against a wall)."""
        return self.wall_y is not None


def room_layout(
    center: np.ndarray,
    radius: float,
    zmin: float,
    marker: MarkerSpec | None,
    plain_floor: float = 0.0,
    back: float | None = None,
    desk: bool = False,
) -> RoomLayout:
    """Place the object on the floor (z = 0) and the marker beside it at the origin.
    ``back``: the object's largest y (its back, in the asset's frame): a wall goes there.
    ``desk``: z = 0 is the top of a desk in a room of real size (``--scene desk``)."""
    offset = np.array([-center[0], -center[1], -zmin])
    if marker is not None:
        # the marker lies in front of the object (-y side), clear of its footprint
        gap = radius + marker.size * (0.5 + MARKER_BORDER) + 0.1 * radius
        offset[1] += gap
    obj_center = np.asarray(center, float) + offset
    half_size, height, floor_z, top = 6.0 * radius, 4.0 * radius, 0.0, None
    if desk:
        # the desk holds the object, the marker and the clutter (within 1.7 radii of it)
        hx = max(DESK_MIN_HALF[0], 3.5 * radius)
        hy = max(DESK_MIN_HALF[1], 2.5 * radius + 0.5 * abs(offset[1]))
        top = (0.0, float(obj_center[1]) / 2, hx, hy)
        floor_z = -DESK_HEIGHT
        half_size = max(6.0 * radius, ROOM_MIN_HALF + max(hx, hy))
        height = max(4.0 * radius, ROOM_MIN_HEIGHT)
    return RoomLayout(
        half_size=half_size,
        height=height,
        object_offset=offset,
        object_center=obj_center,
        object_radius=float(radius),
        marker=marker,
        plain_floor=float(plain_floor),
        wall_y=None if back is None else float(back + offset[1] + 1e-3 * radius),
        floor_z=floor_z,
        desk=top,
    )


def room_texture(seed: int, hue, size: int = 1024, plain: float = 0.0) -> np.ndarray:
    """A rug-like texture [size, size, 3] uint8 that never repeats within the room: 1/f noise
    at high contrast plus random rectangles and strokes (corners for feature detectors).
    ``plain`` > 0 makes it plainer, as a real floor is: the contrast falls by 1 + 3 plain, the
    marks by 1 + 15 plain, and they take the rug's own hue."""
    import cv2

    rng = np.random.default_rng(seed)
    f = np.fft.fftfreq(size)
    fr = np.sqrt(f[:, None] ** 2 + f[None, :] ** 2)
    fr[0, 0] = 1.0
    spec = fr**-1.2 * np.exp(2j * np.pi * rng.random((size, size)))
    spec[0, 0] = 0.0
    n = np.real(np.fft.ifft2(spec))
    val = 0.55 + 0.22 / (1 + 3 * plain) * (n - n.mean()) / (n.std() + 1e-12)
    img = np.clip(np.asarray(hue, float)[None, None, :] * val[..., None] * 1.6, 0, 1)
    img = (img * 255).astype(np.uint8)
    for _ in range(int(size // 4 / (1 + 15 * plain))):
        c = tuple(int(v) for v in rng.integers(0, 256, 3))
        if plain > 0:  # a muted mark: the rug's hue, a little lighter or darker
            c = tuple(int(min(255, v)) for v in 255 * 1.6 * np.asarray(hue) * rng.uniform(0.4, 0.7))
        x, y = (int(v) for v in rng.integers(0, size, 2))
        w, h = (int(v) for v in rng.integers(size // 200 + 2, size // 25, 2))
        if rng.random() < 0.6:
            cv2.rectangle(img, (x, y), (x + w, y + h), c, -1)
        else:
            cv2.line(img, (x, y), (x + w, y + h // 2), c, max(1, size // 400))
    return img


def desk_texture(seed: int, size: int = DESK_TEXTURE_SIZE, plain: float = 0.0) -> np.ndarray:
    """A wood-like desk top [size, size, 3] uint8 that never repeats: grain (1/f noise
    stretched along x, with darker growth lines) and a few marks (scratches, stains, paper
    scraps) for feature detectors. ``plain`` > 0 makes it a plainer desk: the marks fall by
    1 + 15 plain as ``room_texture``'s do, the grain's contrast only by 1 + plain (a real
    desk's grain stays in view at 30 cm)."""
    import cv2

    rng = np.random.default_rng(seed)
    fy = np.fft.fftfreq(size)[:, None]
    fx = np.fft.fftfreq(size)[None, :]
    fr = np.sqrt((6.0 * fx) ** 2 + fy**2)  # stretched 6x along x: the grain
    fr[0, 0] = 1.0
    spec = fr**-1.3 * np.exp(2j * np.pi * rng.random((size, size)))
    spec[0, 0] = 0.0
    n = np.real(np.fft.ifft2(spec))
    n = (n - n.mean()) / (n.std() + 1e-12)
    rings = np.sin(2 * np.pi * (np.arange(size)[:, None] / 23.0 + 0.8 * n))  # growth lines
    val = 0.6 + (0.18 * n + 0.08 * rings) / (1 + plain)
    hue = np.array([0.78, 0.55, 0.34])
    img = (np.clip(hue[None, None, :] * val[..., None] * 1.3, 0, 1) * 255).astype(np.uint8)
    for _ in range(int(size // 6 / (1 + 15 * plain))):
        x, y = (int(v) for v in rng.integers(0, size, 2))
        w, h = (int(v) for v in rng.integers(size // 250 + 2, size // 40, 2))
        kind = rng.random()
        if kind < 0.4:  # a scratch or a pen stroke
            c = tuple(int(v) for v in 255 * hue * rng.uniform(0.3, 1.1))
            cv2.line(img, (x, y), (x + w, y + h // 3), c, max(1, size // 500))
        elif kind < 0.7:  # a paper scrap or a sticker
            c = tuple(int(v) for v in rng.integers(60, 256, 3))
            cv2.rectangle(img, (x, y), (x + w, y + h), c, -1)
        else:  # a stain
            c = tuple(int(v) for v in 255 * hue * rng.uniform(0.35, 0.7))
            cv2.circle(img, (x, y), max(2, w // 2), c, -1)
    return img


def add_room(spec, layout: RoomLayout, texture_dir: Path, seed: int) -> None:
    """Add floor, walls, lights and the marker to an MjSpec (the object already in it, moved)."""
    import mujoco
    from PIL import Image

    L, Hh = layout.half_size, layout.height
    texture_dir.mkdir(parents=True, exist_ok=True)

    def material(name: str, hue, tex_seed: int, plain: float = 0.0) -> str:
        stem = f"room_{name}_{tex_seed}" + (f"_{DESK_TEXTURE_SIZE}" if name == "desk" else "")
        png = texture_dir / (stem + (f"_plain{plain:g}" if plain > 0 else "") + ".png")
        if not png.is_file():
            tmp = png.with_suffix(f".tmp-{os.getpid()}.png")
            if name == "desk":
                img = desk_texture(tex_seed, plain=plain)
            else:
                img = room_texture(tex_seed, hue, plain=plain)
            Image.fromarray(img).save(tmp)
            tmp.replace(png)
        tex = spec.add_texture()
        tex.name, tex.type, tex.file = (
            SCENE_PREFIX + name + "_tex",
            mujoco.mjtTexture.mjTEXTURE_2D,
            str(png),
        )
        mat = spec.add_material()
        mat.name = SCENE_PREFIX + name
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
        mat.texrepeat, mat.texuniform = [1.0, 1.0], False
        return mat.name

    floor_mat = material("floor", (0.62, 0.52, 0.40), seed * 10 + 1, layout.plain_floor)
    wall_hues = [(0.45, 0.55, 0.68), (0.68, 0.58, 0.45), (0.50, 0.66, 0.50), (0.62, 0.50, 0.64)]
    wb = spec.worldbody
    g = wb.add_geom()
    g.name, g.type, g.size = SCENE_PREFIX + "floor", mujoco.mjtGeom.mjGEOM_PLANE, [L, L, 0.1]
    g.pos, g.material = [0.0, 0.0, layout.floor_z], floor_mat
    g.contype = g.conaffinity = 0
    if layout.desk is not None:
        _add_desk(wb, layout, material("desk", None, seed * 10 + 7, layout.plain_floor))
    # four walls, each a plane facing the room's centre (a plane's normal is its local z)
    for k, hue in enumerate(wall_hues):
        ang = k * np.pi / 2
        n = np.array([np.cos(ang), np.sin(ang), 0.0])  # wall at -n * L, facing +n
        mat = material(f"wall{k}", hue, seed * 10 + 2 + k)
        w = wb.add_geom()
        w.name, w.type = SCENE_PREFIX + f"wall{k}", mujoco.mjtGeom.mjGEOM_PLANE
        x_axis = np.cross([0.0, 0.0, 1.0], n)
        R = np.stack([x_axis, [0.0, 0.0, 1.0], n], axis=1)  # local x, y(up), z(normal) in world
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).reshape(-1))
        pos = -n * L + np.array([0, 0, layout.floor_z + Hh / 2])
        if layout.wall_y is not None and n[1] < -0.5:  # the wall behind a built-in object
            pos[1] = layout.wall_y
        w.pos, w.quat = pos.tolist(), q.tolist()
        w.size, w.material = [L, Hh / 2, 0.1], mat
        w.contype = w.conaffinity = 0
    if layout.marker is not None:
        png = texture_dir / f"marker_{layout.marker.dictionary}_{layout.marker.id}.png"
        img = marker_image(layout.marker)
        Image.fromarray(img).convert("RGB").save(png)
        tex = spec.add_texture()
        tex.name, tex.type, tex.file = (
            SCENE_PREFIX + "marker_tex",
            mujoco.mjtTexture.mjTEXTURE_2D,
            str(png),
        )
        mat = spec.add_material()
        mat.name = SCENE_PREFIX + "marker"
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
        mat.texrepeat, mat.texuniform = [1.0, 1.0], False
        h = layout.marker.size * (0.5 + MARKER_BORDER)
        m = wb.add_geom()
        m.name, m.type, m.size = SCENE_PREFIX + "marker", mujoco.mjtGeom.mjGEOM_PLANE, [h, h, 0.01]
        m.pos, m.material = [0.0, 0.0, 5e-4 * layout.object_radius], mat.name
        m.contype = m.conaffinity = 0
    from structuregs.capture.clutter import add_clutter, add_hand, add_lamp

    add_clutter(spec, layout.clutter, layout.object_center, layout.object_radius, seed)
    if layout.hand > 0:
        add_hand(spec, layout.object_radius)
    if layout.light > 0:
        add_lamp(spec, layout.object_radius)


def _add_desk(wb, layout: RoomLayout, top_material: str) -> None:
    """The desk of ``--scene desk``: its textured top (a plane at z = 0, as the floor of the
    room scene is), the board's edges below it and four legs down to the room's floor."""
    import mujoco

    cx, cy, hx, hy = layout.desk or (0.0, 0.0, 0.0, 0.0)
    top = wb.add_geom()
    top.name, top.type = SCENE_PREFIX + "desk_top", mujoco.mjtGeom.mjGEOM_PLANE
    top.size, top.pos, top.material = [hx, hy, 0.1], [cx, cy, 0.0], top_material
    rgba = [0.45, 0.30, 0.18, 1.0]
    t = DESK_THICKNESS
    pieces = [("desk_board", [hx, hy, t / 2], [cx, cy, -t / 2 - 1e-4])]
    leg_h = (-layout.floor_z - t) / 2
    for k, (sx, sy) in enumerate(((-1, -1), (1, -1), (-1, 1), (1, 1))):
        pos = [cx + sx * (hx - 0.05), cy + sy * (hy - 0.05), layout.floor_z + leg_h]
        pieces.append((f"desk_leg{k}", [0.025, 0.025, leg_h], pos))
    for name, size, pos in pieces:
        g = wb.add_geom()
        g.name, g.type = SCENE_PREFIX + name, mujoco.mjtGeom.mjGEOM_BOX
        g.size, g.pos, g.rgba = size, pos, rgba
        g.contype = g.conaffinity = 0


def handheld_cameras(
    n: int, layout: RoomLayout, K: np.ndarray, width: int, height: int, seed: int
) -> list[Camera]:
    """n photos of a walk around the object at two heights (first a low loop, then a high
    one), in shooting order, with hand-held jitter: distance 2.2-3.0 radii, height, aim within
    0.15 radii of the centre, roll within +-8 degrees. In front of a wall
    (``layout.front_only``) the walk is an arc of +-FRONT_HALF_ANGLE_DEG around the front normal
    (-y), left to right low, right to left high."""
    if n < 2:
        raise CaptureError(f"a hand-held walk needs at least 2 photos per state, got {n}")
    rng = np.random.default_rng(seed)
    c, r = layout.object_center, layout.object_radius
    n_low = (n + 1) // 2
    cams = []
    az0 = rng.uniform(0, 2 * np.pi)
    half = np.deg2rad(FRONT_HALF_ANGLE_DEG)
    for i in range(n):
        low = i < n_low
        k, m = (i, n_low) if low else (i - n_low, n - n_low)
        if layout.front_only:
            f = (k + 0.5 + rng.uniform(-0.25, 0.25)) / m  # in (0, 1) along the arc
            az = -np.pi / 2 + half * (2 * f - 1) * (1 if low else -1)
        else:
            az = az0 + 2 * np.pi * (k + rng.uniform(-0.25, 0.25)) / m + (0.0 if low else np.pi / m)
        elev = np.deg2rad(rng.uniform(12, 22) if low else rng.uniform(35, 48))
        dist = r * rng.uniform(2.2, 3.0)
        eye = c + dist * np.array(
            [np.cos(elev) * np.cos(az), np.cos(elev) * np.sin(az), np.sin(elev)]
        )
        eye[2] = max(eye[2], 0.25 * r)
        target = c + rng.normal(0.0, 0.08 * r, 3)
        V = look_at(eye, target)
        roll = np.deg2rad(rng.uniform(-8, 8))
        cr, sr = np.cos(roll), np.sin(roll)
        Rz = np.array([[cr, -sr, 0, 0], [sr, cr, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
        cams.append(Camera(K=K, viewmat=Rz @ V, width=width, height=height))
    return cams
