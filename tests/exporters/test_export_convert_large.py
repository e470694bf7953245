"""`convert` of a scan-sized mesh: the collision input is simplified first (CoACD's time grows
steeply with the face count), the visual mesh is kept, and the CLI says what it did."""

from __future__ import annotations

import dataclasses
import math
import time

import pytest
import trimesh
from _export_helpers import TEST_COLLISION

from exporters.convert import ConvertConfig, convert

URDF = """<robot name="ball"><link name="base"><visual><geometry><mesh filename="ball.obj"/></geometry></visual></link>
<link name="lid"><visual><origin xyz="0 0.2 0.05"/><geometry><box size="0.4 0.4 0.05"/></geometry></visual></link>
<joint name="hinge" type="revolute"><parent link="base"/><child link="lid"/><origin xyz="0 0 0.35"/>
<axis xyz="1 0 0"/><limit lower="0" upper="1" effort="1" velocity="1"/></joint></robot>"""


def _ball_urdf(tmp_path, subdivisions: int):
    trimesh.creation.icosphere(subdivisions=subdivisions, radius=0.3).export(tmp_path / "ball.obj")
    (tmp_path / "ball.urdf").write_text(URDF)
    return tmp_path / "ball.urdf"


def _convert(src, out, max_faces):
    cfg = ConvertConfig(
        max_collision_faces=max_faces,
        collision=dataclasses.replace(TEST_COLLISION, use_cache=False),
    )
    t0 = time.perf_counter()
    asset, _, _ = convert(src, out, cfg)
    return asset, time.perf_counter() - t0


def test_large_mesh_is_simplified_for_collisions_only(tmp_path):
    src = _ball_urdf(tmp_path, 6)  # 81,920 faces
    asset, _ = _convert(src, tmp_path / "out", 2000)
    assert asset.metadata["simplified"] == {"base": (81920, 2000)}
    base = next(link for link in asset.links if link.name == "base")
    assert sum(len(v.faces) for v in base.visuals) == 81920
    # hulls inside the ball: the test preset's 32-vertex hulls cut about a quarter of a ball's
    # volume (a vertex cap on a curved surface), the simplification adds none
    ball = 4 / 3 * math.pi * 0.3**3 * 500.0
    assert 0.65 * ball < base.mass <= ball * 1.005


def test_cli_reports_the_simplification(tmp_path):
    from typer.testing import CliRunner

    from structuregs.cli import app

    src = _ball_urdf(tmp_path, 6)
    r = CliRunner().invoke(
        app,
        ["convert", str(src), "--out", str(tmp_path / "out"), "--preset", "quick", "--no-cache"],
    )
    assert r.exit_code == 0, r.output + repr(r.exception)
    assert "base: 81,920 faces simplified to 10,000 for collisions and mass" in r.output


@pytest.mark.slow
def test_million_face_mesh_converts_in_a_minute_or_two(tmp_path):
    src = _ball_urdf(tmp_path, 8)  # 1,310,720 faces
    asset, seconds = _convert(src, tmp_path / "out", ConvertConfig().max_collision_faces)
    assert asset.metadata["simplified"]["base"] == (1310720, 10000)
    assert seconds < 150, seconds
