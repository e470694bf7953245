"""Built-in procedural articulated objects, usable anywhere an asset path is (``builtin:NAME``).

Each object is made of box panels and materialized once into the cache as a URDF with textured
OBJ visuals (one OBJ + MTL + PNG per link part), box collisions and inertias::

    <cache>/builtins/<name>-v<N>/model.urdf, meshes/*.obj|.mtl, textures/*.png

Frames: z-up, meters, the object stands on z = 0 with its front facing -y. At state 0 (q = 0)
every moving part touches the base: the drawer front rests on the cabinet's front edges, the
lid lies on the box walls, the doors close against the carcass.

Textures are periodic 1/f noise with stripes and speckles (FFT-filtered white noise, so they
tile without seams), one hue per part, so photometric fitting has gradients to follow and can
tell the parts apart.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from structuregs.errors import AssetError

BUILTIN_VERSION = 1  # bump when geometry/textures change (invalidates the cache)
TEXTURE_SIZE = 512
TEXELS_PER_METER = 1024.0 / 0.5  # 1 texture repeat per 0.25 m
WOOD_DENSITY = 600.0  # kg/m^3, for inertias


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


def _box(lo, hi) -> Panel:
    return Panel(tuple(float(v) for v in lo), tuple(float(v) for v in hi))


# ----------------------------------------------------------------------------------------------
# objects


def _carcass(W: float, D: float, H: float, t: float) -> list[Panel]:
    """Open-front box (front at -y): bottom, top, left, right, back."""
    return [
        _box((-W / 2, -D / 2, 0), (W / 2, D / 2, t)),
        _box((-W / 2, -D / 2, H - t), (W / 2, D / 2, H)),
        _box((-W / 2, -D / 2, t), (-W / 2 + t, D / 2, H - t)),
        _box((W / 2 - t, -D / 2, t), (W / 2, D / 2, H - t)),
        _box((-W / 2 + t, D / 2 - t, t), (W / 2 - t, D / 2, H - t)),
    ]


def _drawer() -> BuiltinObject:
    W, D, H, t, g = 0.40, 0.35, 0.30, 0.015, 0.003
    body = PartSpec("cabinet", _carcass(W, D, H, t), (0.72, 0.55, 0.36), seed=11, stripes=0.6)
    x0, x1 = -W / 2 + t + g, W / 2 - t - g
    z0, z1 = t + g, H - t - 0.03
    y0, y1 = -D / 2, D / 2 - t - 0.01
    tw = 0.01
    drawer_box = [
        _box((x0, y0, z0), (x1, y1, z0 + tw)),  # bottom
        _box((x0, y0, z0 + tw), (x0 + tw, y1, z1)),  # left side
        _box((x1 - tw, y0, z0 + tw), (x1, y1, z1)),  # right side
        _box((x0 + tw, y1 - tw, z0 + tw), (x1 - tw, y1, z1)),  # back
        _box((-W / 2 + 0.002, -D / 2 - t, 0.002), (W / 2 - 0.002, -D / 2, H - 0.002)),  # front
    ]
    handle = [_box((-0.07, -D / 2 - t - 0.022, H / 2 - 0.012), (0.07, -D / 2 - t, H / 2 + 0.012))]
    drawer = [
        PartSpec("drawer", drawer_box, (0.25, 0.45, 0.70), seed=12, stripes=0.3),
        PartSpec("drawer_handle", handle, (0.15, 0.15, 0.17), seed=13),
    ]
    return BuiltinObject(
        "drawer",
        "cabinet (0.40 x 0.35 x 0.30 m) with one prismatic drawer (0.28 m travel)",
        [LinkSpec("cabinet", [body]), LinkSpec("drawer", drawer)],
        [
            JointSpec(
                "drawer_slide",
                "prismatic",
                "cabinet",
                "drawer",
                (0, 0, 0),
                (0, -1, 0),
                0.0,
                0.8 * D,
            )
        ],
    )


def _lid_box() -> BuiltinObject:
    W, D, H, t = 0.35, 0.25, 0.15, 0.012
    walls = [
        _box((-W / 2, -D / 2, 0), (W / 2, D / 2, t)),
        _box((-W / 2, -D / 2, t), (-W / 2 + t, D / 2, H)),
        _box((W / 2 - t, -D / 2, t), (W / 2, D / 2, H)),
        _box((-W / 2 + t, -D / 2, t), (W / 2 - t, -D / 2 + t, H)),
        _box((-W / 2 + t, D / 2 - t, t), (W / 2 - t, D / 2, H)),
    ]
    hinge = np.array([0.0, D / 2, H])  # back top edge
    lid_panels = [
        _box((-W / 2, -D / 2, H), (W / 2, D / 2, H + t)),
        _box((-0.04, -D / 2 - 0.02, H), (0.04, -D / 2, H + t)),
    ]  # front tab
    lid_panels = [_box(np.array(p.lo) - hinge, np.array(p.hi) - hinge) for p in lid_panels]
    return BuiltinObject(
        "lid_box",
        "box (0.35 x 0.25 x 0.15 m) with a revolute lid hinged at the back edge",
        [
            LinkSpec("box", [PartSpec("box", walls, (0.80, 0.35, 0.25), seed=21, stripes=0.4)]),
            LinkSpec(
                "lid", [PartSpec("lid", lid_panels, (0.30, 0.62, 0.35), seed=22, stripes=0.2)]
            ),
        ],
        [JointSpec("lid_hinge", "revolute", "box", "lid", tuple(hinge), (-1, 0, 0), 0.0, 1.9)],
    )


def _laptop() -> BuiltinObject:
    W, D, tb, ts = 0.32, 0.22, 0.022, 0.012
    base = [_box((-W / 2, -D / 2, 0), (W / 2, D / 2, tb))]
    feet = [
        _box(
            (sx * W / 2 - sx * 0.03 - 0.01, sy * D / 2 - sy * 0.03 - 0.01, -0.004),
            (sx * W / 2 - sx * 0.03 + 0.01, sy * D / 2 - sy * 0.03 + 0.01, 0.0),
        )
        for sx in (-1, 1)
        for sy in (-1, 1)
    ]
    hinge = np.array([0.0, D / 2, tb])  # back top edge of the base
    screen = [_box((-W / 2, -D / 2, tb), (W / 2, D / 2, tb + ts))]  # closed, lying on the base
    screen = [_box(np.array(p.lo) - hinge, np.array(p.hi) - hinge) for p in screen]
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


def _two_door() -> BuiltinObject:
    W, D, H, t, g = 0.50, 0.30, 0.60, 0.015, 0.002
    panels = _carcass(W, D, H, t) + [
        _box((-W / 2 + t, -D / 2, H / 2 - t / 2), (W / 2 - t, D / 2 - t, H / 2 + t / 2))
    ]
    body = PartSpec("cabinet", panels, (0.78, 0.70, 0.52), seed=31, stripes=0.6)
    doors, joints = [], []
    for side, sign, hue, seed in (
        ("left", -1, (0.62, 0.30, 0.22), 32),
        ("right", 1, (0.28, 0.50, 0.55), 34),
    ):
        hinge = np.array(
            [sign * W / 2, -D / 2 - t, 0.0]
        )  # outer front corner: the door swings clear
        # door in the hinge frame: extends toward the center (-sign x), behind the hinge line (+y)
        xa, xb = sorted((0.0, -sign * (W / 2 - g)))
        door = [_box((xa, 0.0, 0.002), (xb, t, H - 0.002))]
        hx = -sign * (W / 2 - g - 0.05)
        handle = [
            _box(
                (min(hx, hx - sign * 0.018), -0.022, H / 2 - 0.08),
                (max(hx, hx - sign * 0.018), 0.0, H / 2 + 0.08),
            )
        ]
        doors.append(
            LinkSpec(
                f"{side}_door",
                [
                    PartSpec(f"{side}_door", door, hue, seed=seed, stripes=0.5),
                    PartSpec(f"{side}_handle", handle, (0.12, 0.12, 0.14), seed=seed + 1),
                ],
            )
        )
        # opening outward (-y): left door about -z, right door about +z
        joints.append(
            JointSpec(
                f"{side}_door_hinge",
                "revolute",
                "cabinet",
                f"{side}_door",
                tuple(hinge),
                (0, 0, -1 if sign < 0 else 1),
                0.0,
                1.7,
            )
        )
    return BuiltinObject(
        "two_door",
        "cabinet (0.50 x 0.30 x 0.60 m) with a shelf and two revolute doors",
        [LinkSpec("cabinet", [body])] + doors,
        joints,
    )


def _drawer_link(
    name: str,
    x: tuple[float, float],
    z: tuple[float, float],
    y: tuple[float, float],
    front: tuple[tuple[float, float], tuple[float, float], float],
    hue,
    seed: int,
) -> LinkSpec:
    """A drawer link (open box of 1 cm walls, a front panel and a handle), at q = 0.

    x, z: inner extent of its box; y: (front, back) of its box; front: ((x0, x1), (z0, z1), t)
    of the front panel lying in front of y[0]."""
    (x0, x1), (z0, z1), (y0, y1), tw = x, z, y, 0.01
    (fx0, fx1), (fz0, fz1), ft = front
    box = [
        _box((x0, y0, z0), (x1, y1, z0 + tw)),  # bottom
        _box((x0, y0, z0 + tw), (x0 + tw, y1, z1)),  # left side
        _box((x1 - tw, y0, z0 + tw), (x1, y1, z1)),  # right side
        _box((x0 + tw, y1 - tw, z0 + tw), (x1 - tw, y1, z1)),  # back
        _box((fx0, y0 - ft, fz0), (fx1, y0, fz1)),  # front
    ]
    zc = 0.5 * (fz0 + fz1)
    handle = [_box((-0.07, y0 - ft - 0.022, zc - 0.012), (0.07, y0 - ft, zc + 0.012))]
    return LinkSpec(
        name,
        [
            PartSpec(name, box, hue, seed=seed, stripes=0.3),
            PartSpec(f"{name}_handle", handle, (0.15, 0.15, 0.17), seed=seed + 1),
        ],
    )


def _cabinet4() -> BuiltinObject:
    """Four movable parts: two doors over two drawers (doors and drawers open together)."""
    W, D, H, t, g = 0.60, 0.35, 0.64, 0.015, 0.003
    zm = H / 2  # the divider between the door compartment (above) and the drawers (below)
    panels = _carcass(W, D, H, t) + [
        _box((-W / 2 + t, -D / 2, zm - t / 2), (W / 2 - t, D / 2 - t, zm + t / 2)),  # divider
        _box((-W / 2 + t, -D / 2, zm / 2 - t / 2), (W / 2 - t, D / 2 - t, zm / 2 + t / 2)),  # rail
    ]
    links = [
        LinkSpec("cabinet", [PartSpec("cabinet", panels, (0.76, 0.66, 0.50), seed=51, stripes=0.6)])
    ]
    joints = []
    for side, sign, hue, seed, upper in (
        ("left", -1, (0.62, 0.30, 0.22), 52, 1.7),
        ("right", 1, (0.28, 0.50, 0.55), 54, 1.4),
    ):
        hinge = np.array([sign * W / 2, -D / 2 - t, 0.0])
        xa, xb = sorted((0.0, -sign * (W / 2 - g)))
        door = [_box((xa, 0.0, zm + g), (xb, t, H - 0.002))]
        hx = -sign * (W / 2 - g - 0.05)
        zc = 0.5 * (zm + H)
        handle = [
            _box(
                (min(hx, hx - sign * 0.018), -0.022, zc - 0.06),
                (max(hx, hx - sign * 0.018), 0.0, zc + 0.06),
            )
        ]
        links.append(
            LinkSpec(
                f"{side}_door",
                [
                    PartSpec(f"{side}_door", door, hue, seed=seed, stripes=0.5),
                    PartSpec(f"{side}_door_handle", handle, (0.12, 0.12, 0.14), seed=seed + 1),
                ],
            )
        )
        joints.append(
            JointSpec(
                f"{side}_door_hinge",
                "revolute",
                "cabinet",
                f"{side}_door",
                tuple(hinge),
                (0, 0, -1 if sign < 0 else 1),
                0.0,
                upper,
            )
        )
    xin = (-W / 2 + t + g, W / 2 - t - g)
    yin = (-D / 2, D / 2 - t - 0.01)
    for name, (zlo, zhi), hue, seed, upper in (
        ("top_drawer", (zm / 2 + t / 2, zm - t / 2), (0.30, 0.55, 0.32), 56, 0.30),
        ("bottom_drawer", (t, zm / 2 - t / 2), (0.25, 0.45, 0.70), 58, 0.24),
    ):
        links.append(
            _drawer_link(
                name,
                xin,
                (zlo + g, zhi - 0.03),
                yin,
                ((-W / 2 + 0.002, W / 2 - 0.002), (zlo + 0.002, zhi - 0.002), t),
                hue,
                seed,
            )
        )
        joints.append(
            JointSpec(
                f"{name}_slide", "prismatic", "cabinet", name, (0, 0, 0), (0, -1, 0), 0.0, upper
            )
        )
    return BuiltinObject(
        "cabinet4",
        "cabinet (0.60 x 0.35 x 0.64 m) with two revolute doors over two prismatic "
        "drawers (four movable parts)",
        links,
        joints,
    )


BUILTINS: dict[str, Callable[[], BuiltinObject]] = {
    "cabinet4": _cabinet4,
    "drawer": _drawer,
    "laptop": _laptop,
    "lid_box": _lid_box,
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


# ----------------------------------------------------------------------------------------------
# textures and meshes


def make_texture(hue, seed: int, stripes: float = 0.0, size: int = TEXTURE_SIZE) -> np.ndarray:
    """Periodic (tileable) texture [size, size, 3] uint8: 1/f noise + stripes + speckles."""
    rng = np.random.default_rng(seed)
    f = np.fft.fftfreq(size)
    fr = np.sqrt(f[:, None] ** 2 + f[None, :] ** 2)
    fr[0, 0] = 1.0
    amp = 1.0 / fr**1.1
    amp[0, 0] = 0.0

    def noise(aniso=(1.0, 1.0)) -> np.ndarray:
        ff = np.sqrt((f[:, None] * aniso[0]) ** 2 + (f[None, :] * aniso[1]) ** 2)
        ff[0, 0] = 1.0
        a = 1.0 / ff**1.1
        a[0, 0] = 0.0
        spec = a * np.exp(2j * np.pi * rng.random((size, size)))
        n = np.real(np.fft.ifft2(spec))
        return (n - n.mean()) / (n.std() + 1e-12)

    n = noise()
    val = 1.0 + 0.16 * n
    if stripes > 0:  # wood-like: noise stretched along u, folded into bands
        s = noise(aniso=(1.0, 12.0))
        val += stripes * 0.12 * np.sin(6.0 * s)
    speck = rng.random((size, size)) < 0.004
    val = np.where(speck, val * 0.55, val)
    tint = 1.0 + 0.05 * np.stack([noise(), noise(), noise()], -1)
    rgb = np.clip(np.asarray(hue)[None, None, :] * val[..., None] * tint, 0, 1)
    return (rgb * 255 + 0.5).astype(np.uint8)


_FACES = [  # (axis, sign): the face of a box with outward normal sign * e_axis
    (0, -1),
    (0, 1),
    (1, -1),
    (1, 1),
    (2, -1),
    (2, 1),
]


def box_mesh(panel: Panel, uv_offset: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Box -> (vertices [24, 3], uv [24, 2], faces [12, 3]) with outward CCW faces, UVs planar
    per face in meters * TEXELS_PER_METER / TEXTURE_SIZE (textures repeat)."""
    lo, hi = np.asarray(panel.lo), np.asarray(panel.hi)
    verts, uvs, faces = [], [], []
    for fi, (ax, sg) in enumerate(_FACES):
        u_ax, v_ax = [a for a in range(3) if a != ax]
        # in-plane order such that (u x v) is the outward normal: CCW faces seen from outside
        if np.cross(np.eye(3)[u_ax], np.eye(3)[v_ax])[ax] * sg < 0:
            u_ax, v_ax = v_ax, u_ax
        c = hi[ax] if sg > 0 else lo[ax]
        base = len(verts)
        for du, dv in ((0, 0), (1, 0), (1, 1), (0, 1)):
            p = np.zeros(3)
            p[ax] = c
            p[u_ax] = hi[u_ax] if du else lo[u_ax]
            p[v_ax] = hi[v_ax] if dv else lo[v_ax]
            verts.append(p)
            uvs.append(
                np.array([p[u_ax], p[v_ax]]) * TEXELS_PER_METER / TEXTURE_SIZE + uv_offset[fi]
            )
        faces += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return np.array(verts), np.array(uvs), np.array(faces)


def _write_part(part: PartSpec, mesh_dir: Path, tex_dir: Path) -> str:
    from PIL import Image

    rng = np.random.default_rng(part.seed + 1000)
    V, UV, F = [], [], []
    for p in part.panels:
        v, uv, f = box_mesh(p, rng.random((6, 2)))
        F.append(f + sum(len(x) for x in V))
        V.append(v)
        UV.append(uv)
    V, UV, F = np.vstack(V), np.vstack(UV), np.vstack(F)
    Image.fromarray(make_texture(part.hue, part.seed, part.stripes)).save(
        tex_dir / f"{part.name}.png"
    )
    (mesh_dir / f"{part.name}.mtl").write_text(
        f"newmtl {part.name}\nKa 0 0 0\nKd 1 1 1\nKs 0.05 0.05 0.05\nNs 10\nd 1\n"
        f"map_Kd ../textures/{part.name}.png\n"
    )
    lines = [f"mtllib {part.name}.mtl", f"o {part.name}"]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in V]
    lines += [f"vt {u:.9g} {w:.9g}" for u, w in UV]
    lines.append(f"usemtl {part.name}")
    lines += [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in (F + 1)]
    (mesh_dir / f"{part.name}.obj").write_text("\n".join(lines) + "\n")
    return f"meshes/{part.name}.obj"


def _inertial(panels: list[Panel]) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, center of mass [3], inertia about the COM [3, 3] of solid wood panels."""
    ms, cs, Is = [], [], []
    for p in panels:
        e = np.asarray(p.hi) - np.asarray(p.lo)
        m = WOOD_DENSITY * float(np.prod(e))
        ms.append(m)
        cs.append(0.5 * (np.asarray(p.hi) + np.asarray(p.lo)))
        Is.append(
            m
            / 12.0
            * np.diag([e[1] ** 2 + e[2] ** 2, e[0] ** 2 + e[2] ** 2, e[0] ** 2 + e[1] ** 2])
        )
    M = float(sum(ms))
    com = sum(m * c for m, c in zip(ms, cs)) / M
    I = np.zeros((3, 3))
    for m, c, Ii in zip(ms, cs, Is):
        d = c - com
        I += Ii + m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    return M, com, I


def write_urdf(obj: BuiltinObject, out: Path) -> Path:
    """Write ``obj`` as model.urdf + meshes/ + textures/ into the folder ``out``."""
    mesh_dir, tex_dir = out / "meshes", out / "textures"
    mesh_dir.mkdir(parents=True, exist_ok=True)
    tex_dir.mkdir(parents=True, exist_ok=True)

    def f(a) -> str:
        return " ".join(f"{float(x):.9g}" for x in a)

    lines = ['<?xml version="1.0"?>', f'<robot name="{obj.name}">']
    for link in obj.links:
        panels = [p for part in link.parts for p in part.panels]
        M, com, I = _inertial(panels)
        lines.append(f'  <link name="{link.name}">')
        lines.append(
            f'    <inertial><origin xyz="{f(com)}" rpy="0 0 0"/><mass value="{M:.9g}"/>'
            f'<inertia ixx="{I[0, 0]:.9g}" ixy="{I[0, 1]:.9g}" ixz="{I[0, 2]:.9g}" '
            f'iyy="{I[1, 1]:.9g}" iyz="{I[1, 2]:.9g}" izz="{I[2, 2]:.9g}"/></inertial>'
        )
        for part in link.parts:
            mesh = _write_part(part, mesh_dir, tex_dir)
            lines.append(
                f'    <visual name="{part.name}"><origin xyz="0 0 0" rpy="0 0 0"/>'
                f'<geometry><mesh filename="{mesh}"/></geometry></visual>'
            )
        for i, p in enumerate(panels):
            c = 0.5 * (np.asarray(p.hi) + np.asarray(p.lo))
            e = np.asarray(p.hi) - np.asarray(p.lo)
            lines.append(
                f'    <collision name="{link.name}_{i}"><origin xyz="{f(c)}" rpy="0 0 0"/>'
                f'<geometry><box size="{f(e)}"/></geometry></collision>'
            )
        lines.append("  </link>")
    for j in obj.joints:
        lines.append(f'  <joint name="{j.name}" type="{j.type}">')
        lines.append(f'    <parent link="{j.parent}"/><child link="{j.child}"/>')
        lines.append(f'    <origin xyz="{f(j.origin)}" rpy="0 0 0"/><axis xyz="{f(j.axis)}"/>')
        lines.append(
            f'    <limit lower="{j.lower:.9g}" upper="{j.upper:.9g}" effort="10" velocity="1"/>'
        )
        lines.append("  </joint>")
    lines.append("</robot>")
    urdf = out / "model.urdf"
    urdf.write_text("\n".join(lines) + "\n")
    return urdf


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
