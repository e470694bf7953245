"""The room test bed's clutter and hand (structuregs.capture.clutter): where they go, in which
photos, and that the capture's true masks leave them out."""

import numpy as np
import pytest

from structuregs.capture.clutter import clutter_items, hand_pose, hand_shown, lamp_for_state


def test_clutter_stands_around_the_object_and_clear_of_the_marker():
    c, r = np.array([0.0, 0.6, 0.15]), 0.36
    items = clutter_items(1.0, c, r, seed=0)
    assert len(items) == 3 and clutter_items(1.0, c, r, seed=0) == items  # seeded
    assert len(clutter_items(2.0, c, r, seed=0)) == 6 and clutter_items(0.0, c, r, 0) == []
    for it in items:
        pos = np.asarray(it["pos"])
        d = np.linalg.norm(pos[:2] - c[:2])
        assert 1.2 * r < d < 1.75 * r  # outside the object's footprint, inside the walk
        half_h = it["size"][1] if it["type"] == "cylinder" else it["size"][2]
        assert abs(pos[2] - half_h) < 1e-12  # standing on the floor
        # the marker lies at the origin, in front of the object (-y): no clutter on it
        assert np.linalg.norm(pos[:2]) > 0.3
    assert clutter_items(1.0, c, r, seed=1) != items


def test_the_hand_is_in_about_a_third_of_the_photos_and_holds_the_outermost_point():
    shown = [hand_shown(1.0, 0, s, i) for s in (0, 1) for i in range(300)]
    assert 0.25 < np.mean(shown) < 0.42
    assert all(hand_shown(3.0, 0, 0, i) for i in range(20))
    assert not any(hand_shown(0.0, 0, 0, i) for i in range(20))
    c = np.array([0.0, 0.0, 0.15])
    pts = np.array([[0.1, 0.0, 0.1], [0.0, 0.35, 0.12], [-0.1, 0.1, 0.2]])
    (arm, R_arm), (palm, R_palm) = hand_pose(pts, c, 0.36)
    assert np.linalg.norm(palm[:2] - [0.0, 0.35]) < 0.05  # at the handle
    assert arm[1] > palm[1] and arm[2] > palm[2]  # the forearm reaches out and up
    assert np.allclose(R_arm.T @ R_arm, np.eye(3), atol=1e-12)


@pytest.mark.slow
def test_true_masks_leave_out_the_hand_and_the_clutter(tmp_path):
    from structuregs.capture.io import read_capture
    from structuregs.capture.render import RenderConfig, render_capture

    def render(effects: str, name: str):
        cfg = RenderConfig(
            views=2, width=120, height=90, scene="room", effects=effects, progress=False
        )
        return render_capture("builtin:drawer", tmp_path / name, cfg)

    bare, busy = (
        read_capture(render("", "bare")),
        read_capture(render("clutter=2,hand=3,light", "busy")),
    )
    covered = 0
    for sb, sh in zip(bare.states, busy.states):
        for vb, vh in zip(sb.views, sh.views):
            # the hand hides some of the object; it never adds to its mask
            assert not (vh.mask & ~vb.mask).any()
            covered += int((vb.mask & ~vh.mask).sum())
    assert covered > 20


def test_clutter_and_hand_are_effects_of_the_phone_preset():
    from structuregs.capture.phone import PhoneEffects

    levels = dict(PhoneEffects.parse("phone,hand=0").levels)
    assert levels["clutter"] == levels["light"] == 1.0 and "hand" not in levels
    with pytest.raises(Exception, match="clutter, hand"):
        PhoneEffects.parse("hands")


def test_the_lamp_differs_between_the_states_and_lights_the_object_from_above():
    c, r = np.array([0.0, 0.6, 0.15]), 0.36
    lamps = [lamp_for_state(1.0, 0, s, c, r) for s in (0, 1)]
    for pos, d, rgb in lamps:
        assert pos[2] > c[2] + r and np.allclose(np.linalg.norm(d), 1)
        assert np.allclose((c - pos) / np.linalg.norm(c - pos), d)  # aimed at the object
        assert 0.3 < rgb[1] < 0.75
    (p0, _, c0), (p1, _, c1) = lamps
    assert np.linalg.norm(p0 - p1) > 0.5 * r  # another place, another light
    assert all(np.array_equal(a, b) for a, b in zip(lamps[0], lamp_for_state(1.0, 0, 0, c, r)))
