"""Structures that community models use legally pass without a false alarm; the house rules
behind them warn by default and fail under --strict."""

from __future__ import annotations

import re

import pytest
from lxml import etree

from sim_checks import CheckConfig, run_checks
from sim_checks.fixture_asset import edit_xml, find

# A slide-and-hinge root (two unnamed joints on one body), a massless unnamed mount body, an
# arm whose capsule overlaps the root (excluded) and a decoration that contype/conaffinity keep
# apart, a soft narrow yaw limit, a position servo, a joint equality and a mocap weld, an
# unlimited root, a free object and a floor the arm dips into at its limit.
COMMUNITY_MJCF = """<?xml version="0.0"?>
<mujoco model="community">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005"/>
  <default><joint damping="0.2"/><geom density="500"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="cart" pos="0 0 0.15">
      <joint type="slide" axis="1 0 0"/>
      <joint type="hinge" axis="0 1 0" damping="5"/>
      <geom type="box" size="0.1 0.05 0.05"/>
      <body pos="0.1 0 0">
        <body name="arm">
          <joint name="yaw" type="hinge" axis="0 0 1" range="-0.1 0.1" solreflimit="0.08 1"/>
          <joint name="pitch" type="hinge" axis="0 1 0" range="-1 1"/>
          <geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.02"/>
          <geom type="sphere" pos="0 0 0" size="0.03" contype="2" conaffinity="2" mass="0.01"/>
        </body>
      </body>
    </body>
    <body name="object" pos="0.6 0 0.05"><freejoint/><geom type="box" size="0.05 0.05 0.05"/></body>
    <body name="target" mocap="true" pos="0.6 0 0.05"/>
  </worldbody>
  <contact><exclude body1="cart" body2="arm"/></contact>
  <equality>
    <joint joint1="yaw" joint2="pitch" polycoef="0 0.1 0 0 0"/>
    <weld body1="target" body2="object"/>
  </equality>
  <actuator>
    <position joint="pitch" kp="20" ctrlrange="-1 1"/>
    <motor joint="yaw" gear="1" ctrlrange="-0.5 0.5"/>
  </actuator>
</mujoco>
"""


@pytest.fixture(scope="module")
def community(tmp_path_factory):
    path = tmp_path_factory.mktemp("community") / "community.xml"
    path.write_text("\n" + COMMUNITY_MJCF + "\x00")  # blank first line and a trailing NUL too
    return path, run_checks(path, CheckConfig(duration=1.0, seed=1))


def test_legal_community_structures_pass(community):
    _, rep = community
    assert rep.exit_code == 0, [(r.name, r.subject, r.message) for r in rep.failures()]
    by = {r.name: r for r in rep.results}
    assert "ignored" in by["static.xml_parses"].message  # the prelude repairs are said
    assert by["static.tree"].status == "pass"  # two joints on one body is legal MJCF
    assert by["mujoco.model_matches"].status == "pass"  # unnamed joints matched by index
    for rule in ("mujoco.rest_penetration", "mujoco.reachability", "mujoco.stability"):
        assert by[rule].status == "pass", by[rule].message
    # the floor under the arm at its limit is environment, not self-collision
    lim = rep.by_name("mujoco.limit_penetration")
    assert all(r.status != "fail" for r in lim), [r.message for r in lim]
    # the yaw limit is soft (solreflimit 0.08): its overshoot allowance comes from it
    pushes = {(p["joint"], p["side"]): p for p in by["mujoco.reachability"].details["pushes"]}
    assert pushes[("yaw", "upper")]["overshoot_tol"] > 0.01
    assert len(pushes) == 4
    stab = by["mujoco.stability"].details
    # the actuators drive yaw and pitch; the unactuated root joints get no forcing
    assert stab["actuators"] == 2 and stab["forced_joints"] == 0
    assert stab["floating_roots"] == ["cart", "object"]


def test_house_rules_warn_by_default(community):
    _, rep = community
    warns = {r.name: r for r in rep.results if r.status == "warn"}
    assert "body#2" in warns["static.unique_names"].details["unnamed"]
    assert "joint#0" in warns["static.joint_limits"].details["unlimited"]


def test_strict_turns_house_rules_into_failures(community):
    path, _ = community
    rep = run_checks(path, CheckConfig(duration=1.0, seed=1, strict=True, skip=("mujoco",)))
    failed = {r.name for r in rep.failures()}
    assert {"static.unique_names", "static.joint_limits"} <= failed
    assert rep.exit_code == 1


def test_contacts_disabled_model_is_not_judged_on_overlaps(tmp_path):
    xml = tmp_path / "nocontact.xml"
    xml.write_text("""<mujoco><option><flag contact="disable"/></option><worldbody>
      <body name="a"><joint name="h" range="-1 1"/><geom size="0.1"/>
        <body name="b" pos="0.05 0 0"><joint name="h2" range="-1 1"/><geom size="0.1"/></body>
      </body></worldbody></mujoco>""")
    rep = run_checks(xml, CheckConfig(duration=0.5))
    rest = rep.by_name("mujoco.rest_penetration")[0]
    assert rest.status == "pass" and "disabled" in rest.message
    assert rep.exit_code == 0, [(r.name, r.message) for r in rep.failures()]


def _urdf_variant(good_asset, text_fn=None, edit=None):
    """The good asset's URDF alone, its text passed through text_fn or its tree through edit."""
    (good_asset / "model.xml").unlink()
    urdf = good_asset / "model.urdf"
    if edit is not None:
        edit_xml(urdf, edit)
    if text_fn is not None:
        urdf.write_bytes(text_fn(urdf.read_text()).encode())
    return urdf


def _version_0_0(text):
    odd, n = re.subn(r"\A<\?xml [^>]*\?>", '<?xml version="0.0" ?>', text)
    assert n == 1, "the fixture URDF no longer starts with an XML declaration"
    return odd


@pytest.mark.parametrize(
    "prelude",
    [
        _version_0_0,
        lambda t: "\n\n" + t,
        lambda t: t + "\x00\x00",
    ],
    ids=["version_0.0", "blank_lines_first", "trailing_nul"],
)
def test_lenient_xml_prelude_is_read_like_the_simulators(good_asset, prelude):
    urdf = _urdf_variant(good_asset, prelude)
    rep = run_checks(urdf, CheckConfig(duration=0.5, fk_samples=2))
    assert rep.exit_code == 0, [(r.name, r.message) for r in rep.failures()]
    assert rep.by_name("static.xml_parses")[0].details["repairs"]
    # every library ran on it (yourdfpy and PyBullet get a repaired copy)
    for rule in ("mujoco.compile", "yourdfpy.validate", "pybullet.load", "yourdfpy.fk_agreement"):
        assert rep.by_name(rule)[0].status == "pass", rule


def test_package_uris_resolve_through_package_paths(good_asset, tmp_path, monkeypatch):
    import shutil

    pkg = tmp_path / "src" / "cabinet_description"
    shutil.copytree(good_asset / "meshes", pkg / "meshes")
    shutil.rmtree(good_asset / "meshes")

    def in_package(root):
        meshes = root.xpath("//mesh[starts-with(@filename, 'meshes/')]")
        assert meshes, "the fixture URDF no longer has meshes in meshes/"
        for m in meshes:
            m.set("filename", "package://cabinet_description/" + m.get("filename"))

    urdf = _urdf_variant(good_asset, edit=in_package)
    cfg = {"duration": 0.5, "fk_samples": 2}
    # not found: a failure that says how to point at the package
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    rep = run_checks(urdf, CheckConfig(**cfg))
    miss = [r for r in rep.failures() if r.name == "static.mesh_paths"]
    assert miss and "--package-path" in miss[0].message
    # --package-path NAME=DIR: every library finds the meshes; the URI itself is a house rule
    pp = (("cabinet_description", str(pkg)),)
    rep = run_checks(urdf, CheckConfig(**cfg, package_paths=pp))
    assert rep.exit_code == 0, [(r.name, r.message) for r in rep.failures()]
    assert {r.status for r in rep.by_name("static.mesh_paths")} == {"warn"}
    assert rep.by_name("pybullet.joint_info")[0].status == "pass"
    assert rep.by_name("yourdfpy.mesh_refs")[0].status == "pass"
    static_only = ("mujoco", "pybullet", "yourdfpy")
    strict = run_checks(urdf, CheckConfig(**cfg, package_paths=pp, strict=True, skip=static_only))
    assert {r.status for r in strict.by_name("static.mesh_paths")} == {"fail"}
    # ROS_PACKAGE_PATH works the same way
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "src"))
    rep = run_checks(urdf, CheckConfig(**cfg, skip=("pybullet", "yourdfpy")))
    assert rep.exit_code == 0 and rep.by_name("mujoco.compile")[0].status == "pass"


def test_mimic_joint_and_world_root_agree_across_libraries(good_asset):
    """A <mimic> joint follows its master in all three libraries, and a root link named
    'world' (MuJoCo's world body) is the frame the others are compared in."""

    def edit(root):
        axis = find(root, "joint[@name='slide']/axis")
        mimic = etree.Element("mimic", joint="hinge", multiplier="0.05", offset="0.01")
        axis.addnext(mimic)
        base = find(root, "link[@name='base']")
        base.addprevious(etree.Element("link", name="world"))
        mount = etree.Element("joint", name="mount", type="fixed")
        etree.SubElement(mount, "origin", xyz="0.3 0 0.2")
        etree.SubElement(mount, "parent", link="world")
        etree.SubElement(mount, "child", link="base")
        base.addprevious(mount)

    urdf = _urdf_variant(good_asset, edit=edit)
    rep = run_checks(urdf, CheckConfig(duration=0.5, fk_samples=4, skip=("expect",)))
    fk = rep.by_name("yourdfpy.fk_agreement")[0]
    assert fk.status == "pass", fk.message
    assert fk.details["libraries"] == ["mujoco", "pybullet", "yourdfpy"]
    q = fk.details["worst"]["q"]
    assert q["slide"] == pytest.approx(0.05 * q["hinge"] + 0.01)
