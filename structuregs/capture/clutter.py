"""What else a real photo of an object holds: clutter around it, and the hand that holds the door.

Two effects of the room test bed (``structuregs render --scene room --effects``), each with a
level (0 = off, 1 = typical), drawn from the render seed:

- ``clutter``: static things standing on the floor around the object, the same in both states
  (a box, a bin, a stool-like block; three at level 1, more above), 1.25-1.7 object radii from
  its centre, up to 0.55 radii tall, so that they hide its foot in some of the low photos;
- ``hand``: a skin-coloured forearm (a capsule) and hand (a box) at the moving part's outermost
  point, reaching in from outside, in about a third of each state's photos at level 1 (all of
  them from level 3), as when the user holds the door or the drawer while taking the photo.

Both are scene geoms (named with the room's prefix), so the capture's true masks leave them
out: they are not the object. The geoms are added to the room's MuJoCo spec; the hand is moved
into place, or out of sight under the floor, for each photo (``place_hand``).
"""

from __future__ import annotations

import numpy as np

from structuregs.capture.scene_names import SCENE_PREFIX

CLUTTER_PREFIX = SCENE_PREFIX + "clutter"
HAND_PREFIX = SCENE_PREFIX + "hand"
SKIN = (0.80, 0.60, 0.48, 1.0)
CLUTTER_COLOURS = ((0.35, 0.42, 0.55), (0.55, 0.30, 0.25), (0.40, 0.50, 0.32), (0.60, 0.55, 0.45))
HIDDEN_Z = -50.0  # where the hand waits, under the floor, in the photos without it


def clutter_items(level: float, center: np.ndarray, radius: float, seed: int) -> list[dict]:
    """The clutter's geoms: [{type: 'box' | 'cylinder', size, pos, yaw, rgba}] in the scene frame
    (floor at z = 0), none at level 0. Placed around the object, away from the marker's side
    (-y, where the marker lies in front of the object)."""
    n = int(round(3 * level))
    if n <= 0:
        return []
    rng = np.random.default_rng([int(seed), 0xC1077])
    # directions spread around the object, leaving the marker's sector (around -y) free
    base = np.radians(np.linspace(20, 340, n, endpoint=False) + 90.0)
    out = []
    for k, ang in enumerate(base + rng.uniform(-0.25, 0.25, n)):
        dist = radius * rng.uniform(1.25, 1.7)
        h = radius * rng.uniform(0.25, 0.55)
        w = radius * rng.uniform(0.15, 0.3)
        kind = "cylinder" if k % 3 == 1 else "box"
        size = [w, h / 2, 0.0] if kind == "cylinder" else [w, w * rng.uniform(0.6, 1.0), h / 2]
        pos = [center[0] + dist * np.cos(ang), center[1] + dist * np.sin(ang), h / 2]
        rgba = (*CLUTTER_COLOURS[k % len(CLUTTER_COLOURS)], 1.0)
        out.append(
            {
                "type": kind,
                "size": size,
                "pos": pos,
                "yaw": float(rng.uniform(0, np.pi)),
                "rgba": rgba,
            }
        )
    return out


def add_clutter(spec, level: float, center: np.ndarray, radius: float, seed: int) -> None:
    """Add the clutter's geoms (``clutter_items``) to an MjSpec's world body."""
    import mujoco

    for k, item in enumerate(clutter_items(level, center, radius, seed)):
        g = spec.worldbody.add_geom()
        g.name = f"{CLUTTER_PREFIX}{k}"
        g.type = (
            mujoco.mjtGeom.mjGEOM_CYLINDER
            if item["type"] == "cylinder"
            else mujoco.mjtGeom.mjGEOM_BOX
        )
        g.size, g.pos = item["size"], item["pos"]
        g.quat = [np.cos(item["yaw"] / 2), 0.0, 0.0, np.sin(item["yaw"] / 2)]
        g.rgba = list(item["rgba"])
        g.contype = g.conaffinity = 0


def add_hand(spec, radius: float) -> None:
    """Add the forearm and hand geoms (out of sight until ``place_hand`` moves them)."""
    import mujoco

    for name, kind, size in (
        ("forearm", mujoco.mjtGeom.mjGEOM_CAPSULE, [0.11 * radius, 0.45 * radius, 0.0]),
        ("palm", mujoco.mjtGeom.mjGEOM_BOX, [0.13 * radius, 0.06 * radius, 0.16 * radius]),
    ):
        g = spec.worldbody.add_geom()
        g.name, g.type, g.size = HAND_PREFIX + name, kind, size
        g.pos, g.rgba = [0.0, 0.0, HIDDEN_Z], list(SKIN)
        g.contype = g.conaffinity = 0


def hand_shown(level: float, seed: int, state: int, index: int) -> bool:
    """Whether photo ``index`` of state ``state`` shows the hand (a third of them at level 1)."""
    if level <= 0:
        return False
    u = np.random.default_rng([int(seed), int(state), int(index), 0x4A2D]).random()
    return bool(u < min(1.0, level / 3.0))


def hand_pose(points: np.ndarray, center: np.ndarray, radius: float):
    """Forearm and palm poses (centre [3], rotation [3, 3]) holding the moving part: the palm at
    the part's point farthest out from the object's centre (its handle, its free edge), the
    forearm reaching back and up from there, away from the object."""
    horiz = np.linalg.norm(points[:, :2] - center[:2], axis=1)
    grip = points[int(np.argmax(horiz))]
    out = np.r_[grip[:2] - center[:2], 0.0]
    out = out / max(np.linalg.norm(out), 1e-9)
    palm = grip + out * 0.08 * radius
    arm_dir = out * np.cos(np.radians(35)) + np.array([0.0, 0.0, np.sin(np.radians(35))])
    arm = palm + arm_dir * (0.16 + 0.45) * radius

    def frame(z: np.ndarray) -> np.ndarray:
        x = np.cross([0.0, 0.0, 1.0], z)
        x = x / max(np.linalg.norm(x), 1e-9)
        return np.stack([x, np.cross(z, x), z], axis=1)

    return (arm, frame(arm_dir)), (palm, frame(arm_dir))


def place_hand(model, data, points: np.ndarray | None, center, radius: float) -> None:
    """Put the hand's geoms at ``hand_pose(points)`` in ``data`` (the render reads geom_xpos
    and geom_xmat), or under the floor when ``points`` is None."""
    import mujoco

    poses = hand_pose(points, np.asarray(center), radius) if points is not None else None
    for k, name in enumerate(("forearm", "palm")):
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, HAND_PREFIX + name)
        if g < 0:
            return
        if poses is None:
            data.geom_xpos[g] = [0.0, 0.0, HIDDEN_Z]
            data.geom_xmat[g] = np.eye(3).ravel()
        else:
            pos, R = poses[k]
            data.geom_xpos[g] = pos
            data.geom_xmat[g] = R.ravel()


LAMP = SCENE_PREFIX + "lamp"


def add_lamp(spec, radius: float) -> None:
    """Add the room's lamp: a spotlight that casts shadows (placed per state by ``set_lamp``;
    ``shadow_map`` gives the compiled model its shadow map)."""
    import mujoco

    spec.worldbody.add_light(
        name=LAMP,
        type=mujoco.mjtLightType.mjLIGHT_SPOT,
        pos=[0.0, 0.0, 4.0 * radius],
        dir=[0.0, 0.0, -1.0],
        cutoff=50.0,
        exponent=2.0,
        diffuse=[0.0, 0.0, 0.0],
        specular=[0.0, 0.0, 0.0],
        ambient=[0.0, 0.0, 0.0],
        castshadow=True,
    )


def shadow_map(model, size: int = 8192) -> None:
    """Give a compiled model with the lamp a shadow map (the render's other lights cast none and
    leave it at 0); the renderer made after this call draws the lamp's shadows."""
    import mujoco

    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, LAMP) >= 0:
        model.vis.quality.shadowsize = int(size)


def lamp_for_state(level: float, seed: int, state: int, center, radius: float):
    """The lamp of one state -> (position [3], direction [3], diffuse RGB [3]): a light from a
    side and above, 2.5-3.5 object radii from the object, with a brightness of 0.35-0.7 x level
    and a colour from warm to cool, each state its own (the two states are taken at different
    times of the day, or with another lamp on)."""
    rng = np.random.default_rng([int(seed), int(state), 0x1A4B])
    az = rng.uniform(0, 2 * np.pi) + np.pi * state  # the other state's lamp on the other side
    elev = np.radians(rng.uniform(45, 70))
    dist = radius * rng.uniform(2.5, 3.5)
    c = np.asarray(center, float)
    pos = c + dist * np.array([np.cos(elev) * np.cos(az), np.cos(elev) * np.sin(az), np.sin(elev)])
    direction = (c - pos) / np.linalg.norm(c - pos)
    warm = rng.uniform(-1, 1)
    colour = np.array([1.0 + 0.12 * warm, 1.0, 1.0 - 0.12 * warm])
    return pos, direction, min(1.0, level) * rng.uniform(0.35, 0.7) * colour


def set_lamp(model, data, lamp) -> None:
    """Put the lamp (``lamp_for_state``'s result) in ``model`` and ``data``."""
    import mujoco

    k = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, LAMP)
    if k < 0:
        return
    pos, direction, diffuse = lamp
    data.light_xpos[k], data.light_xdir[k] = pos, direction
    model.light_diffuse[k] = diffuse
