"""Broken variants derived from the good fixture: each must fail, naming the subject and rule."""

from __future__ import annotations

import shutil

import pytest
from lxml import etree

from sim_checks import CheckConfig, run_checks
from sim_checks.fixture_asset import HINGE_LIMITS, edit_xml, find

URDF_ONLY = ("model.urdf",)


def _limit(joint: str, **kv):
    def fn(root):
        lim = find(root, f"joint[@name='{joint}']/limit")
        for k, v in kv.items():
            lim.set(k, v)

    return fn


def _remove(xpath: str):
    def fn(root):
        el = find(root, xpath)
        el.getparent().remove(el)

    return fn


def _set(xpath: str, attr: str, value: str):
    def fn(root):
        find(root, xpath).set(attr, value)

    return fn


def _mesh_filename(value_fn):
    def fn(root):
        for m in root.xpath("link[@name='door']//mesh"):
            m.set("filename", value_fn(m.get("filename")))

    return fn


def _duplicate_joint_names(root):
    find(root, "joint[@name='slide']").set("name", "hinge")


def _two_roots(root):
    link = etree.SubElement(root, "link", name="orphan")
    inert = etree.SubElement(link, "inertial")
    etree.SubElement(inert, "mass", value="0.1")
    etree.SubElement(
        inert, "inertia", ixx="1e-4", iyy="1e-4", izz="1e-4", ixy="0", ixz="0", iyz="0"
    )


def _drawer_into_base(root):
    # the drawer's hull dips 40 mm into the base slab at rest
    coll = find(root, "link[@name='drawer']/collision")
    etree.SubElement(coll, "origin", xyz="0 0 -0.06")
    coll.insert(0, coll[-1])


def _post(xyz: str):
    def fn(root):
        base = find(root, "link[@name='base']")
        coll = etree.SubElement(base, "collision", name="post")
        etree.SubElement(coll, "origin", xyz=xyz)
        geo = etree.SubElement(coll, "geometry")
        etree.SubElement(geo, "box", size="0.03 0.08 0.03")

    return fn


# a post on the base in the flap's path: lifting toward -1.2 rad the flap hits it near -0.3
_stopper = _post("0.224 0 0.245")
# a post where the flap is at its lower limit -1.2 rad (0.15 m out along the flap)
_post_at_limit = _post("0.154 0 0.29")


# (id, mutation of model.urdf, extra file action, [(rule, subject, words in the message)])
CASES = [
    (
        "missing_limit",
        _remove("joint[@name='hinge']/limit"),
        None,
        [("static.joint_limits", "hinge", "no <limit>")],
    ),
    (
        "lower_gt_upper",
        _limit("hinge", lower="0.5", upper="-1.2"),
        None,
        [
            ("static.joint_limits", "hinge", "lower 0.5 > upper -1.2"),
            ("mujoco.model_matches", "hinge", "UNLIMITED"),
        ],
    ),
    (
        "equal_limits",
        _limit("slide", lower="0.05", upper="0.05"),
        None,
        [
            ("static.joint_limits", "slide", "lower == upper"),
            ("mujoco.model_matches", "slide", "UNLIMITED"),
        ],
    ),
    (
        "nan_axis",
        _set("joint[@name='hinge']/axis", "xyz", "nan 1 0"),
        None,
        [
            ("static.finite_numbers", "hinge", "not finite"),
            ("static.joint_axes", "hinge", "not finite"),
        ],
    ),
    (
        "zero_axis",
        _set("joint[@name='hinge']/axis", "xyz", "0 0 0"),
        None,
        [("static.joint_axes", "hinge", "axis is zero")],
    ),
    (
        "zero_mass",
        _set("link[@name='door']/inertial/mass", "value", "0"),
        None,
        [("static.inertial", "door", "mass 0.0 must be > 0")],
    ),
    (
        "inertia_triangle",
        lambda r: [
            find(r, "link[@name='door']/inertial/inertia").set(k, v)
            for k, v in (("ixx", "1e-4"), ("iyy", "1e-4"), ("izz", "1e-2"))
        ],
        None,
        [("static.inertial", "door", "triangle inequality")],
    ),
    (
        "missing_mesh",
        None,
        "delete_door_mesh",
        [
            ("static.mesh_paths", "meshes/door.obj", "not found"),
            ("yourdfpy.mesh_refs", "meshes/door.obj", "does not resolve"),
        ],
    ),
    (
        "absolute_mesh_path",
        _mesh_filename(lambda f: "/abs/" + f),
        None,
        [("static.mesh_paths", "/abs/meshes/door.obj", "absolute")],
    ),
    (
        "package_mesh_path",
        _mesh_filename(lambda f: "package://fixture/" + f),
        None,
        [("static.mesh_paths", "package://fixture/meshes/door.obj", "URI")],
    ),
    (
        "duplicate_joint_names",
        _duplicate_joint_names,
        None,
        [
            ("static.unique_names", "hinge", "used 2 times"),
            ("pybullet.load", "model.urdf", "crashed"),
        ],
    ),
    (
        "two_roots",
        _two_roots,
        None,
        [
            ("static.tree", "base,orphan", "2 root links"),
            ("pybullet.load", "model.urdf", "crashed"),
        ],
    ),
    (
        "child_overlaps_parent_at_rest",
        _drawer_into_base,
        None,
        [("mujoco.rest_penetration", "", "of body 'drawer'")],
    ),
    (
        "limit_blocked_by_collision",
        _stopper,
        None,
        # (PyBullet runs without parent/child collisions, as its users do: MuJoCo's rule catches it)
        [("mujoco.reachability", "hinge", "stopped at")],
    ),
    (
        "hull_overlaps_at_limit",
        _post_at_limit,
        None,
        [
            (
                "mujoco.limit_penetration",
                "hinge",
                "at lower limit -1.2: geom 'post' of body 'base'",
            ),
        ],
    ),
]


# A URDF cannot exclude contacts and MuJoCo collides a world-welded base with its children
# (PyBullet does not): overlaps with the base are house rules, failed under --strict, which is
# how our own exports are checked
BASE_CONTACT_CASES = {
    "child_overlaps_parent_at_rest",
    "limit_blocked_by_collision",
    "hull_overlaps_at_limit",
}


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_broken_urdf_variant_fails_naming_subject_and_rule(good_asset, case):
    case_id, mutate, action, expected = case
    (good_asset / "model.xml").unlink()
    if mutate:
        edit_xml(good_asset / "model.urdf", mutate)
    if action == "delete_door_mesh":
        (good_asset / "meshes" / "door.obj").unlink()
    strict = case_id in BASE_CONTACT_CASES
    report = run_checks(good_asset, CheckConfig(duration=1.0, strict=strict))
    if strict:  # by default the same finding is a warning
        loose = run_checks(good_asset, CheckConfig(duration=0.5, skip=("pybullet", "yourdfpy")))
        warned = {(r.name, r.subject) for r in loose.results if r.status == "warn"}
        assert {(rule, subject) for rule, subject, _ in expected} <= warned, warned
    assert report.exit_code == 1, report.to_dict()
    for rule, subject, words in expected:
        hits = [r for r in report.failures() if r.name == rule and r.subject == subject]
        assert hits, (
            f"no failure {rule}[{subject}]; failures: {[(r.name, r.subject, r.message) for r in report.failures()]}"
        )
        assert any(words in r.message for r in hits), [r.message for r in hits]


def test_pybullet_crash_does_not_take_the_checker_down(good_asset):
    (good_asset / "model.xml").unlink()
    edit_xml(good_asset / "model.urdf", _duplicate_joint_names)
    report = run_checks(good_asset, CheckConfig(duration=0.5))
    load = report.by_name("pybullet.load")
    assert len(load) == 1 and load[0].status == "fail"
    assert "SIGSEGV" in load[0].message and "duplicate joint names" in load[0].message
    # later PyBullet rules are reported as not run, and every other group still ran
    assert {r.status for r in report.by_name("pybullet.joint_info")} == {"skip"}
    assert report.by_name("mujoco.stability") and report.by_name("expect.limits")
    assert report.by_name("yourdfpy.fk_agreement")  # ran (duplicate names make it disagree)


def test_limit_differs_from_expect_spec(good_asset):
    spec = {
        "version": 1,
        "joints": {
            "hinge": {
                "type": "revolute",
                "lower": HINGE_LIMITS[0] + 0.2,
                "upper": HINGE_LIMITS[1],
                "axis": [0, 1, 0],
            },
            "slide": {"type": "prismatic", "lower": -0.1, "upper": 0.1, "axis": [0, 0, 1]},
        },
    }
    report = run_checks(
        good_asset, CheckConfig(expect=spec, skip=("pybullet", "mujoco", "yourdfpy"))
    )
    assert report.exit_code == 1
    for model in ("model.urdf", "model.xml"):
        fails = [r for r in report.by_name("expect.limits", model) if r.status == "fail"]
        by = {(r.subject, r.message.split(":")[1].split()[0]) for r in fails}
        assert ("hinge", "lower") in by, fails
        assert ("slide", "axis") in by, fails
        msg = next(r.message for r in fails if r.subject == "hinge")
        assert "-1.2" in msg and "-1" in msg and "tolerance 0.0001" in msg


@pytest.mark.parametrize("case", ["overlap", "blocked", "missing_mesh", "inverted"])
def test_broken_mjcf_variant_fails(good_asset, case):
    (good_asset / "model.urdf").unlink()
    xml = good_asset / "model.xml"
    if case == "overlap":
        edit_xml(xml, _set(".//geom[@name='drawer_box']", "pos", "0 0 -0.06"))
        rule, subject = "mujoco.rest_penetration", ""
    elif case == "blocked":

        def add(root):
            etree.SubElement(
                find(root, ".//body[@name='base']"),
                "geom",
                name="stopper",
                type="box",
                pos="0.224 0 0.245",
                size="0.015 0.04 0.015",
            )

        edit_xml(xml, add)
        rule, subject = "mujoco.reachability", "hinge"
    elif case == "missing_mesh":
        (good_asset / "meshes" / "door.obj").unlink()
        rule, subject = "static.mesh_paths", "door.obj"
    else:
        edit_xml(xml, _set(".//joint[@name='slide']", "range", "0.1 -0.1"))
        rule, subject = "static.joint_limits", "slide"
    # the drawer and the door hang on the world-welded base: MuJoCo collides them only because
    # the base is welded to the world (PyBullet would read it as a floating base), a house rule
    strict = case in ("overlap", "blocked")
    report = run_checks(good_asset, CheckConfig(duration=1.0, strict=strict))
    assert report.exit_code == 1
    hits = [r for r in report.failures() if r.name == rule and r.subject == subject]
    assert hits, [(r.name, r.subject, r.message) for r in report.failures()]
    if strict:
        loose = run_checks(good_asset, CheckConfig(duration=0.5))
        warned = [r for r in loose.results if r.name == rule and r.subject == subject]
        assert warned and {r.status for r in warned} == {"warn"}, warned
        assert '<exclude body1="base"' in warned[0].message, warned[0].message
    if case == "missing_mesh":
        assert report.by_name("mujoco.compile")[0].status == "fail"


def test_unparseable_xml_is_a_load_error(good_asset):
    (good_asset / "model.urdf").write_text("<robot name='x'><link name='a'></robot>")
    report = run_checks(good_asset / "model.urdf")
    assert report.exit_code == 2
    assert "not well-formed" in report.load_error and "model.urdf" in report.load_error


def test_missing_asset_is_a_load_error(tmp_path):
    report = run_checks(tmp_path / "nope")
    assert report.exit_code == 2 and "not found" in report.load_error
    shutil.rmtree(tmp_path, ignore_errors=True)


def test_mujoco_compile_warning_fails_compile(good_asset):
    """MuJoCo's URDF reader prints (not raises) a warning for duplicate geom names: captured."""
    (good_asset / "model.xml").unlink()

    def two_named_visuals(root):
        for v in root.xpath("link[@name='door']/visual | link[@name='door']/collision"):
            v.set("name", "door_geom")

    edit_xml(good_asset / "model.urdf", two_named_visuals)
    report = run_checks(good_asset, CheckConfig(duration=0.5, skip=("pybullet",)))
    comp = report.by_name("mujoco.compile")[0]
    assert comp.status == "fail" and "duplicate name 'door_geom'" in comp.message
    assert comp.details["warnings"]


def test_diverging_mjcf_fails_stability(good_asset):
    """A stiff spring with a large time step diverges; NaN autoreset would hide it without
    data.warning."""
    (good_asset / "model.urdf").unlink()

    def stiff(root):
        opt = etree.SubElement(root, "option", timestep="0.02")
        root.insert(1, opt)
        find(root, ".//joint[@name='slide']").set("stiffness", "1e6")

    edit_xml(good_asset / "model.xml", stiff)
    report = run_checks(good_asset, CheckConfig(duration=1.0))
    stab = [r for r in report.by_name("mujoco.stability") if r.status == "fail"]
    assert stab, [(r.name, r.message) for r in report.results if r.group == "mujoco"]
    msgs = " | ".join(r.message for r in stab)
    assert "warnings" in msgs or "speed" in msgs or "non-finite" in msgs
    assert any(
        "mjWARN_BADQACC" in str(r.details.get("warnings")) or r.details.get("max_speed", 0) > 100
        for r in stab
    )


def test_self_exciting_actuator_fails_the_energy_rule(good_asset):
    """Negative damping (an actuator force +1.2 x velocity against 0.5 joint damping) on a
    sprung slide: no warning, no runaway speed, but energy grows after the forcing stops."""
    (good_asset / "model.urdf").unlink()

    def pump(root):
        find(root, ".//joint[@name='slide']").set("stiffness", "20")
        act = etree.SubElement(root, "actuator")
        etree.SubElement(
            act,
            "general",
            name="pump",
            joint="slide",
            gaintype="fixed",
            gainprm="1",
            biastype="affine",
            biasprm="0 0 1.2",
        )

    edit_xml(good_asset / "model.xml", pump)
    report = run_checks(good_asset, CheckConfig(duration=1.0, skip=("pybullet",)))
    stab = [r for r in report.by_name("mujoco.stability") if r.status == "fail"]
    assert [r.message for r in stab if "energy grew" in r.message], [r.message for r in stab]
    det = stab[0].details
    assert not det["warnings"] and det["max_speed"] < 50
    growth = det["energy_end"] - det["energy_passive_start"]
    assert growth > 0.02 * det["energy_scale"] + det["energy_settle_allowance"]


def test_fk_disagreement_is_reported_with_the_link():
    import numpy as np

    from sim_checks.urdf_checks import compare_frames

    eye = {"base": np.eye(4), "door": np.eye(4)}
    moved = {"base": np.eye(4), "door": np.eye(4)}
    moved["door"][0, 3] = 2e-6
    samples = [{"hinge": 0.3}]
    ok = compare_frames({"mujoco": [eye], "yourdfpy": [eye], "pybullet": None}, samples, 1e-6)
    assert ok[0].status == "pass"
    bad = compare_frames({"mujoco": [eye], "yourdfpy": [moved], "pybullet": [eye]}, samples, 1e-6)
    assert bad[0].status == "fail" and bad[0].subject == "door" and "2e-06" in bad[0].message
    only_one = compare_frames({"mujoco": [eye], "yourdfpy": None, "pybullet": None}, samples, 1e-6)
    assert only_one[0].status == "skip"


def test_pybullet_warning_parser_pairs_the_link_name():
    from sim_checks.pybullet_judge import _warnings

    text = (
        "b3Warning[examples/Importers/ImportURDFDemo/BulletUrdfImporter.cpp,126]:\nNo inertial data for link, "
        "using mass=1, localinertiadiagonal = 1,1,1, identity local inertial frame"
        "b3Warning[examples/Importers/ImportURDFDemo/BulletUrdfImporter.cpp,126]:\nbase"
        "b3Warning[examples/Importers/ImportURDFDemo/BulletUrdfImporter.cpp,126]:\nNo inertial data for link, "
        "using mass=1, localinertiadiagonal = 1,1,1, identity local inertial frame"
        "b3Warning[examples/Importers/ImportURDFDemo/BulletUrdfImporter.cpp,126]:\nlink_1"
        "b3Warning[x.cpp,5]:\nsomething else\n"
    )
    real, benign = _warnings(text, static_links={"base"})
    assert len(benign) == 1 and "(base)" in benign[0]
    assert len(real) == 2 and "(link_1)" in real[0] and "something else" in real[1]


def test_expected_limits_json_beside_the_model_is_used(good_asset):
    import json

    spec = json.loads((good_asset / "expected_limits.json").read_text())
    spec["joints"]["slide"]["upper"] = 0.25
    (good_asset / "expected_limits.json").write_text(json.dumps(spec))
    report = run_checks(good_asset, CheckConfig(skip=("mujoco", "pybullet", "yourdfpy", "static")))
    fails = report.failures()
    assert report.exit_code == 1 and {(r.model, r.subject) for r in fails} == {
        ("model.urdf", "slide"),
        ("model.xml", "slide"),
    }
    assert all("upper limit 0.1 differs from the spec's 0.25" in r.message for r in fails)


def test_mesh_basename_clash_and_unsupported_format(good_asset):
    import trimesh

    (good_asset / "model.xml").unlink()
    (good_asset / "meshes" / "other").mkdir()
    trimesh.creation.box([0.06, 0.06, 0.06]).export(good_asset / "meshes" / "other" / "door.obj")
    trimesh.creation.box([0.06, 0.06, 0.06]).export(good_asset / "meshes" / "drawer.ply")

    def meshes(root):
        find(root, "link[@name='drawer']/visual/geometry/box").getparent().append(
            etree.fromstring('<mesh filename="meshes/other/door.obj"/>')
        )
        find(root, "link[@name='drawer']/visual/geometry").remove(
            find(root, "link[@name='drawer']/visual/geometry/box")
        )
        geo = find(root, "link[@name='drawer']/collision/geometry")
        geo.remove(geo[0])
        geo.append(etree.fromstring('<mesh filename="meshes/drawer.ply"/>'))

    edit_xml(good_asset / "model.urdf", meshes)
    report = run_checks(good_asset, CheckConfig(skip=("pybullet", "mujoco", "yourdfpy")))
    msgs = {r.subject: r.message for r in report.failures() if r.name == "static.mesh_paths"}
    assert "only .obj/.stl" in msgs["meshes/drawer.ply"]
    # a visual sharing a basename with a collision mesh: only MuJoCo loading URDF visuals (off
    # by default there) would mix them up, so a warning
    warned = {
        r.subject: r.message
        for r in report.results
        if r.name == "static.mesh_paths" and r.status == "warn"
    }
    assert "basename 'door.obj' is used by two files" in warned["meshes/other/door.obj"]


def _lid(urdf_root=None, mjcf_root=None, z="0.0995"):
    """The flap turned into a lid: hinge line on its bottom face, resting on the base 0.5 mm deep."""
    if urdf_root is not None:
        find(urdf_root, "joint[@name='hinge']/origin").set("xyz", f"0.1 0 {z}")
        find(urdf_root, "link[@name='door']/inertial/origin").set("xyz", "0.1 0 0.04")
        for tag in ("visual", "collision"):
            el = find(urdf_root, f"link[@name='door']/{tag}")
            el.insert(0, etree.Element("origin", xyz="0 0 0.04"))
    if mjcf_root is not None:
        find(mjcf_root, ".//body[@name='door']").set("pos", f"0.1 0 {z}")
        find(mjcf_root, ".//body[@name='door']/inertial").set("pos", "0.1 0 0.04")
        find(mjcf_root, ".//geom[@name='door_hull']").set("pos", "0 0 0.04")


def test_resting_contact_is_reported_not_failed(good_asset):
    """A closed lid resting 0.5 mm into its base (< the 1 mm tolerance) passes every rule; the
    contact is listed in the details."""
    edit_xml(good_asset / "model.urdf", lambda r: _lid(urdf_root=r))
    edit_xml(good_asset / "model.xml", lambda r: _lid(mjcf_root=r))
    report = run_checks(good_asset, CheckConfig(duration=1.0))
    assert report.exit_code == 0, [(r.model, r.name, r.message) for r in report.failures()]
    for model in ("model.urdf", "model.xml"):
        rest = report.by_name("mujoco.rest_penetration", model)[0]
        assert rest.status == "pass" and "1 resting contacts" in rest.message
        ((a, b, depth),) = rest.details["resting_contacts"]
        assert "'door'" in a + b and "'base'" in a + b and 4e-4 < depth < 6e-4
    # 2 mm deep is beyond the tolerance: the same lid fails, naming both bodies
    edit_xml(
        good_asset / "model.urdf",
        lambda r: find(r, "joint[@name='hinge']/origin").set("xyz", "0.1 0 0.098"),
    )
    # (in a URDF, the lid against its world-welded base is a house rule: strict fails it)
    report = run_checks(
        good_asset / "model.urdf", CheckConfig(duration=0.5, skip=("pybullet",), strict=True)
    )
    rest = report.by_name("mujoco.rest_penetration")[0]
    assert rest.status == "fail" and "by 2.00 mm" in rest.message and "'door'" in rest.message
    # in the MJCF the base is a body welded to the world and the lid its child: MuJoCo collides
    # them only for that weld (PyBullet would float the base), a house rule naming the exclude
    edit_xml(good_asset / "model.xml", lambda r: _lid(mjcf_root=r, z="0.098"))
    report = run_checks(good_asset / "model.xml", CheckConfig(duration=0.5))
    rest = report.by_name("mujoco.rest_penetration")[0]
    assert rest.status == "warn" and "by 2.00 mm" in rest.message
    assert '<exclude body1="base" body2="door"/>' in rest.message, rest.message
    report = run_checks(good_asset / "model.xml", CheckConfig(duration=0.5, strict=True))
    assert report.by_name("mujoco.rest_penetration")[0].status == "fail"


def test_pybullet_hang_is_a_failed_check(good_asset):
    (good_asset / "model.xml").unlink()
    report = run_checks(
        good_asset, CheckConfig(duration=0.5, pybullet_timeout=0.05, skip=("mujoco",))
    )
    load = report.by_name("pybullet.load")[0]
    assert load.status == "fail" and "did not finish within 0.05 s" in load.message
    assert report.exit_code == 1 and report.by_name("expect.limits")[0].status == "pass"
