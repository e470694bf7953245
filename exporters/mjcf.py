"""``model.xml`` (MJCF) and ``scene.xml`` from an ``ArticulatedAsset``.

Layout follows MuJoCo Menagerie: ``angle="radian"``, a class per asset with ``visual``
(contype 0, conaffinity 0, group 2) and ``collision`` (group 3) geom classes, explicit
inertials (``fullinertia`` in the body frame), limited joint ranges with damping, armature and
frictionloss, and a ``<contact>`` section excluding every parent/child pair and every pair of
bodies found touching at q = 0. The root body is welded to the world.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from exporters.asset import ArticulatedAsset
from exporters.inertia import fmt, fmt_vec, writable_inertia
from exporters.meshfiles import MESH_DIR, LinkFiles
from structuregs.geometry import matrix_to_quat

# MuJoCo's friction loss is a soft constraint: under a load below it, a joint creeps at about
# (1 - d) / (d b) times its free acceleration (d the impedance, b = 2 / (dmax timeconst)):
# 1.06 ms with the defaults (0.02 1, 0.9 0.95), so a lever held open by friction (a 35 kg
# PartNet stapler arm) creeps 1.1 deg in 2 s. These make it 50 times stiffer (timeconst = two
# steps of 2 ms; MuJoCo raises it with a longer step).
FRICTION_SOLREF = "0.004 1"
FRICTION_SOLIMP = "0.99 0.99 0.001"
# Distance (m) under which two bodies count as touching at rest and get an <exclude>.
TOUCH_MARGIN = 1e-3


def _pose_attrs(T: np.ndarray) -> str:
    q = matrix_to_quat(T[:3, :3])
    s = f' pos="{fmt_vec(T[:3, 3])}"'
    if not np.allclose(q, [1, 0, 0, 0], atol=0, rtol=0):
        s += f' quat="{fmt_vec(q)}"'
    return s


def mjcf_text(
    asset: ArticulatedAsset,
    files: dict[str, LinkFiles],
    excludes: list[tuple[str, str]] | None = None,
) -> str:
    cls = asset.name if asset.name not in ("visual", "collision", "main") else f"{asset.name}_model"
    out = [f"<mujoco model={quoteattr(asset.name)}>"]
    out.append(
        f'  <compiler angle="radian" meshdir="{MESH_DIR}" texturedir="{MESH_DIR}" autolimits="false"/>'
    )
    out.append('  <option integrator="implicitfast"/>')
    out += [
        "  <default>",
        f"    <default class={quoteattr(cls)}>",
        '      <default class="visual">',
        '        <geom type="mesh" contype="0" conaffinity="0" group="2" density="0"/>',
        "      </default>",
        '      <default class="collision">',
        '        <geom type="mesh" group="3" density="0"/>',
        "      </default>",
        "    </default>",
        "  </default>",
    ]
    # assets
    out.append("  <asset>")
    textures: list[str] = []
    for name in asset.ordered_links():
        for vf in files[name].visuals:
            if vf.texture and vf.texture not in textures:
                textures.append(vf.texture)
    for tex in textures:
        stem = tex[:-4]
        out.append(f'    <texture name="{stem}" type="2d" file="{tex}"/>')
        out.append(f'    <material name="{stem}" texture="{stem}"/>')
    for name in asset.ordered_links():
        for vf in files[name].visuals:
            # Visual meshes may be open or flat: shell inertia avoids "mesh volume too small";
            # they carry no mass anyway (density 0).
            for f in [p for p, _ in vf.color_parts] or [vf.file]:
                out.append(f'    <mesh name="{f[:-4]}" file="{f}" inertia="shell"/>')
        for cf in files[name].collisions:
            out.append(f'    <mesh name="{cf[:-4]}" file="{cf}"/>')
    out.append("  </asset>")

    out.append("  <worldbody>")

    def body(name: str, depth: int) -> None:
        pad = "  " * depth
        link = asset.link(name)
        j = asset.parent_joint(name)
        T = j.origin if j is not None else np.eye(4)
        extra = f" childclass={quoteattr(cls)}" if j is None else ""
        out.append(f"{pad}<body name={quoteattr(name)}{_pose_attrs(T)}{extra}>")
        if j is not None and j.type != "fixed":
            d = j.dynamics
            kind = "slide" if j.type == "prismatic" else "hinge"
            attrs = f'name={quoteattr(j.name)} type="{kind}" axis="{fmt_vec(j.axis)}"'
            if j.type in ("revolute", "prismatic"):
                assert j.limits is not None  # ArticulatedAsset validates: these joints have limits
                attrs += f' limited="true" range="{fmt(j.limits.lower)} {fmt(j.limits.upper)}"'
            else:
                attrs += ' limited="false"'
            attrs += (
                f' damping="{fmt(d.damping)}" armature="{fmt(d.armature)}"'
                f' frictionloss="{fmt(d.friction)}"'
            )
            if d.friction > 0:
                attrs += f' solreffriction="{FRICTION_SOLREF}" solimpfriction="{FRICTION_SOLIMP}"'
            out.append(f"{pad}  <joint {attrs}/>")
        if link.mass > 0:
            Iw = writable_inertia(link.inertia)
            full = [Iw[0, 0], Iw[1, 1], Iw[2, 2], Iw[0, 1], Iw[0, 2], Iw[1, 2]]
            out.append(
                f'{pad}  <inertial pos="{fmt_vec(link.com)}" mass="{fmt(link.mass)}" '
                f'fullinertia="{fmt_vec(full)}"/>'
            )
        for vf in files[name].visuals:
            if vf.color_parts:
                for f, rgba in vf.color_parts:
                    out.append(
                        f'{pad}  <geom class="visual" mesh="{f[:-4]}" rgba="{fmt_vec(rgba, 4)}"/>'
                    )
                continue
            look = (
                f'material="{vf.texture[:-4]}"' if vf.texture else f'rgba="{fmt_vec(vf.rgba, 4)}"'
            )
            out.append(f'{pad}  <geom class="visual" mesh="{vf.file[:-4]}" {look}/>')
        for cf in files[name].collisions:
            out.append(f'{pad}  <geom name="{cf[:-4]}" class="collision" mesh="{cf[:-4]}"/>')
        for cj in asset.child_joints(name):
            body(cj.child, depth + 1)
        out.append(f"{pad}</body>")

    body(asset.root, 2)
    out.append("  </worldbody>")
    pairs = sorted({tuple(p) for p in (excludes or [])})
    if pairs:
        out.append("  <contact>")
        out += [f"    <exclude body1={quoteattr(a)} body2={quoteattr(b)}/>" for a, b in pairs]
        out.append("  </contact>")
    out.append("</mujoco>")
    return "\n".join(out) + "\n"


def parent_child_pairs(asset: ArticulatedAsset) -> list[tuple[str, str]]:
    return [(j.parent, j.child) for j in asset.joints]


def touching_pairs(model_xml: Path, margin: float = TOUCH_MARGIN) -> list[tuple[str, str]]:
    """Body pairs whose collision geoms are within ``margin`` of each other at q = 0."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(model_xml))
    for g in spec.geoms:
        g.margin = margin
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    pairs = set()
    for c in data.contact[: data.ncon]:
        if c.dist > margin:
            continue
        b1, b2 = model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]
        if b1 == b2:
            continue
        n1, n2 = model.body(b1).name, model.body(b2).name
        pairs.add(tuple(sorted((n1, n2))))
    return sorted(pairs)


def scene_text(asset: ArticulatedAsset, floor_z: float) -> str:
    return (
        "\n".join(
            [
                f"<mujoco model={quoteattr(asset.name + '_scene')}>",
                '  <include file="model.xml"/>',
                '  <statistic center="0 0 0.5" extent="1.5"/>',
                "  <visual>",
                '    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>',
                '    <global azimuth="150" elevation="-20"/>',
                "  </visual>",
                "  <asset>",
                '    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>',
                '    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" '
                'rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>',
                '    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>',
                "  </asset>",
                "  <worldbody>",
                '    <light pos="0 0 3" dir="0 0 -1" directional="true"/>',
                f'    <geom name="floor" pos="0 0 {fmt(floor_z)}" size="0 0 0.05" type="plane" material="groundplane"/>',
                "  </worldbody>",
                "</mujoco>",
            ]
        )
        + "\n"
    )
