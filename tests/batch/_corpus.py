"""A small corpus of good and broken assets, made from the sim_checks fixture asset."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from sim_checks.fixture_asset import HINGE_LIMITS, edit_xml, find, write_good_asset

# what each corpus entry must give: id -> (verdict, a failed rule or None)
EXPECTED = {
    "cabinets__good": ("pass", None),
    "cabinets__wide_hinge": ("fail", "expect.limits"),
    "loose__flap.urdf": ("fail", "expect.limits"),
    "loose__broken.xml": ("not_loaded", "static.xml_parses"),
    "loose__wrap.xml": ("pass", None),
}


def _widen_hinge(root):
    find(root, "joint[@name='hinge']/limit").set("lower", "-2.0")


def write_corpus(root: Path) -> Path:
    """cabinets/good (URDF + MJCF + expected_limits.json), cabinets/wide_hinge (its URDF hinge
    range no longer matches its spec), loose/flap.urdf (a lone URDF whose own flap.expect.json
    pins another upper limit), loose/broken.xml (MJCF that does not parse), loose/wrap.xml (MJCF
    including the fragment parts/body.xml, which is no asset of its own)."""
    good = write_good_asset(root / "cabinets" / "good")
    shutil.copytree(good, root / "cabinets" / "wide_hinge")
    edit_xml(root / "cabinets" / "wide_hinge" / "model.urdf", _widen_hinge)
    loose = root / "loose"
    shutil.copytree(good / "meshes", loose / "meshes")
    shutil.copy(good / "model.urdf", loose / "flap.urdf")
    spec = json.loads((good / "expected_limits.json").read_text())
    spec["joints"]["hinge"]["upper"] = HINGE_LIMITS[1] + 0.3
    (loose / "flap.expect.json").write_text(json.dumps(spec))
    (loose / "broken.xml").write_text(
        '<mujoco model="broken"><worldbody><body name="a"><joint type="hinge"/></body></worldbody'
    )
    (loose / "parts").mkdir()
    (loose / "parts" / "body.xml").write_text(
        '<mujoco><body name="lid" pos="0 0 0.2"><joint name="lid_hinge" type="hinge" axis="0 1 0" '
        'range="-1 0" limited="true"/><geom type="box" size="0.1 0.1 0.01" mass="0.2"/></body>'
        "</mujoco>\n"
    )
    (loose / "wrap.xml").write_text(
        '<mujoco model="wrap"><worldbody><geom type="box" size="0.2 0.2 0.05" pos="0 0 0.05"/>'
        '<include file="parts/body.xml"/></worldbody></mujoco>\n'
    )
    (root / ".hidden").mkdir()
    shutil.copy(good / "model.urdf", root / ".hidden" / "ignored.urdf")
    return root
