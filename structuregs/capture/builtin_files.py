"""A built-in object written to files: a URDF (built with lxml) next to one textured OBJ + MTL +
PNG per part, box collisions and solid-wood inertias::

    <folder>/model.urdf, meshes/*.obj|.mtl, textures/*.png

Textures are periodic 1/f noise with stripes and speckles (FFT-filtered white noise, so they
tile without seams), one hue per part, so photometric fitting has gradients to follow and can
tell the parts apart.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from lxml import etree

from structuregs.capture.builtin_parts import BuiltinObject, JointSpec, LinkSpec, Panel, PartSpec

TEXTURE_SIZE = 512
TEXELS_PER_METER = 1024.0 / 0.5  # 1 texture repeat per 0.25 m
WOOD_DENSITY = 600.0  # kg/m^3, for inertias
JOINT_EFFORT = 10.0  # N or N m: the URDF <limit> needs one; the renderer poses joints directly
JOINT_VELOCITY = 1.0  # m/s or rad/s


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
    verts: list[np.ndarray] = []
    uvs: list[np.ndarray] = []
    faces: list[list[int]] = []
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
    Vs: list[np.ndarray] = []
    UVs: list[np.ndarray] = []
    Fs: list[np.ndarray] = []
    for p in part.panels:
        v, uv, f = box_mesh(p, rng.random((6, 2)))
        Fs.append(f + sum(len(x) for x in Vs))
        Vs.append(v)
        UVs.append(uv)
    V, UV, F = np.vstack(Vs), np.vstack(UVs), np.vstack(Fs)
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
    com = sum((m * c for m, c in zip(ms, cs)), np.zeros(3)) / M
    I = np.zeros((3, 3))
    for m, c, Ii in zip(ms, cs, Is):
        d = c - com
        I += Ii + m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    return M, com, I


def _vec(a) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.ravel(a))


def _origin(parent, xyz) -> None:
    etree.SubElement(parent, "origin", xyz=_vec(xyz), rpy="0 0 0")


def _link_element(robot, link: LinkSpec, mesh_dir: Path, tex_dir: Path) -> None:
    """``<link>``: the inertial of all its panels, one mesh visual per part, one box per panel."""
    panels = [p for part in link.parts for p in part.panels]
    mass, com, inertia = _inertial(panels)
    el = etree.SubElement(robot, "link", name=link.name)
    inertial = etree.SubElement(el, "inertial")
    _origin(inertial, com)
    etree.SubElement(inertial, "mass", value=f"{mass:.9g}")
    names = {
        "ixx": (0, 0),
        "ixy": (0, 1),
        "ixz": (0, 2),
        "iyy": (1, 1),
        "iyz": (1, 2),
        "izz": (2, 2),
    }
    etree.SubElement(inertial, "inertia", {k: f"{inertia[ij]:.9g}" for k, ij in names.items()})
    for part in link.parts:
        visual = etree.SubElement(el, "visual", name=part.name)
        _origin(visual, (0, 0, 0))
        mesh = _write_part(part, mesh_dir, tex_dir)
        etree.SubElement(etree.SubElement(visual, "geometry"), "mesh", filename=mesh)
    for i, p in enumerate(panels):
        collision = etree.SubElement(el, "collision", name=f"{link.name}_{i}")
        _origin(collision, 0.5 * (np.asarray(p.hi) + np.asarray(p.lo)))
        size = np.asarray(p.hi) - np.asarray(p.lo)
        etree.SubElement(etree.SubElement(collision, "geometry"), "box", size=_vec(size))


def _joint_element(robot, joint: JointSpec) -> None:
    el = etree.SubElement(robot, "joint", name=joint.name, type=joint.type)
    etree.SubElement(el, "parent", link=joint.parent)
    etree.SubElement(el, "child", link=joint.child)
    _origin(el, joint.origin)
    etree.SubElement(el, "axis", xyz=_vec(joint.axis))
    etree.SubElement(
        el,
        "limit",
        lower=f"{joint.lower:.9g}",
        upper=f"{joint.upper:.9g}",
        effort=f"{JOINT_EFFORT:g}",
        velocity=f"{JOINT_VELOCITY:g}",
    )


def write_urdf(obj: BuiltinObject, out: Path) -> Path:
    """Write ``obj`` as model.urdf + meshes/ + textures/ into the folder ``out``."""
    mesh_dir, tex_dir = out / "meshes", out / "textures"
    mesh_dir.mkdir(parents=True, exist_ok=True)
    tex_dir.mkdir(parents=True, exist_ok=True)
    robot = etree.Element("robot", name=obj.name)
    for link in obj.links:
        _link_element(robot, link, mesh_dir, tex_dir)
    for joint in obj.joints:
        _joint_element(robot, joint)
    urdf = out / "model.urdf"
    urdf.write_bytes(
        etree.tostring(robot, pretty_print=True, xml_declaration=True, encoding="utf-8")
    )
    return urdf
