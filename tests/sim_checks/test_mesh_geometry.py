"""static.mesh_geometry on tiny meshes: a flat collision mesh fails, a flat visual mesh warns,
a tetrahedron passes with its hull volume from qhull."""

from __future__ import annotations

from sim_checks.model_info import read_model
from sim_checks.static_meshes import _mesh_problem, check_mesh_geometry

FLAT = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n"
TET = "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
URDF = """<robot name="meshes">
  <link name="base"><collision><geometry><mesh filename="flat.obj"/></geometry></collision></link>
  <link name="lid">
    <inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="sheet.obj"/></geometry></visual>
    <collision><geometry><mesh filename="tet.obj"/></geometry></collision>
  </link>
  <joint name="hinge" type="revolute"><parent link="base"/><child link="lid"/>
    <axis xyz="0 0 1"/><limit lower="0" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""


def test_flat_collision_fails_flat_visual_warns_solid_passes(tmp_path):
    (tmp_path / "flat.obj").write_text(FLAT)
    (tmp_path / "sheet.obj").write_text(FLAT)
    (tmp_path / "tet.obj").write_text(TET)
    (tmp_path / "m.urdf").write_text(URDF)
    res = {r.subject: r for r in check_mesh_geometry(read_model(tmp_path / "m.urdf"))}
    assert res["flat.obj"].status == "fail" and "is flat" in res["flat.obj"].message
    assert res["sheet.obj"].status == "warn" and "is flat" in res["sheet.obj"].message
    assert "tet.obj" not in res
    import trimesh

    assert _mesh_problem(tmp_path / "tet.obj", trimesh) is None
    (tmp_path / "tiny.obj").write_text(TET.replace("0.1", "1e-5"))  # 1.7e-16 m^3: below the floor
    assert "is flat" in (_mesh_problem(tmp_path / "tiny.obj", trimesh) or "")
