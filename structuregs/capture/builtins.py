"""Built-in procedural articulated objects, usable anywhere an asset path is (``builtin:NAME``).

Each object is made of box panels (``builtin_parts``) and materialized once into the cache as a
URDF with textured OBJ visuals, box collisions and inertias (``builtin_files``)::

    <cache>/builtins/<name>-v<N>/model.urdf, meshes/*.obj|.mtl, textures/*.png

Frames: z-up, meters, the object stands on z = 0 with its front facing -y. At state 0 (q = 0)
every moving part touches the base: the drawer front rests on the cabinet's front edges, the
lid lies on the box walls, the doors close against the carcass.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from structuregs.capture.builtin_files import make_texture, write_urdf
from structuregs.capture.builtin_parts import (
    DOOR_HANDLE_HUE,
    BuiltinObject,
    DoorShape,
    DrawerShape,
    JointSpec,
    LinkSpec,
    Panel,
    PartSpec,
    box,
    carcass,
    door,
    drawer,
    shifted,
)
from structuregs.errors import AssetError

__all__ = [
    "BUILTIN_VERSION",
    "BuiltinObject",
    "JointSpec",
    "LinkSpec",
    "Panel",
    "PartSpec",
    "describe_builtins",
    "get_builtin",
    "list_builtins",
    "make_texture",
    "materialize",
    "write_urdf",
]

BUILTIN_VERSION = 1  # bump when geometry/textures change (invalidates the cache)


def _drawer() -> BuiltinObject:
    W, D, H, t, g = 0.40, 0.35, 0.30, 0.015, 0.003
    body = PartSpec("cabinet", carcass(W, D, H, t), (0.72, 0.55, 0.36), seed=11, stripes=0.6)
    link, slide = drawer(
        DrawerShape(
            "drawer",
            x=(-W / 2 + t + g, W / 2 - t - g),
            z=(t + g, H - t - 0.03),
            y=(-D / 2, D / 2 - t - 0.01),
            front_x=(-W / 2 + 0.002, W / 2 - 0.002),
            front_z=(0.002, H - 0.002),
            front_thickness=t,
            hue=(0.25, 0.45, 0.70),
            seed=12,
            travel=0.8 * D,
        )
    )
    return BuiltinObject(
        "drawer",
        "cabinet (0.40 x 0.35 x 0.30 m) with one prismatic drawer (0.28 m travel)",
        [LinkSpec("cabinet", [body]), link],
        [slide],
    )


def _hinged_box(name: str, W: float, D: float, H: float, t: float, tab: float) -> BuiltinObject:
    """A W x D x H box of wall thickness t whose lid (with a front tab ``tab`` wide) is hinged
    at the back top edge and opens up to 1.9 rad."""
    walls = [
        box((-W / 2, -D / 2, 0), (W / 2, D / 2, t)),
        box((-W / 2, -D / 2, t), (-W / 2 + t, D / 2, H)),
        box((W / 2 - t, -D / 2, t), (W / 2, D / 2, H)),
        box((-W / 2 + t, -D / 2, t), (W / 2 - t, -D / 2 + t, H)),
        box((-W / 2 + t, D / 2 - t, t), (W / 2 - t, D / 2, H)),
    ]
    hinge = np.array([0.0, D / 2, H])  # back top edge
    lid_panels = [
        box((-W / 2, -D / 2, H), (W / 2, D / 2, H + t)),
        box((-tab / 2, -D / 2 - tab / 4, H), (tab / 2, -D / 2, H + t)),  # front tab
    ]
    return BuiltinObject(
        name,
        f"box ({W:g} x {D:g} x {H:g} m) with a revolute lid hinged at the back edge",
        [
            LinkSpec("box", [PartSpec("box", walls, (0.80, 0.35, 0.25), seed=21, stripes=0.4)]),
            LinkSpec(
                "lid",
                [PartSpec("lid", shifted(lid_panels, hinge), (0.30, 0.62, 0.35), 22, 0.2)],
            ),
        ],
        [JointSpec("lid_hinge", "revolute", "box", "lid", tuple(hinge), (-1, 0, 0), 0.0, 1.9)],
    )


def _lid_box() -> BuiltinObject:
    return _hinged_box("lid_box", 0.35, 0.25, 0.15, 0.012, 0.08)


def _small_box() -> BuiltinObject:
    """A table-top box (a jewellery or tea box) for ``--scene desk``."""
    return _hinged_box("small_box", 0.16, 0.11, 0.08, 0.006, 0.04)


def _laptop() -> BuiltinObject:
    W, D, tb, ts = 0.32, 0.22, 0.022, 0.012
    base = [box((-W / 2, -D / 2, 0), (W / 2, D / 2, tb))]
    feet = [
        box(
            (sx * W / 2 - sx * 0.03 - 0.01, sy * D / 2 - sy * 0.03 - 0.01, -0.004),
            (sx * W / 2 - sx * 0.03 + 0.01, sy * D / 2 - sy * 0.03 + 0.01, 0.0),
        )
        for sx in (-1, 1)
        for sy in (-1, 1)
    ]
    hinge = np.array([0.0, D / 2, tb])  # back top edge of the base
    screen = shifted([box((-W / 2, -D / 2, tb), (W / 2, D / 2, tb + ts))], hinge)  # closed
    return BuiltinObject(
        "laptop",
        "laptop (0.32 x 0.22 m, closed 3.4 cm) whose screen opens about the back edge",
        [
            LinkSpec(
                "base",
                [
                    PartSpec("base", base, (0.35, 0.40, 0.55), seed=41, stripes=0.2),
                    PartSpec("feet", feet, (0.10, 0.10, 0.10), seed=42),
                ],
            ),
            LinkSpec(
                "screen", [PartSpec("screen", screen, (0.75, 0.72, 0.62), seed=43, stripes=0.3)]
            ),
        ],
        [
            JointSpec(
                "screen_hinge", "revolute", "base", "screen", tuple(hinge), (-1, 0, 0), 0.0, 2.0
            )
        ],
    )


LEFT_DOOR_HUE, RIGHT_DOOR_HUE = (0.62, 0.30, 0.22), (0.28, 0.50, 0.55)


def _two_door() -> BuiltinObject:
    W, D, H, t, g = 0.50, 0.30, 0.60, 0.015, 0.002
    shelf = box((-W / 2 + t, -D / 2, H / 2 - t / 2), (W / 2 - t, D / 2 - t, H / 2 + t / 2))
    body = PartSpec("cabinet", carcass(W, D, H, t) + [shelf], (0.78, 0.70, 0.52), 31, 0.6)
    doors = [
        door(
            W,
            D,
            t,
            g,
            DoorShape(
                side,
                (0.002, H - 0.002),
                (H / 2 - 0.08, H / 2 + 0.08),
                hue,
                seed,
                1.7,
                f"{side}_handle",
            ),
        )
        for side, hue, seed in (("left", LEFT_DOOR_HUE, 32), ("right", RIGHT_DOOR_HUE, 34))
    ]
    return BuiltinObject(
        "two_door",
        "cabinet (0.50 x 0.30 x 0.60 m) with a shelf and two revolute doors",
        [LinkSpec("cabinet", [body])] + [link for link, _ in doors],
        [joint for _, joint in doors],
    )


def _cabinet4() -> BuiltinObject:
    """Four movable parts: two doors over two drawers (doors and drawers open together)."""
    W, D, H, t, g = 0.60, 0.35, 0.64, 0.015, 0.003
    zm = H / 2  # the divider between the door compartment (above) and the drawers (below)
    panels = carcass(W, D, H, t) + [
        box((-W / 2 + t, -D / 2, zm - t / 2), (W / 2 - t, D / 2 - t, zm + t / 2)),  # divider
        box((-W / 2 + t, -D / 2, zm / 2 - t / 2), (W / 2 - t, D / 2 - t, zm / 2 + t / 2)),  # rail
    ]
    zc = 0.5 * (zm + H)  # door handles at the middle of the doors
    parts = [
        door(
            W,
            D,
            t,
            g,
            DoorShape(
                side,
                (zm + g, H - 0.002),
                (zc - 0.06, zc + 0.06),
                hue,
                seed,
                upper,
                f"{side}_door_handle",
            ),
        )
        for side, hue, seed, upper in (
            ("left", LEFT_DOOR_HUE, 52, 1.7),
            ("right", RIGHT_DOOR_HUE, 54, 1.4),
        )
    ]
    parts += [
        drawer(
            DrawerShape(
                name,
                x=(-W / 2 + t + g, W / 2 - t - g),
                z=(zlo + g, zhi - 0.03),
                y=(-D / 2, D / 2 - t - 0.01),
                front_x=(-W / 2 + 0.002, W / 2 - 0.002),
                front_z=(zlo + 0.002, zhi - 0.002),
                front_thickness=t,
                hue=hue,
                seed=seed,
                travel=travel,
            )
        )
        for name, (zlo, zhi), hue, seed, travel in (
            ("top_drawer", (zm / 2 + t / 2, zm - t / 2), (0.30, 0.55, 0.32), 56, 0.30),
            ("bottom_drawer", (t, zm / 2 - t / 2), (0.25, 0.45, 0.70), 58, 0.24),
        )
    ]
    cabinet = LinkSpec("cabinet", [PartSpec("cabinet", panels, (0.76, 0.66, 0.50), 51, 0.6)])
    return BuiltinObject(
        "cabinet4",
        "cabinet (0.60 x 0.35 x 0.64 m) with two revolute doors over two prismatic "
        "drawers (four movable parts)",
        [cabinet] + [link for link, _ in parts],
        [joint for _, joint in parts],
    )


def _kitchen_unit() -> BuiltinObject:
    """A kitchen base unit: a drawer over a door, under a worktop; its back goes to a wall."""
    W, D, H, t, g = 0.50, 0.45, 0.72, 0.018, 0.003
    zm, rail = 0.54, 0.03  # the rail between the door (below) and the drawer (above): 6 cm
    top = 0.03  # the worktop's thickness; it overhangs the fronts by 3 cm
    panels = carcass(W, D, H, t) + [
        box((-W / 2 + t, -D / 2, zm - rail), (W / 2 - t, -D / 2 + t, zm + rail)),  # rail
        box((-W / 2 + t, -D / 2 + t, zm - t / 2), (W / 2 - t, D / 2 - t, zm + t / 2)),  # shelf
        box((-W / 2, -D / 2 - t - 0.03, H), (W / 2, D / 2, H + top)),  # worktop
    ]
    hinge = np.array([-W / 2, -D / 2 - t, 0.0])  # the door's outer front corner (left)
    door_panel = shifted(
        [box((-W / 2 + g, -D / 2 - t, 0.002), (W / 2 - g, -D / 2, zm - rail - g))], hinge
    )
    hx = W / 2 - g - 0.05
    handle = shifted(
        [box((hx - 0.018, -D / 2 - t - 0.022, zm - 0.22), (hx, -D / 2 - t, zm - 0.08))], hinge
    )
    door_link = LinkSpec(
        "door",
        [
            PartSpec("door", door_panel, LEFT_DOOR_HUE, seed=62, stripes=0.5),
            PartSpec("door_handle", handle, DOOR_HANDLE_HUE, seed=63),
        ],
    )
    door_joint = JointSpec(
        "door_hinge", "revolute", "cabinet", "door", tuple(hinge), (0, 0, -1), 0.0, 1.6
    )
    drawer_link, slide = drawer(
        DrawerShape(
            "drawer",
            x=(-W / 2 + t + g, W / 2 - t - g),
            z=(zm + rail + g, H - t - 0.03),
            y=(-D / 2, D / 2 - t - 0.01),
            front_x=(-W / 2 + 0.002, W / 2 - 0.002),
            front_z=(zm + rail + g, H - 0.002),
            front_thickness=t,
            hue=(0.25, 0.45, 0.70),
            seed=64,
            travel=0.36,
        )
    )
    cabinet = LinkSpec("cabinet", [PartSpec("cabinet", panels, (0.80, 0.74, 0.60), 61, 0.6)])
    return BuiltinObject(
        "kitchen_unit",
        "kitchen base unit (0.50 x 0.45 x 0.75 m, worktop) with a prismatic drawer over a "
        "revolute door; its back goes against a wall (``--scene wall``)",
        [cabinet, drawer_link, door_link],
        [slide, door_joint],
    )


BUILTINS: dict[str, Callable[[], BuiltinObject]] = {
    "cabinet4": _cabinet4,
    "drawer": _drawer,
    "kitchen_unit": _kitchen_unit,
    "laptop": _laptop,
    "lid_box": _lid_box,
    "small_box": _small_box,
    "two_door": _two_door,
}


def list_builtins() -> list[str]:
    """Names accepted as ``builtin:NAME``."""
    return sorted(BUILTINS)


def describe_builtins() -> dict[str, str]:
    return {n: BUILTINS[n]().description for n in list_builtins()}


def get_builtin(name: str) -> BuiltinObject:
    if name not in BUILTINS:
        raise AssetError(f"unknown built-in object {name!r}; choose one of {list_builtins()}")
    return BUILTINS[name]()


def materialize(name: str) -> Path:
    """Write built-in ``name`` into the cache (once) and return its model.urdf path."""
    from structuregs.io_utils import atomic_output_dir, cache_dir

    obj = get_builtin(name)
    final = cache_dir() / "builtins" / f"{name}-v{BUILTIN_VERSION}"
    if (final / "model.urdf").is_file():
        return final / "model.urdf"
    with atomic_output_dir(final) as tmp:
        write_urdf(obj, tmp)
    return final / "model.urdf"
