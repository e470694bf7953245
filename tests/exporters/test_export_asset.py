"""ArticulatedAsset validation: each bad input is an ExportError naming the link or joint."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from _export_helpers import box_link

from exporters.asset import ArticulatedAsset, Joint, JointLimits, Link, slugify
from exporters.inertia import mass_properties
from structuregs.errors import ExportError


def _joint(
    name="hinge", parent="base", child="door", axis=(0, 0, 1), lower=0.0, upper=1.5, type="revolute"
):
    origin = np.eye(4)
    origin[:3, 3] = [0.2, 0.0, 0.0]
    return Joint(
        name,
        type,
        parent,
        child,
        origin,
        np.asarray(axis, float),
        JointLimits(lower, upper, 10.0, 1.0),
    )


def _asset(links=None, joints=None, name="cab"):
    links = (
        links
        if links is not None
        else [box_link("base", (0.4, 0.4, 0.4)), box_link("door", (0.02, 0.3, 0.4))]
    )
    joints = joints if joints is not None else [_joint()]
    return ArticulatedAsset(name, links, joints)


def test_valid_asset_tree_and_axis_normalized():
    a = _asset(joints=[_joint(axis=(0, 0, 2.0))])
    assert a.root == "base"
    assert a.ordered_links() == ["base", "door"]
    np.testing.assert_allclose(a.joint("hinge").axis, [0, 0, 1], atol=0)
    assert a.renamed == {}


@pytest.mark.parametrize("axis", [(np.nan, 0, 1), (0, 0, 0), (np.inf, 0, 0)])
def test_bad_axis_names_joint(axis):
    with pytest.raises(ExportError, match="joint 'hinge'.*axis"):
        _asset(joints=[_joint(axis=axis)])


@pytest.mark.parametrize("lower,upper", [(1.0, 1.0), (1.0, 0.5), (np.nan, 1.0)])
def test_bad_limits_name_joint(lower, upper):
    with pytest.raises(ExportError, match="joint 'hinge'"):
        _asset(joints=[_joint(lower=lower, upper=upper)])


def test_two_roots():
    links = [
        box_link("base", (0.4, 0.4, 0.4)),
        box_link("door", (0.02, 0.3, 0.4)),
        box_link("lid", (0.3, 0.3, 0.02)),
    ]
    with pytest.raises(ExportError, match=r"one root.*\['base', 'lid'\]"):
        _asset(links=links)


def test_cycle_and_missing_link():
    with pytest.raises(ExportError, match="does not exist"):
        _asset(joints=[_joint(child="nope")])
    links = [box_link("a", (0.1, 0.1, 0.1)), box_link("b", (0.1, 0.1, 0.1))]
    with pytest.raises(ExportError, match="root"):
        _asset(links=links, joints=[_joint("j1", "a", "b"), _joint("j2", "b", "a")])


def test_absurd_scale_names_link():
    with pytest.raises(ExportError, match="link 'door': absurd scale"):
        _asset(links=[box_link("base", (0.4, 0.4, 0.4)), box_link("door", (200.0, 0.3, 0.4))])


def test_zero_volume_hull_names_link():
    flat = trimesh.Trimesh(
        [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 1, 2], [1, 3, 2]], process=False
    )
    door = box_link("door", (0.02, 0.3, 0.4))
    door.collisions.append(flat)
    with pytest.raises(ExportError, match="link 'door' collision hull 1 has zero volume"):
        _asset(links=[box_link("base", (0.4, 0.4, 0.4)), door])


def test_empty_visual_names_link():
    door = box_link("door", (0.02, 0.3, 0.4))
    door.visuals.append(trimesh.Trimesh())
    with pytest.raises(ExportError, match="link 'door' visual mesh 1 is empty"):
        _asset(links=[box_link("base", (0.4, 0.4, 0.4)), door])


def test_moving_link_without_mass():
    door = Link("door")
    with pytest.raises(ExportError, match="link 'door' has no mass but moves with joint 'hinge'"):
        _asset(links=[box_link("base", (0.4, 0.4, 0.4)), door])


def test_bad_inertia():
    door = box_link("door", (0.02, 0.3, 0.4))
    door.inertia = np.diag([1.0, 1.0, 3.0])
    with pytest.raises(ExportError, match="link 'door'.*triangle"):
        _asset(links=[box_link("base", (0.4, 0.4, 0.4)), door])


def test_non_ascii_and_duplicate_names_are_slugified_with_mapping():
    links = [
        box_link("Schrank", (0.4, 0.4, 0.4)),
        box_link("Tür", (0.02, 0.3, 0.4)),
        box_link("Tür", (0.02, 0.3, 0.4)),
    ]
    joints = [_joint("scharnier ü", "Schrank", "Tür"), _joint("scharnier ü", "Schrank", "Tür")]
    a = ArticulatedAsset("Küche", links, joints)
    assert a.name == "Kuche"
    assert a.link_names == ["Schrank", "Tur", "Tur_2"]
    assert a.joint_names == ["scharnier_u", "scharnier_u_2"]
    assert [j.child for j in a.joints] == ["Tur", "Tur_2"]
    assert a.renamed["robot"] == {"Küche": "Kuche"}
    assert a.renamed["links"]["Tür"] == "Tur"
    assert "Tur_2" in a.renamed["links"].values()
    assert set(a.renamed["joints"].values()) == {"scharnier_u", "scharnier_u_2"}
    for name in a.link_names + a.joint_names:
        assert name.isascii() and slugify(name) == name


def test_duplicate_parent_name_is_ambiguous():
    links = [
        box_link("a", (0.1, 0.1, 0.1)),
        box_link("a", (0.1, 0.1, 0.1)),
        box_link("c", (0.1, 0.1, 0.1)),
    ]
    with pytest.raises(ExportError, match="parent link name 'a' is used by 2 links"):
        ArticulatedAsset("x", links, [_joint("j", "a", "c")])


def test_mass_properties_box_matches_analytic():
    box = trimesh.creation.box(extents=(0.2, 0.4, 0.6))
    mp = mass_properties([box], "box", density=1000.0)
    m = 1000.0 * 0.2 * 0.4 * 0.6
    assert mp.mass == pytest.approx(m, rel=1e-9)
    expected = m / 12 * np.array([0.4**2 + 0.6**2, 0.2**2 + 0.6**2, 0.2**2 + 0.4**2])
    np.testing.assert_allclose(np.diag(mp.inertia), expected, rtol=1e-9)
    mp2 = mass_properties([box], "box", mass=3.0)
    assert mp2.mass == pytest.approx(3.0)
