"""``model.urdf`` from an ``ArticulatedAsset`` (string-built so element order and floats are fixed).

Every link with mass gets an explicit ``<inertial>`` (center of mass, full tensor in the link
axes). Limits carry effort and velocity. A ``<mujoco><compiler/></mujoco>`` block makes MuJoCo's
URDF import keep visual geoms and static links, and resolve ``meshes/...`` paths
relative to the URDF (``strippath="false"``). Armature has no
URDF element; it is written only to the MJCF.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import numpy as np

from exporters.asset import ArticulatedAsset
from exporters.inertia import fmt, fmt_vec, writable_inertia
from exporters.meshfiles import MESH_DIR, LinkFiles
from structuregs.geometry import matrix_to_rpy


def _origin(T: np.ndarray) -> str:
    return f'<origin xyz="{fmt_vec(T[:3, 3])}" rpy="{fmt_vec(matrix_to_rpy(T[:3, :3]))}"/>'


def urdf_text(asset: ArticulatedAsset, files: dict[str, LinkFiles], materials: bool = False) -> str:
    """The URDF; ``materials`` adds each untextured visual's color as a ``<material>`` (what
    MuJoCo's URDF import shows; SAPIEN's parser crashes on it without a render device). The
    colors are always in the meshes' MTL files, which PyBullet, SAPIEN and trimesh read."""
    out = ['<?xml version="1.0"?>', f"<robot name={quoteattr(asset.name)}>"]
    out += [
        "  <mujoco>",
        '    <compiler discardvisual="false" fusestatic="false" strippath="false" '
        'balanceinertia="false"/>',
        "  </mujoco>",
    ]
    for name in asset.ordered_links():
        link = asset.link(name)
        lf = files[name]
        if link.mass == 0 and not lf.visuals and not lf.collisions:
            out.append(f"  <link name={quoteattr(name)}/>")  # e.g. a massless world anchor
            continue
        out.append(f"  <link name={quoteattr(name)}>")
        if link.mass > 0:
            Iw = writable_inertia(link.inertia)
            out += [
                "    <inertial>",
                f'      <origin xyz="{fmt_vec(link.com)}" rpy="0 0 0"/>',
                f'      <mass value="{fmt(link.mass)}"/>',
                f'      <inertia ixx="{fmt(Iw[0, 0])}" ixy="{fmt(Iw[0, 1])}" ixz="{fmt(Iw[0, 2])}" '
                f'iyy="{fmt(Iw[1, 1])}" iyz="{fmt(Iw[1, 2])}" izz="{fmt(Iw[2, 2])}"/>',
                "    </inertial>",
            ]
        for vf in lf.visuals:
            # a mesh of several colors: its single-color pieces, each with its MTL
            for file, rgba in vf.color_parts or [(vf.file, vf.rgba)]:
                stem = file[:-4]
                out += [
                    f'    <visual name="{stem}">',
                    '      <origin xyz="0 0 0" rpy="0 0 0"/>',
                    f'      <geometry><mesh filename="{MESH_DIR}/{file}"/></geometry>',
                ]
                if vf.texture is None and materials:
                    out.append(
                        f'      <material name="{stem}"><color rgba="{fmt_vec(rgba, 4)}"/></material>'
                    )
                out.append("    </visual>")
        for cf in lf.collisions:
            out += [
                f'    <collision name="{cf[:-4]}">',
                '      <origin xyz="0 0 0" rpy="0 0 0"/>',
                f'      <geometry><mesh filename="{MESH_DIR}/{cf}"/></geometry>',
                "    </collision>",
            ]
        out.append("  </link>")
    for name in asset.ordered_links():
        j = asset.parent_joint(name)
        if j is None:
            continue
        out += [
            f'  <joint name={quoteattr(j.name)} type="{j.type}">',
            f"    {_origin(j.origin)}",
            f"    <parent link={quoteattr(j.parent)}/>",
            f"    <child link={quoteattr(j.child)}/>",
        ]
        if j.type != "fixed":
            out.append(f'    <axis xyz="{fmt_vec(j.axis)}"/>')
            lim = j.limits
            if j.type in ("revolute", "prismatic"):
                assert lim is not None  # ArticulatedAsset validates: these joints have limits
                out.append(
                    f'    <limit lower="{fmt(lim.lower)}" upper="{fmt(lim.upper)}" '
                    f'effort="{fmt(lim.effort)}" velocity="{fmt(lim.velocity)}"/>'
                )
            elif lim is not None:
                out.append(
                    f'    <limit effort="{fmt(lim.effort)}" velocity="{fmt(lim.velocity)}"/>'
                )
            d = j.dynamics
            out.append(f'    <dynamics damping="{fmt(d.damping)}" friction="{fmt(d.friction)}"/>')
        out.append("  </joint>")
    out.append("</robot>")
    return "\n".join(out) + "\n"
