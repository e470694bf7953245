"""`convert` mass of a closed 1 m^3 cube at 500 kg/m^3, read from .stl, textured .obj and .dae:
500 kg within 0.5 %, with a centered, symmetric collision hull.

Those formats keep one vertex per face corner or per texture seam; the cube must still be taken
as the closed solid it is (no voxel remeshing, which inflated it by 4.7 %)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh
from _export_helpers import TEST_COLLISION
from PIL import Image

from exporters.convert import ConvertConfig, convert

MASS_TOL = 0.005
URDF = """<robot name="cube"><link name="base"><visual><geometry><mesh filename="{mesh}"/></geometry></visual></link>
<link name="lid"><visual><origin xyz="0 0.25 0.05"/><geometry><box size="0.4 0.4 0.05"/></geometry></visual></link>
<joint name="hinge" type="revolute"><parent link="base"/><child link="lid"/><origin xyz="0 0 0.55"/>
<axis xyz="1 0 0"/><limit lower="0" upper="1" effort="1" velocity="1"/></joint></robot>"""


def _textured_cube() -> trimesh.Trimesh:
    """A 1 m cube with a vertex per face corner (24) and UVs, as a textured export has it."""
    cube = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    cube.unmerge_vertices()
    uv = np.tile([[0, 0], [1, 0], [0, 1]], (len(cube.faces), 1)).astype(float)
    tex = Image.fromarray(np.full((4, 4, 3), 180, np.uint8))
    cube.visual = trimesh.visual.TextureVisuals(uv=uv, image=tex)
    return cube


@pytest.mark.parametrize("ext", ["stl", "obj", "dae"])
def test_closed_cube_mass_within_half_a_percent(tmp_path, ext):
    if ext == "dae":
        pytest.importorskip("collada")
    cube = _textured_cube()
    mesh_file = tmp_path / f"cube.{ext}"
    cube.export(mesh_file)
    loaded = trimesh.load(mesh_file, force="scene", process=False)
    assert sum(len(g.vertices) for g in loaded.geometry.values()) > 8  # seams/corners kept
    urdf = tmp_path / "cube.urdf"
    urdf.write_text(URDF.format(mesh=mesh_file.name))
    cfg = ConvertConfig(
        density=500.0, collision=dataclasses.replace(TEST_COLLISION, use_cache=False)
    )
    asset, _, _ = convert(urdf, tmp_path / "out", cfg)
    base = next(link for link in asset.links if link.name == "base")
    assert abs(base.mass - 500.0) / 500.0 < MASS_TOL, (ext, base.mass)
    assert np.allclose(base.com, 0.0, atol=1e-3)
    lo = np.min([h.bounds[0] for h in base.collisions], axis=0)
    hi = np.max([h.bounds[1] for h in base.collisions], axis=0)
    assert np.allclose(lo, -0.5, atol=2.5e-3) and np.allclose(hi, 0.5, atol=2.5e-3), (lo, hi)
    # inertia of a solid cube: m a^2 / 6 about each axis
    assert np.allclose(np.diag(base.inertia), 500.0 / 6.0, rtol=MASS_TOL)
