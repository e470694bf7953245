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

from lxml import etree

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


def _g(*values: float) -> str:
    """Space-separated values in the fixture's short number format."""
    return " ".join(f"{v:g}" for v in values)


def _sub(parent: etree._Element, tag: str, **attrs: str) -> etree._Element:
    """A child element of parent with the attributes in the order given."""
    return etree.SubElement(parent, tag, attrs)


def _xml_text(root: etree._Element, declaration: bool) -> str:
    text = etree.tostring(root, pretty_print=True, xml_declaration=declaration, encoding="UTF-8")
    return text.decode()


def _urdf_inertial(link: etree._Element, mass: float, com, size) -> None:
    ixx, iyy, izz = box_inertia(mass, size)
    inertial = _sub(link, "inertial")
    _sub(inertial, "origin", xyz=_g(*com))
    _sub(inertial, "mass", value=f"{mass:g}")
    _sub(
        inertial,
        "inertia",
        ixx=f"{ixx:.9g}",
        ixy="0",
        ixz="0",
        iyy=f"{iyy:.9g}",
        iyz="0",
        izz=f"{izz:.9g}",
    )


def _urdf_shape(link: etree._Element, tag: str, origin=None, mesh: str = "", box=None) -> None:
    """A <visual> or <collision> (tag) of a mesh file or a box of full extents `box`."""
    el = _sub(link, tag)
    if origin is not None:
        _sub(el, "origin", xyz=_g(*origin))
    geometry = _sub(el, "geometry")
    if mesh:
        _sub(geometry, "mesh", filename=mesh)
    else:
        _sub(geometry, "box", size=_g(*box))


def _urdf_joint(
    robot: etree._Element, name: str, kind: str, origin, links: tuple[str, str], axis, limit
) -> etree._Element:
    """A joint of links (parent, child); limit is (lower, upper, effort, velocity)."""
    joint = _sub(robot, "joint", name=name, type=kind)
    _sub(joint, "origin", xyz=_g(*origin))
    _sub(joint, "parent", link=links[0])
    _sub(joint, "child", link=links[1])
    _sub(joint, "axis", xyz=_g(*axis))
    lower, upper, effort, velocity = (_g(v) for v in limit)
    _sub(joint, "limit", lower=lower, upper=upper, effort=effort, velocity=velocity)
    return joint


def urdf_text() -> str:
    bz = BASE_SIZE[2]
    robot = etree.Element("robot", name="sim_checks_fixture")
    base = _sub(robot, "link", name="base")
    _urdf_inertial(base, MASSES["base"], (0, 0, bz / 2), BASE_SIZE)
    _urdf_shape(base, "visual", mesh="meshes/base_visual.stl")
    _urdf_shape(base, "collision", origin=(0, 0, bz / 2), box=BASE_SIZE)
    door = _sub(robot, "link", name="door")
    _urdf_inertial(door, MASSES["door"], (DOOR_SIZE[0] / 2, 0, 0), DOOR_SIZE)
    _urdf_shape(door, "visual", mesh="meshes/door.obj")
    _urdf_shape(door, "collision", mesh="meshes/door.obj")
    drawer = _sub(robot, "link", name="drawer")
    _urdf_inertial(drawer, MASSES["drawer"], (0, 0, 0), DRAWER_SIZE)
    _urdf_shape(drawer, "visual", box=DRAWER_SIZE)
    _urdf_shape(drawer, "collision", box=DRAWER_SIZE)
    hinge_limit = (*HINGE_LIMITS, 5, 2)
    hinge = _urdf_joint(
        robot, "hinge", "revolute", HINGE_ORIGIN, ("base", "door"), (0, 1, 0), hinge_limit
    )
    _sub(hinge, "dynamics", damping="0.05", friction="0")
    slide_limit = (*SLIDE_LIMITS, 20, 0.5)
    slide = _urdf_joint(
        robot, "slide", "prismatic", SLIDE_ORIGIN, ("base", "drawer"), (1, 0, 0), slide_limit
    )
    _sub(slide, "dynamics", damping="0.5", friction="0")
    return _xml_text(robot, declaration=True)


def _mjcf_inertial(body: etree._Element, name: str, com, size) -> None:
    ixx, iyy, izz = box_inertia(MASSES[name], size)
    diag = f"{ixx:.9g} {iyy:.9g} {izz:.9g}"
    _sub(body, "inertial", pos=_g(*com), mass=f"{MASSES[name]:g}", diaginertia=diag)


def _mjcf_moving_body(
    parent: etree._Element, name: str, origin, joint: tuple[str, str, str], axis, limits
) -> etree._Element:
    """A body at origin on one limited joint; joint is (name, type, damping)."""
    body = _sub(parent, "body", name=name, pos=_g(*origin))
    joint_name, kind, damping = joint
    _sub(
        body,
        "joint",
        name=joint_name,
        type=kind,
        axis=_g(*axis),
        range=_g(*limits),
        damping=damping,
    )
    return body


def mjcf_text() -> str:
    bx, by, bz = BASE_SIZE
    mujoco = etree.Element("mujoco", model="sim_checks_fixture")
    _sub(mujoco, "compiler", angle="radian", meshdir="meshes", autolimits="true")
    asset = _sub(mujoco, "asset")
    _sub(asset, "mesh", name="base_visual", file="base_visual.stl")
    _sub(asset, "mesh", name="door", file="door.obj")
    base = _sub(_sub(mujoco, "worldbody"), "body", name="base")
    _mjcf_inertial(base, "base", (0, 0, bz / 2), BASE_SIZE)
    _sub(base, "geom", type="mesh", mesh="base_visual", contype="0", conaffinity="0", group="1")
    half_base = _g(bx / 2, by / 2, bz / 2)
    _sub(base, "geom", name="base_box", type="box", pos=_g(0, 0, bz / 2), size=half_base)
    hinge = ("hinge", "hinge", "0.05")
    door = _mjcf_moving_body(base, "door", HINGE_ORIGIN, hinge, (0, 1, 0), HINGE_LIMITS)
    _mjcf_inertial(door, "door", (DOOR_SIZE[0] / 2, 0, 0), DOOR_SIZE)
    _sub(door, "geom", name="door_hull", type="mesh", mesh="door")
    slide = ("slide", "slide", "0.5")
    drawer = _mjcf_moving_body(base, "drawer", SLIDE_ORIGIN, slide, (1, 0, 0), SLIDE_LIMITS)
    _mjcf_inertial(drawer, "drawer", (0, 0, 0), DRAWER_SIZE)
    _sub(drawer, "geom", name="drawer_box", type="box", size=_g(*(v / 2 for v in DRAWER_SIZE)))
    return _xml_text(mujoco, declaration=False)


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
    half = CHAIN_PITCH / 2
    robot = etree.Element("robot", name=f"chain_{n_links}")
    for i in range(n_links):
        link = _sub(robot, "link", name=f"link_{i}")
        _urdf_inertial(link, mass, (half, 0, 0), CHAIN_BOX)
        _urdf_shape(link, "collision", origin=(half, 0, 0), box=CHAIN_BOX)
    limit = (-CHAIN_LIMIT, CHAIN_LIMIT, 5, 2)
    for i in range(1, n_links):
        links = (f"link_{i - 1}", f"link_{i}")
        joint = _urdf_joint(
            robot, f"joint_{i}", "revolute", (CHAIN_PITCH, 0, 0), links, (0, 0, 1), limit
        )
        _sub(joint, "dynamics", damping=f"{damping:g}")
    return _xml_text(robot, declaration=True)


__all__ = [
    "box_inertia",
    "chain_urdf_text",
    "edit_xml",
    "find",
    "mjcf_text",
    "urdf_text",
    "write_good_asset",
]
