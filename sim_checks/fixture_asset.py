"""A small, known-good 2-joint asset (URDF + MJCF + meshes + expected_limits.json).

Used by the tests (broken variants are derived from it), by the benchmark, and by anyone who
wants to see what a passing asset looks like::

    python -c "from sim_checks.fixture_asset import write_good_asset; write_good_asset('demo')"
    structuregs check demo

Geometry (meters, z up): a 0.4 x 0.4 x 0.1 base slab on the ground; a flap ("door", OBJ mesh)
hinged about y above the base's +x half, resting on its upper limit 0 (gravity closes it) and
lifting to -1.2 rad; a small block ("drawer") sliding along x above the -x half over
[-0.1, 0.1]. Every pair keeps >= 10 mm clearance at rest and at every limit.
"""

from __future__ import annotations

from pathlib import Path

BASE_SIZE = (0.4, 0.4, 0.1)
DOOR_SIZE = (0.2, 0.04, 0.08)
DRAWER_SIZE = (0.06, 0.06, 0.06)
HINGE_ORIGIN = (0.1, 0.0, 0.15)
SLIDE_ORIGIN = (-0.1, 0.0, 0.15)
HINGE_LIMITS = (-1.2, 0.0)
SLIDE_LIMITS = (-0.1, 0.1)
MASSES = {"base": 2.0, "door": 0.5, "drawer": 0.3}


def box_inertia(mass: float, size) -> tuple[float, float, float]:
    x, y, z = size
    return (mass / 12 * (y * y + z * z), mass / 12 * (x * x + z * z), mass / 12 * (x * x + y * y))


def _inertial_urdf(name: str, com, size) -> str:
    ixx, iyy, izz = box_inertia(MASSES[name], size)
    return (
        f'    <inertial><origin xyz="{com[0]:g} {com[1]:g} {com[2]:g}"/><mass value="{MASSES[name]:g}"/>'
        f'<inertia ixx="{ixx:.9g}" ixy="0" ixz="0" iyy="{iyy:.9g}" iyz="0" izz="{izz:.9g}"/></inertial>\n'
    )


def urdf_text() -> str:
    bx, by, bz = BASE_SIZE
    dx = DOOR_SIZE[0]
    s = DRAWER_SIZE
    return f"""<?xml version="1.0"?>
<robot name="sim_checks_fixture">
  <link name="base">
{_inertial_urdf("base", (0, 0, bz / 2), BASE_SIZE)}    <visual><geometry><mesh filename="meshes/base_visual.stl"/></geometry></visual>
    <collision><origin xyz="0 0 {bz / 2:g}"/><geometry><box size="{bx:g} {by:g} {bz:g}"/></geometry></collision>
  </link>
  <link name="door">
{_inertial_urdf("door", (dx / 2, 0, 0), DOOR_SIZE)}    <visual><geometry><mesh filename="meshes/door.obj"/></geometry></visual>
    <collision><geometry><mesh filename="meshes/door.obj"/></geometry></collision>
  </link>
  <link name="drawer">
{_inertial_urdf("drawer", (0, 0, 0), DRAWER_SIZE)}    <visual><geometry><box size="{s[0]:g} {s[1]:g} {s[2]:g}"/></geometry></visual>
    <collision><geometry><box size="{s[0]:g} {s[1]:g} {s[2]:g}"/></geometry></collision>
  </link>
  <joint name="hinge" type="revolute">
    <origin xyz="{HINGE_ORIGIN[0]:g} {HINGE_ORIGIN[1]:g} {HINGE_ORIGIN[2]:g}"/>
    <parent link="base"/><child link="door"/><axis xyz="0 1 0"/>
    <limit lower="{HINGE_LIMITS[0]:g}" upper="{HINGE_LIMITS[1]:g}" effort="5" velocity="2"/>
    <dynamics damping="0.05" friction="0"/>
  </joint>
  <joint name="slide" type="prismatic">
    <origin xyz="{SLIDE_ORIGIN[0]:g} {SLIDE_ORIGIN[1]:g} {SLIDE_ORIGIN[2]:g}"/>
    <parent link="base"/><child link="drawer"/><axis xyz="1 0 0"/>
    <limit lower="{SLIDE_LIMITS[0]:g}" upper="{SLIDE_LIMITS[1]:g}" effort="20" velocity="0.5"/>
    <dynamics damping="0.5" friction="0"/>
  </joint>
</robot>
"""


def _inertial_mjcf(name: str, com, size) -> str:
    ixx, iyy, izz = box_inertia(MASSES[name], size)
    return f'<inertial pos="{com[0]:g} {com[1]:g} {com[2]:g}" mass="{MASSES[name]:g}" diaginertia="{ixx:.9g} {iyy:.9g} {izz:.9g}"/>'


def mjcf_text() -> str:
    bx, by, bz = BASE_SIZE
    dx = DOOR_SIZE[0]
    s = DRAWER_SIZE
    return f"""<mujoco model="sim_checks_fixture">
  <compiler angle="radian" meshdir="meshes" autolimits="true"/>
  <asset>
    <mesh name="base_visual" file="base_visual.stl"/>
    <mesh name="door" file="door.obj"/>
  </asset>
  <worldbody>
    <body name="base">
      {_inertial_mjcf("base", (0, 0, bz / 2), BASE_SIZE)}
      <geom type="mesh" mesh="base_visual" contype="0" conaffinity="0" group="1"/>
      <geom name="base_box" type="box" pos="0 0 {bz / 2:g}" size="{bx / 2:g} {by / 2:g} {bz / 2:g}"/>
      <body name="door" pos="{HINGE_ORIGIN[0]:g} {HINGE_ORIGIN[1]:g} {HINGE_ORIGIN[2]:g}">
        <joint name="hinge" type="hinge" axis="0 1 0" range="{HINGE_LIMITS[0]:g} {HINGE_LIMITS[1]:g}" damping="0.05"/>
        {_inertial_mjcf("door", (dx / 2, 0, 0), DOOR_SIZE)}
        <geom name="door_hull" type="mesh" mesh="door"/>
      </body>
      <body name="drawer" pos="{SLIDE_ORIGIN[0]:g} {SLIDE_ORIGIN[1]:g} {SLIDE_ORIGIN[2]:g}">
        <joint name="slide" type="slide" axis="1 0 0" range="{SLIDE_LIMITS[0]:g} {SLIDE_LIMITS[1]:g}" damping="0.5"/>
        {_inertial_mjcf("drawer", (0, 0, 0), DRAWER_SIZE)}
        <geom name="drawer_box" type="box" size="{s[0] / 2:g} {s[1] / 2:g} {s[2] / 2:g}"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def write_meshes(meshes_dir: Path) -> None:
    import trimesh

    meshes_dir.mkdir(parents=True, exist_ok=True)
    door = trimesh.creation.box(DOOR_SIZE)
    door.apply_translation([DOOR_SIZE[0] / 2, 0, 0])  # hinge line at the door's edge
    door.export(meshes_dir / "door.obj")
    base = trimesh.creation.box(BASE_SIZE)
    base.apply_translation([0, 0, BASE_SIZE[2] / 2])
    base.export(meshes_dir / "base_visual.stl")


def write_good_asset(
    out_dir: Path | str, urdf: bool = True, mjcf: bool = True, spec: bool = True
) -> Path:
    """Write model.urdf, model.xml, meshes/ and expected_limits.json into out_dir; returns it."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_meshes(out / "meshes")
    if urdf:
        (out / "model.urdf").write_text(urdf_text())
    if mjcf:
        (out / "model.xml").write_text(mjcf_text())
    if spec:
        from sim_checks.expect import write_spec

        write_spec(
            {
                "version": 1,
                "joints": {
                    "hinge": {
                        "type": "revolute",
                        "lower": HINGE_LIMITS[0],
                        "upper": HINGE_LIMITS[1],
                        "axis": [0.0, 1.0, 0.0],
                    },
                    "slide": {
                        "type": "prismatic",
                        "lower": SLIDE_LIMITS[0],
                        "upper": SLIDE_LIMITS[1],
                        "axis": [1.0, 0.0, 0.0],
                    },
                },
                "tolerance": {"limit": 1e-4, "axis_deg": 0.1},
            },
            out / "expected_limits.json",
        )
    return out


def edit_xml(path: Path | str, fn) -> Path:
    """Apply ``fn(root_element)`` to an XML file in place (for deriving variants in tests)."""
    from lxml import etree

    tree = etree.parse(str(path))
    fn(tree.getroot())
    tree.write(str(path))
    return Path(path)


def find(root, xpath: str):
    """First element matching xpath; AssertionError when the fixture no longer has it."""
    els = root.xpath(xpath)
    assert els, f"fixture changed: {xpath} matches nothing"
    return els[0]


CHAIN_PITCH = 0.05  # m between successive joints of the generated chain
CHAIN_BOX = (0.04, 0.02, 0.02)  # m; 10 mm of clearance between neighbours
CHAIN_LIMIT = 0.5  # rad either way
# N m s / rad. PyBullet applies damping explicitly: at its 1/240 s step the chain's fastest
# damped motion (largest eigenvalue of dt M^-1 B) has rate 1.0 with this value, 2.0 (the
# stability limit) with 1e-3, and diverges with 2e-3
CHAIN_DAMPING = 5e-4


def chain_urdf_text(n_links: int, damping: float = CHAIN_DAMPING) -> str:
    """A serial chain of `n_links` boxes along x (link_0 fixed), hinged about z so gravity
    does not load the joints: the scaling case of the checker (every rule is O(joints) or
    worse). Every joint is limited to +-CHAIN_LIMIT and clear of contact at every limit."""
    mass = 0.05
    ixx, iyy, izz = (
        mass / 12 * (CHAIN_BOX[1] ** 2 + CHAIN_BOX[2] ** 2),
        mass / 12 * (CHAIN_BOX[0] ** 2 + CHAIN_BOX[2] ** 2),
        mass / 12 * (CHAIN_BOX[0] ** 2 + CHAIN_BOX[1] ** 2),
    )
    bx, by, bz = CHAIN_BOX
    half = CHAIN_PITCH / 2
    lines = ['<?xml version="1.0"?>', f'<robot name="chain_{n_links}">']
    for i in range(n_links):
        lines.append(
            f'  <link name="link_{i}"><inertial><origin xyz="{half:g} 0 0"/><mass value="{mass:g}"/>'
            f'<inertia ixx="{ixx:.9g}" ixy="0" ixz="0" iyy="{iyy:.9g}" iyz="0" izz="{izz:.9g}"/>'
            f'</inertial><collision><origin xyz="{half:g} 0 0"/><geometry><box size="{bx:g} {by:g} '
            f'{bz:g}"/></geometry></collision></link>'
        )
    for i in range(1, n_links):
        lines.append(
            f'  <joint name="joint_{i}" type="revolute"><origin xyz="{CHAIN_PITCH:g} 0 0"/>'
            f'<parent link="link_{i - 1}"/><child link="link_{i}"/><axis xyz="0 0 1"/>'
            f'<limit lower="{-CHAIN_LIMIT:g}" upper="{CHAIN_LIMIT:g}" effort="5" velocity="2"/>'
            f'<dynamics damping="{damping:g}"/></joint>'
        )
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


__all__ = [
    "box_inertia",
    "chain_urdf_text",
    "edit_xml",
    "find",
    "mjcf_text",
    "urdf_text",
    "write_good_asset",
]
