"""The vocabulary the built-in objects are made of: box panels, textured parts, links, joints,
and the shapes several objects share (an open-front carcass, a hinged door, a sliding drawer).

Frames: z-up, meters; a panel is an axis-aligned box given by its min and max corners in its
link's frame. A joint's origin places the child frame in the parent frame without rotation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

HANDLE_HUE = (0.15, 0.15, 0.17)  # dark handles on drawers
DOOR_HANDLE_HUE = (0.12, 0.12, 0.14)
DRAWER_WALL = 0.01  # m, thickness of a drawer's bottom, sides and back


@dataclass
class Panel:
    lo: tuple[float, float, float]  # box min corner, in the link frame
    hi: tuple[float, float, float]  # box max corner


@dataclass
class PartSpec:
    """A group of panels with one texture (a link may have several, e.g. a body and a handle)."""

    name: str
    panels: list[Panel]
    hue: tuple[float, float, float]  # base RGB in [0, 1]
    seed: int
    stripes: float = 0.0  # strength of wood-like stripes


@dataclass
class LinkSpec:
    name: str
    parts: list[PartSpec]


@dataclass
class JointSpec:
    name: str
    type: str  # "revolute" | "prismatic"
    parent: str
    child: str
    origin: tuple[float, float, float]  # child frame origin in the parent frame (no rotation)
    axis: tuple[float, float, float]
    lower: float
    upper: float


@dataclass
class BuiltinObject:
    name: str
    description: str
    links: list[LinkSpec]
    joints: list[JointSpec] = field(default_factory=list)


def box(lo, hi) -> Panel:
    x0, y0, z0 = (float(v) for v in lo)
    x1, y1, z1 = (float(v) for v in hi)
    return Panel((x0, y0, z0), (x1, y1, z1))


def shifted(panels: Sequence[Panel], origin) -> list[Panel]:
    """``panels`` expressed in a frame whose origin is ``origin`` (e.g. a hinge line)."""
    o = np.asarray(origin)
    return [box(np.array(p.lo) - o, np.array(p.hi) - o) for p in panels]


def carcass(W: float, D: float, H: float, t: float) -> list[Panel]:
    """Open-front box (front at -y): bottom, top, left, right, back."""
    return [
        box((-W / 2, -D / 2, 0), (W / 2, D / 2, t)),
        box((-W / 2, -D / 2, H - t), (W / 2, D / 2, H)),
        box((-W / 2, -D / 2, t), (-W / 2 + t, D / 2, H - t)),
        box((W / 2 - t, -D / 2, t), (W / 2, D / 2, H - t)),
        box((-W / 2 + t, D / 2 - t, t), (W / 2 - t, D / 2, H - t)),
    ]


@dataclass(frozen=True)
class DoorShape:
    """One door of a carcass of width W and depth D (walls t) closing its front at q = 0."""

    side: str  # "left" (hinged at -x) or "right" (hinged at +x)
    z: tuple[float, float]  # bottom and top of the door panel
    handle_z: tuple[float, float]  # bottom and top of the handle
    hue: tuple[float, float, float]
    seed: int  # the door's texture; the handle uses seed + 1
    upper: float  # opening angle, rad
    handle_name: str  # name of the handle part


def door(W: float, D: float, t: float, gap: float, shape: DoorShape) -> tuple[LinkSpec, JointSpec]:
    """A door link (panel + handle) and its revolute hinge on the cabinet, at q = 0.

    The hinge sits on the outer front corner of the carcass, so the door swings clear of it; the
    door lies in the hinge frame, extending toward the center (-sign x) behind the hinge line
    (+y). Both doors open outward (-y): the left one about -z, the right one about +z."""
    sign = -1 if shape.side == "left" else 1
    hinge = np.array([sign * W / 2, -D / 2 - t, 0.0])
    xa, xb = sorted((0.0, -sign * (W / 2 - gap)))
    panel = [box((xa, 0.0, shape.z[0]), (xb, t, shape.z[1]))]
    hx = -sign * (W / 2 - gap - 0.05)
    handle = [
        box(
            (min(hx, hx - sign * 0.018), -0.022, shape.handle_z[0]),
            (max(hx, hx - sign * 0.018), 0.0, shape.handle_z[1]),
        )
    ]
    name = f"{shape.side}_door"
    link = LinkSpec(
        name,
        [
            PartSpec(name, panel, shape.hue, seed=shape.seed, stripes=0.5),
            PartSpec(shape.handle_name, handle, DOOR_HANDLE_HUE, seed=shape.seed + 1),
        ],
    )
    joint = JointSpec(
        f"{name}_hinge", "revolute", "cabinet", name, tuple(hinge), (0, 0, sign), 0.0, shape.upper
    )
    return link, joint


@dataclass(frozen=True)
class DrawerShape:
    """One drawer at q = 0: an open box of DRAWER_WALL walls, a front panel and a handle."""

    name: str
    x: tuple[float, float]  # outer x extent of its box
    z: tuple[float, float]  # bottom and top of its box
    y: tuple[float, float]  # front and back of its box
    front_x: tuple[float, float]  # extent of the front panel lying in front of y[0]
    front_z: tuple[float, float]
    front_thickness: float
    hue: tuple[float, float, float]
    seed: int  # the drawer's texture; the handle uses seed + 1
    travel: float  # m, along -y


def drawer(shape: DrawerShape) -> tuple[LinkSpec, JointSpec]:
    """A drawer link (box, front, handle centered on the front) and its prismatic slide."""
    (x0, x1), (z0, z1), (y0, y1), tw = shape.x, shape.z, shape.y, DRAWER_WALL
    (fx0, fx1), (fz0, fz1), ft = shape.front_x, shape.front_z, shape.front_thickness
    panels = [
        box((x0, y0, z0), (x1, y1, z0 + tw)),  # bottom
        box((x0, y0, z0 + tw), (x0 + tw, y1, z1)),  # left side
        box((x1 - tw, y0, z0 + tw), (x1, y1, z1)),  # right side
        box((x0 + tw, y1 - tw, z0 + tw), (x1 - tw, y1, z1)),  # back
        box((fx0, y0 - ft, fz0), (fx1, y0, fz1)),  # front
    ]
    zc = 0.5 * (fz0 + fz1)
    handle = [box((-0.07, y0 - ft - 0.022, zc - 0.012), (0.07, y0 - ft, zc + 0.012))]
    link = LinkSpec(
        shape.name,
        [
            PartSpec(shape.name, panels, shape.hue, seed=shape.seed, stripes=0.3),
            PartSpec(f"{shape.name}_handle", handle, HANDLE_HUE, seed=shape.seed + 1),
        ],
    )
    joint = JointSpec(
        f"{shape.name}_slide",
        "prismatic",
        "cabinet",
        shape.name,
        (0, 0, 0),
        (0, -1, 0),
        0.0,
        shape.travel,
    )
    return link, joint
