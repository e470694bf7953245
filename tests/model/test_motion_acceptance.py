"""The motion estimate's acceptance: a turn must land clearly better than the best slide."""

import dataclasses

import numpy as np

from structuregs.model.init import fit_box
from structuregs.model.motion_init import MotionInitConfig, estimate_motions


def _box_surface(rng, n, lo, hi, skip_face):
    pts = []
    for axis in range(3):
        for side in (0, 1):
            if (axis, side) != skip_face:
                p = rng.uniform(lo, hi, (n, 3))
                p[:, axis] = (lo, hi)[side][axis]
                pts.append(p)
    return np.concatenate(pts)


def _pulled_front(seen_fraction):
    """A cabinet [0, 1]^3 whose front plate (y = 0) is pulled out by 0.35 m in state 1, beside a
    wall (x = 0, in front of the cabinet). State 0 sees only ``seen_fraction`` of the pushed-in
    front (the rest is hidden), and nothing moved in state 0, so only the landing term is
    scored; the plate turned by 90 deg about its edge at the wall lies flat on the wall, a
    surface that is there in both states (gensim2 drawer 20453's drawer turned onto the
    cabinet's side)."""
    rng = np.random.default_rng(0)
    wall = np.stack([np.zeros(6000), rng.uniform(-1.45, -0.3, 6000), rng.uniform(0, 1, 6000)], 1)
    base = np.concatenate(
        [_box_surface(rng, 1500, np.zeros(3), np.ones(3), skip_face=(1, 0)), wall]
    )
    front = np.stack([rng.uniform(0, 1, 1500), np.zeros(1500), rng.uniform(0, 1, 1500)], 1)
    seen = front[front[:, 0] <= seen_fraction]
    pulled = front + [0.0, -0.35, 0.0]
    clouds = (np.concatenate([base, seen]), np.concatenate([base, pulled]))
    labels = (
        np.zeros(len(clouds[0]), int),
        np.r_[np.zeros(len(base), int), np.ones(len(pulled), int)],
    )
    return clouds, labels, [fit_box(base), fit_box(pulled, pad=0.01)]


def test_turn_barely_beating_the_slide_is_refused():
    clouds, labels, boxes = _pulled_front(seen_fraction=0.7)
    motions, report = estimate_motions(clouds, labels, boxes, moving_state=1, spacing=0.02)
    r = report[0]
    assert r["rotation_deg"] > 45.0, r  # the turn onto the side lands best ...
    assert r["inlier"] > 0.8 and 0.6 < r["slide_inlier"] < r["inlier"] - 0.05, r
    assert not r["accepted"]  # ... but not by the margin a turn needs
    assert np.allclose(motions[1].R, np.eye(3)) and np.allclose(motions[1].t, 0)
    # without the margin the same turn passes the landing bar (what the margin is for)
    loose = dataclasses.replace(MotionInitConfig(), turn_margin=0.0)
    assert estimate_motions(clouds, labels, boxes, 1, 0.02, loose)[1][0]["accepted"]


def test_slide_is_kept_when_the_front_is_seen():
    clouds, labels, boxes = _pulled_front(seen_fraction=0.85)
    motions, report = estimate_motions(clouds, labels, boxes, moving_state=1, spacing=0.02)
    r = report[0]
    assert r["accepted"] and r["rotation_deg"] < 1.0, r
    assert np.linalg.norm(motions[1].t - [0.0, 0.35, 0.0]) < 0.01
