"""Do the two states show one object on one unmoved base?

The initialization compares the two states point by point: what stays in place is the base,
what moved are the parts. That needs the object's base to stay where it was between the
photo sessions. Two ways a capture breaks it, both of which would end in a wrong asset
rather than an error:

- **the object itself moved** (it was pushed while the door was opened, or the user
  turned it to reach the back): then one rigid motion of the whole object explains most of its
  surface, and the identity explains little of it;
- **the states show different objects** (a photo session of another cabinet): then neither
  the identity nor any rigid motion explains much of either state.

``measure_base`` measures both on the states' points (those the initialization classifies):
the share of points that land within ``d`` of the other state's points (the mean of both
directions) for the identity, and for the best other rigid motion, found by ICP started from
turns about the vertical axis (a moved object stays on its floor: a turn about z and a slide).
The identity's share is what decides: an articulated object keeps its base in place, so a
good share of it lands where it was even when a door is most of its surface. The best motion
only tells a moved object from another object (a near-symmetric body can make its turn the
wrong one, so the error gives shares, not the motion).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

IDENTITY_MIN = 0.3
"""Below this share staying in place the states do not share an unmoved base. Articulated
objects (the suite's captures at 160 px, 100 and 10 views per state, with depth, stereo depth
or hull points only; photo captures of the room test bed): 0.38 (a microwave whose door is
most of its surface, colour only) to 0.97. The built-in drawer moved by a 25 deg turn and
0.27 m: 0.19."""
MOVED_MIN_SHARE = 0.5
"""Then the object moved when one rigid motion lands at least this share (the moved drawer:
0.72 after a 25.3 deg turn), else the states show different objects. Two similar cabinets in
one place are not told apart: the built-in drawer's closed state beside the built-in two-door
cabinet's open state keeps 0.37 in place."""
YAW_STEP_DEG = 30.0
ICP_ITERS = 20
MIN_TURN_DEG = 5.0
MIN_SHIFT_UNITS = 3.0
"""A motion under MIN_TURN_DEG and MIN_SHIFT_UNITS x d of the object's centre is the identity."""
MAX_POINTS = 1500


@dataclass(frozen=True)
class BaseCheck:
    identity_share: float
    moved_share: float
    moved_rotation_deg: float
    moved_translation_m: float

    @property
    def moved(self) -> bool:
        return self.identity_share < IDENTITY_MIN and self.moved_share >= MOVED_MIN_SHARE

    @property
    def unrelated(self) -> bool:
        return self.identity_share < IDENTITY_MIN and self.moved_share < MOVED_MIN_SHARE

    def to_dict(self) -> dict:
        return {
            "identity_share": round(self.identity_share, 3),
            "moved_share": round(self.moved_share, 3),
            "moved_rotation_deg": round(self.moved_rotation_deg, 2),
            "moved_translation_m": round(self.moved_translation_m, 4),
        }


def _landed(a, tree_a, b, tree_b, R: np.ndarray, t: np.ndarray, d: float) -> float:
    """The mean of the share of the points ``a`` that (R, t) moves within d of the cloud of
    ``tree_b``, and of the points ``b`` whose inverse motion lands within d of ``tree_a``'s."""
    fwd = tree_b.query(a @ R.T + t, distance_upper_bound=d)[0] < d
    back = tree_a.query((b - t) @ R, distance_upper_bound=d)[0] < d
    return 0.5 * (float(fwd.mean()) + float(back.mean()))


def measure_base(clouds: list[np.ndarray], d: float, seed: int = 0) -> BaseCheck:
    """The identity's and the best rigid motion's share of the states' points within ``d`` of
    the other state's (state 0 moved onto state 1); the motion is the best one that is not the
    identity. At most ``MAX_POINTS`` points of each state are moved, onto all of the other's."""
    from scipy.spatial import cKDTree
    from scipy.spatial.transform import Rotation

    from structuregs.model.motion_init import _Scorer

    rng = np.random.default_rng(seed)
    full = [np.asarray(c, float) for c in clouds[:2]]

    def sub(p: np.ndarray) -> np.ndarray:
        return p[rng.choice(len(p), MAX_POINTS, replace=False)] if len(p) > MAX_POINTS else p

    a, b = sub(full[0]), sub(full[1])
    tree_a, tree_b = cKDTree(full[0]), cKDTree(full[1])
    sc = _Scorer(a, full[1], np.zeros((0, 3)), d, treeY=tree_b)
    ca, cb = a.mean(0), b.mean(0)
    best = (0.0, 0.0, 0.0)  # (share, turn in degrees, shift of the object's centre)
    for yaw in np.arange(0.0, 360.0, YAW_STEP_DEG):
        R0 = Rotation.from_euler("z", yaw, degrees=True).as_matrix()
        R, t = sc.icp(R0, cb - R0 @ ca, ICP_ITERS)
        angle = float(np.degrees(Rotation.from_matrix(R).magnitude()))
        shift = float(np.linalg.norm(R @ ca + t - ca))  # of the centre, not the frame's origin
        if angle < MIN_TURN_DEG and shift < MIN_SHIFT_UNITS * d:
            continue  # the identity again: the other motion is what is asked for
        s = _landed(a, tree_a, b, tree_b, R, t, d)
        if s > best[0]:
            best = (s, angle, shift)
    return BaseCheck(_landed(a, tree_a, b, tree_b, np.eye(3), np.zeros(3), d), *best)
