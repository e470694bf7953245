"""Joint confidence: cases built to fail are flagged, clean ones are not.

Synthetic cases use boxes the size of the built-in parts; the built-in cases render each
built-in object (tiny images, a few views) and take boxes and motions from its ground truth, so
that the checks see the real part shapes, cameras and masks.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from structuregs.articulate import (
    JointConfig,
    estimate_joint,
    estimate_joints,
    read_joints,
    write_joints,
)
from structuregs.articulate.confidence import joint_confidence, rotational_fraction
from structuregs.articulate.joints import axis_angle_matrix, joint_motion
from structuregs.model.types import FitResult, FittedPart, OrientedBox, RigidMotion

BASE = OrientedBox(np.array([0.0, 0.0, 0.3]), np.eye(3), np.array([0.25, 0.15, 0.3]))
DOOR = OrientedBox(np.array([-0.125, -0.1575, 0.3]), np.eye(3), np.array([0.124, 0.0075, 0.3]))
HINGE = np.array([-0.25, -0.165, 0.0])
DRAWER = OrientedBox(np.array([0.0, -0.02, 0.15]), np.eye(3), np.array([0.18, 0.16, 0.14]))


def door_motion(deg: float) -> RigidMotion:
    R = axis_angle_matrix(np.array([0.0, 0.0, -1.0]), math.radians(deg))
    return RigidMotion(R, HINGE - R @ HINGE)


def slide(m: float, tilt_deg: float = 0.0) -> RigidMotion:
    return RigidMotion(
        axis_angle_matrix(np.array([0.0, 0.0, 1.0]), math.radians(tilt_deg)),
        np.array([0.0, -m, 0.0]),
    )


def conf(motion: RigidMotion, box: OrientedBox, **kw):
    j = estimate_joint(motion, JointConfig(**kw), child="part", box=box, base_box=BASE)
    return j, j.confidence


@pytest.mark.parametrize(
    "motion, box",
    [
        (door_motion(90), DOOR),
        (door_motion(30), DOOR),
        (slide(0.28), DRAWER),
        (slide(0.10, tilt_deg=2.0), DRAWER),
    ],
    ids=["door 90 deg", "door 30 deg", "drawer 28 cm", "drawer 10 cm, 2 deg tilt"],
)
def test_clean_motions_are_trusted(motion, box):
    _, c = conf(motion, box)
    assert not c.doubtful, c.reasons
    assert c.score > 0.5
    assert all(m >= 1.0 for m in c.margins.values())


def test_door_moved_one_degree_is_flagged():
    j, c = conf(door_motion(1.0), DOOR)
    assert j.type == "revolute"  # the share rule: its far edge moves, its hinge edge does not
    assert c.doubtful and c.score == 0.0
    assert c.margins["motion"] < 1.0 <= c.margins["type"]
    assert any("barely moves" in r for r in c.reasons)
    # the paper's angle rule calls it a slide (1 deg < 5 deg): both checks fail then
    j, c = conf(door_motion(1.0), DOOR, type_rule="angle")
    assert j.type == "prismatic"
    assert c.margins["motion"] < 1.0 and c.margins["type"] < 1.0
    assert any("hinge explains it" in r for r in c.reasons)


def test_drawer_moved_two_millimetres_is_flagged():
    j, c = conf(slide(0.002), DRAWER)
    assert j.type == "prismatic"
    assert c.doubtful
    assert c.margins["motion"] < 1.0
    assert c.max_displacement_m == pytest.approx(0.002, abs=1e-9)


def test_slide_with_a_turn_is_a_slide_by_share_and_doubtful_by_angle():
    """A drawer whose fitted motion carries a 7-deg turn: the angle rule makes it a revolute
    joint about a line 2 m away (doubtful: a slide explains it about as well); the share rule
    makes it the slide it is, along the box center's displacement."""
    j, c = conf(slide(0.28, tilt_deg=7.0), DRAWER, type_rule="angle")
    assert j.type == "revolute"
    assert c.doubtful and c.margins["type"] < 1.0
    assert 0.0 < c.rotational_fraction < 0.15
    j, c = conf(slide(0.28, tilt_deg=7.0), DRAWER)
    assert j.type == "prismatic" and not c.doubtful
    center_shift = slide(0.28, tilt_deg=7.0).apply(DRAWER.center[None])[0] - DRAWER.center
    assert np.allclose(j.axis, center_shift / np.linalg.norm(center_shift))
    assert j.amount == pytest.approx(np.linalg.norm(center_shift))


def test_prismatic_axis_from_the_box_center_ignores_the_origin_swing():
    """Far from the world origin a small ignored turn swings t; the box center does not."""
    far = OrientedBox(DRAWER.center + np.array([3.0, 2.0, 0.0]), np.eye(3), DRAWER.half_extents)
    R = axis_angle_matrix(np.array([0.0, 0.0, 1.0]), math.radians(2.0))
    m = RigidMotion(R, far.center - R @ far.center + np.array([0.0, -0.2, 0.0]))  # turn at the part
    with_box = estimate_joint(m, JointConfig(), child="drawer", box=far)
    without_box = estimate_joint(m, JointConfig(), child="drawer")  # t / |t|, the paper's
    assert with_box.type == without_box.type == "prismatic"
    true_axis = np.array([0.0, -1.0, 0.0])
    assert math.degrees(math.acos(min(1.0, with_box.axis @ true_axis))) < 1e-6
    assert with_box.amount == pytest.approx(0.2)
    assert math.degrees(math.acos(min(1.0, without_box.axis @ true_axis))) > 10.0


def test_part_inside_the_base_in_both_states_is_flagged():
    inner = OrientedBox(np.array([0.0, 0.0, 0.3]), np.eye(3), np.array([0.1, 0.05, 0.1]))
    _, c = conf(slide(0.03), inner)
    assert c.doubtful and c.outside_base_fraction == 0.0
    assert any("collapsed into the base" in r for r in c.reasons)


def test_rotational_fraction_of_a_hinge_and_a_slide():
    pts = np.random.default_rng(0).uniform(-1, 1, (500, 3)) * DOOR.half_extents + DOOR.center
    assert rotational_fraction(pts, slide(0.2)) == pytest.approx(0.0, abs=1e-12)
    # a hinge at the edge of a uniform plate, small angle: std / rms of a uniform [0, w] = 1/2
    assert rotational_fraction(pts, door_motion(0.5)) == pytest.approx(0.5, abs=0.03)


def test_unseen_part_is_flagged():
    from structuregs.capture.types import Camera

    K = np.array([[40.0, 0, 16], [0, 40.0, 16], [0, 0, 1]])
    view = np.eye(4)
    view[:3, 3] = [0.0, -0.3, 2.0]  # camera 2 m in front of the origin looking along +z
    cams = [Camera(K=K, viewmat=view, width=32, height=32)] * 3
    full, empty = [np.ones((32, 32), bool)] * 3, [np.zeros((32, 32), bool)] * 3
    c_seen = joint_confidence("revolute", door_motion(60), DOOR, BASE, views=[(cams, full)] * 2)
    c_unseen = joint_confidence("revolute", door_motion(60), DOOR, BASE, views=[(cams, empty)] * 2)
    assert c_seen.seen_fraction > 0.5 and not c_seen.doubtful
    assert c_unseen.seen_fraction == 0.0 and c_unseen.doubtful


def test_confidence_survives_joints_json(tmp_path):
    fit = FitResult(
        parts=[
            FittedPart(0, "base", True, BASE, RigidMotion.identity()),
            FittedPart(1, "door", False, DOOR, door_motion(1.0)),
            FittedPart(2, "drawer", False, DRAWER, slide(0.28)),
        ]
    )
    joints = estimate_joints(fit, JointConfig())
    write_joints(tmp_path / "joints.json", joints, JointConfig())
    back = read_joints(tmp_path / "joints.json")
    assert [j.doubtful for j in back] == [True, False]
    assert back[0].confidence.reasons == joints[0].confidence.reasons
    assert back[1].confidence.score == pytest.approx(joints[1].confidence.score, abs=1e-6)


def test_joints_json_without_confidence_still_reads(tmp_path):
    import json

    j = estimate_joint(slide(0.2), JointConfig(), child="drawer", box=DRAWER).to_dict()
    del j["confidence"]
    (tmp_path / "joints.json").write_text(json.dumps({"version": 1, "joints": [j]}))
    (back,) = read_joints(tmp_path / "joints.json")
    assert back.confidence is None and not back.doubtful


# ------------------------------------------------------------------ built-in objects, rendered


def _gt_fit(capture) -> FitResult:
    """Boxes (oriented bounds of each GT mesh) and T1 from the GT joints: the fit a perfect
    reconstruction would give."""
    gt = capture.gt
    parts = []
    for pid, p in enumerate(sorted(gt.parts, key=lambda q: q.movable)):
        to_origin, extents = trimesh.bounds.oriented_bounds(trimesh.load(p.mesh, force="mesh"))
        pose = np.linalg.inv(to_origin)
        box = OrientedBox(pose[:3, 3].copy(), pose[:3, :3].copy(), np.asarray(extents) / 2)
        motion = RigidMotion.identity()
        if p.movable:
            j = gt.joint(p.joint)
            motion = joint_motion(j.type, j.axis, j.pivot, j.amount)
        parts.append(FittedPart(pid, p.name, not p.movable, box, motion))
    return FitResult(parts=parts)


def _views(capture):
    return [([v.camera for v in st.views], [v.mask for v in st.views]) for st in capture.states]


def _render(asset: str, out, joint_values=()):
    from structuregs.capture.io import read_capture
    from structuregs.capture.render import RenderConfig, render_capture

    render_capture(
        asset,
        out,
        RenderConfig(
            views=6,
            width=32,
            height=32,
            seed=0,
            part_labels=False,
            joint_values=tuple(joint_values),
        ),
    )
    return read_capture(out)


@pytest.mark.parametrize("name", ["cabinet4", "drawer", "laptop", "lid_box", "two_door"])
def test_builtin_ground_truth_joints_are_trusted(name, tmp_path):
    capture = _render(f"builtin:{name}", tmp_path / name)
    joints = estimate_joints(_gt_fit(capture), JointConfig(), views=_views(capture))
    for j in joints:
        assert not j.doubtful, (j.name, j.confidence.reasons)
        assert j.confidence.seen_fraction > 0.5


@pytest.mark.parametrize(
    "joint, end, why",
    [("drawer_slide", 0.002, "barely moves"), ("screen_hinge", math.radians(1.0), "barely moves")],
    ids=["drawer by 2 mm", "laptop screen by 1 deg"],
)
def test_builtin_moved_a_little_is_flagged(joint, end, why, tmp_path):
    asset = "builtin:drawer" if joint == "drawer_slide" else "builtin:laptop"
    capture = _render(asset, tmp_path / "cap", joint_values=[(joint, None, end)])
    (j,) = estimate_joints(_gt_fit(capture), JointConfig(), views=_views(capture))
    assert j.doubtful
    assert any(why in r for r in j.confidence.reasons)


def test_types_the_photos_do_not_tell_apart_are_flagged():
    """Render scores of the motion search: a 0.2 % gap between the best turn and the best slide
    (a drawer fitted as a 90-deg turn) is doubtful, a 7.5 % gap is not."""
    close = {"revolute": 0.035287, "prismatic": 0.035368}
    clear = {"prismatic": 0.06529, "revolute": 0.07022}
    c = joint_confidence("revolute", door_motion(90), DOOR, BASE, kind_scores=close)
    assert c.doubtful and c.margins["photometric"] < 1.0
    assert any("tell the two joint types apart poorly" in r for r in c.reasons)
    c = joint_confidence("prismatic", slide(0.28), DRAWER, BASE, kind_scores=clear)
    assert not c.doubtful and c.margins["photometric"] > 4.0
    # the chosen type rendering worse than the other is doubtful whatever the gap
    c = joint_confidence("revolute", door_motion(90), DOOR, BASE, kind_scores=clear)
    assert c.doubtful and c.margins["photometric"] == 0.0


def test_depth_that_confirms_the_motion_outweighs_the_photos():
    """A slide the photos tell poorly from a turn, confirmed by the depth refinement (90 % of
    the moved depth points landed, bound 50 %): not doubtful, the photometric margin kept for
    the record; a part that barely moves stays doubtful whatever the depth says."""
    close = {"revolute": 0.035287, "prismatic": 0.035368}
    c = joint_confidence(
        "prismatic", slide(0.28), DRAWER, BASE, kind_scores=close, depth_margin=1.8
    )
    assert not c.doubtful and c.reasons == []
    assert c.margins["photometric"] == 0.0 and c.margins["depth"] == pytest.approx(1.8)
    assert c.score > 0.9
    c = joint_confidence(
        "prismatic", slide(0.28), DRAWER, BASE, kind_scores=close, depth_margin=0.8
    )
    assert c.doubtful and any("tell the two joint types apart poorly" in r for r in c.reasons)
    c = joint_confidence("prismatic", slide(0.001), DRAWER, BASE, depth_margin=1.8)
    assert c.doubtful and any("barely moves" in r for r in c.reasons)


def test_kind_scores_read_from_the_fit_folder(tmp_path):
    import json

    from structuregs.articulate import search_kind_scores

    fit = FitResult(
        parts=[
            FittedPart(0, "base", True, BASE, RigidMotion.identity()),
            FittedPart(1, "door", False, DOOR, door_motion(90)),
            FittedPart(2, "drawer", False, DRAWER, slide(0.28)),
        ]
    )
    (tmp_path / "train_info.json").write_text(
        json.dumps(
            {
                "motion_search": [
                    {"part": 1, "best_score_per_kind": {"revolute": 0.0353, "prismatic": 0.03537}},
                    {"part": 2, "candidate": 3},
                ]
            }
        )
    )  # part 2: a report written before the scores existed
    kinds = search_kind_scores(tmp_path, fit)
    assert kinds == {"door": {"revolute": 0.0353, "prismatic": 0.03537}}
    door, drawer = estimate_joints(fit, JointConfig(), kind_scores=kinds)
    assert door.doubtful and "photometric" in door.confidence.margins
    assert not drawer.doubtful and "photometric" not in drawer.confidence.margins
    assert search_kind_scores(tmp_path / "missing", fit) == {}
