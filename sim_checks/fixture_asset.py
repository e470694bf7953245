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


def _xyz(v) -> str:
    return " ".join(f"{float(x):g}" for x in v)


def _xml(root, declaration: bool) -> str:
    """The element as indented XML text, after a plain ``<?xml version="1.0"?>`` line (which
    tests rewrite to make lenient-prelude variants) when asked."""
    from lxml import etree

    text = etree.tostring(root, pretty_print=True, encoding="unicode")
    return ('<?xml version="1.0"?>\n' if declaration else "") + text


def _inertial_urdf(E, name: str, com, size):
    ixx, iyy, izz = box_inertia(MASSES[name], size)
    inertia = {"ixx": f"{ixx:.9g}", "ixy": "0", "ixz": "0", "iyy": f"{iyy:.9g}", "iyz": "0"}
    return E.inertial(
        E.origin(xyz=_xyz(com)),
        E.mass(value=f"{MASSES[name]:g}"),
        E.inertia(inertia, izz=f"{izz:.9g}"),
    )


def urdf_text() -> str:
    from lxml.builder import E

    bz = BASE_SIZE[2]
    dx = DOOR_SIZE[0]

    def mesh(filename: str):
        return E.geometry(E.mesh(filename=filename))

    def box(size):
        return E.geometry(E.box(size=_xyz(size)))

    def joint(name, kind, origin, child, axis, limits, effort, velocity, damping):
        return E.joint(
            E.origin(xyz=_xyz(origin)),
            E.parent(link="base"),
            E.child(link=child),
            E.axis(xyz=axis),
            E.limit(
                lower=f"{limits[0]:g}", upper=f"{limits[1]:g}", effort=effort, velocity=velocity
            ),
            E.dynamics(damping=damping, friction="0"),
            name=name,
            type=kind,
        )

    robot = E.robot(
        E.link(
            _inertial_urdf(E, "base", (0, 0, bz / 2), BASE_SIZE),
            E.visual(mesh("meshes/base_visual.stl")),
            E.collision(E.origin(xyz=_xyz((0, 0, bz / 2))), box(BASE_SIZE)),
            name="base",
        ),
        E.link(
            _inertial_urdf(E, "door", (dx / 2, 0, 0), DOOR_SIZE),
            E.visual(mesh("meshes/door.obj")),
            E.collision(mesh("meshes/door.obj")),
            name="door",
        ),
        E.link(
            _inertial_urdf(E, "drawer", (0, 0, 0), DRAWER_SIZE),
            E.visual(box(DRAWER_SIZE)),
            E.collision(box(DRAWER_SIZE)),
            name="drawer",
        ),
        joint("hinge", "revolute", HINGE_ORIGIN, "door", "0 1 0", HINGE_LIMITS, "5", "2", "0.05"),
        joint(
            "slide", "prismatic", SLIDE_ORIGIN, "drawer", "1 0 0", SLIDE_LIMITS, "20", "0.5", "0.5"
        ),
        name="sim_checks_fixture",
    )
    return _xml(robot, declaration=True)


def _inertial_mjcf(E, name: str, com, size):
    ixx, iyy, izz = box_inertia(MASSES[name], size)
    return E.inertial(
        pos=_xyz(com),
        mass=f"{MASSES[name]:g}",
        diaginertia=f"{ixx:.9g} {iyy:.9g} {izz:.9g}",
    )


def mjcf_text() -> str:
    from lxml.builder import E

    bx, by, bz = BASE_SIZE
    dx = DOOR_SIZE[0]
    s = DRAWER_SIZE
    door = E.body(
        E.joint(
            {"name": "hinge", "type": "hinge", "axis": "0 1 0"},
            range=_xyz(HINGE_LIMITS),
            damping="0.05",
        ),
        _inertial_mjcf(E, "door", (dx / 2, 0, 0), DOOR_SIZE),
        E.geom(name="door_hull", type="mesh", mesh="door"),
        name="door",
        pos=_xyz(HINGE_ORIGIN),
    )
    drawer = E.body(
        E.joint(
            {"name": "slide", "type": "slide", "axis": "1 0 0"},
            range=_xyz(SLIDE_LIMITS),
            damping="0.5",
        ),
        _inertial_mjcf(E, "drawer", (0, 0, 0), DRAWER_SIZE),
        E.geom(name="drawer_box", type="box", size=_xyz((s[0] / 2, s[1] / 2, s[2] / 2))),
        name="drawer",
        pos=_xyz(SLIDE_ORIGIN),
    )
    base = E.body(
        _inertial_mjcf(E, "base", (0, 0, bz / 2), BASE_SIZE),
        E.geom(type="mesh", mesh="base_visual", contype="0", conaffinity="0", group="1"),
        E.geom(
            {"name": "base_box", "type": "box"},
            pos=_xyz((0, 0, bz / 2)),
            size=_xyz((bx / 2, by / 2, bz / 2)),
        ),
        door,
        drawer,
        name="base",
    )
    mujoco = E.mujoco(
        E.compiler(angle="radian", meshdir="meshes", autolimits="true"),
        E.asset(
            E.mesh(name="base_visual", file="base_visual.stl"),
            E.mesh(name="door", file="door.obj"),
        ),
        E.worldbody(base),
        model="sim_checks_fixture",
    )
    return _xml(mujoco, declaration=False)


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
    from lxml.builder import E

    mass = 0.05
    ixx, iyy, izz = (
        mass / 12 * (CHAIN_BOX[1] ** 2 + CHAIN_BOX[2] ** 2),
        mass / 12 * (CHAIN_BOX[0] ** 2 + CHAIN_BOX[2] ** 2),
        mass / 12 * (CHAIN_BOX[0] ** 2 + CHAIN_BOX[1] ** 2),
    )
    inertia = {"ixx": f"{ixx:.9g}", "ixy": "0", "ixz": "0", "iyy": f"{iyy:.9g}", "iyz": "0"}
    at_half = {"xyz": _xyz((CHAIN_PITCH / 2, 0, 0))}
    robot = E.robot(name=f"chain_{n_links}")
    for i in range(n_links):
        robot.append(
            E.link(
                E.inertial(
                    E.origin(at_half),
                    E.mass(value=f"{mass:g}"),
                    E.inertia(inertia, izz=f"{izz:.9g}"),
                ),
                E.collision(E.origin(at_half), E.geometry(E.box(size=_xyz(CHAIN_BOX)))),
                name=f"link_{i}",
            )
        )
    for i in range(1, n_links):
        robot.append(
            E.joint(
                E.origin(xyz=_xyz((CHAIN_PITCH, 0, 0))),
                E.parent(link=f"link_{i - 1}"),
                E.child(link=f"link_{i}"),
                E.axis(xyz="0 0 1"),
                E.limit(
                    lower=f"{-CHAIN_LIMIT:g}", upper=f"{CHAIN_LIMIT:g}", effort="5", velocity="2"
                ),
                E.dynamics(damping=f"{damping:g}"),
                name=f"joint_{i}",
                type="revolute",
            )
        )
    return _xml(robot, declaration=True)


__all__ = [
    "box_inertia",
    "chain_urdf_text",
    "edit_xml",
    "find",
    "mjcf_text",
    "urdf_text",
    "write_good_asset",
]
