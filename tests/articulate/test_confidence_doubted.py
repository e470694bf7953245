"""A joint found doubtful after its checks (the depth contradicts it, or shows it farther away
than the refinement may move it) scores 0, like a check at its bound: a doubtful joint never
reads as trusted, in joints.json or on the command line."""

from __future__ import annotations

import numpy as np

from structuregs.articulate import JointConfig, estimate_joint, read_joints, write_joints
from structuregs.articulate.joints import _doubt
from structuregs.model.types import OrientedBox, RigidMotion

DRAWER = OrientedBox(np.array([0.0, -0.2, 0.6]), np.eye(3), np.array([0.26, 0.04, 0.09]))


def _drawer_joint():
    motion = RigidMotion(np.eye(3), np.array([0.0, -0.18, 0.0]))
    return estimate_joint(motion, JointConfig(), child="drawer", box=DRAWER)


def test_a_joint_doubted_later_scores_zero_and_keeps_its_checks(tmp_path):
    j = _drawer_joint()
    assert j.confidence is not None and not j.confidence.doubtful
    assert j.confidence.score > 0.9  # a clean 18 cm slide passes every check
    d = _doubt(j, "the depth maps do not show this motion", depth=0.3)
    c = d.confidence
    assert c.doubtful and c.score == 0.0
    assert c.reasons[-1] == "the depth maps do not show this motion"
    assert c.margins["depth"] == 0.3 and c.margins["motion"] == j.confidence.margins["motion"]
    assert "confidence 0.00 DOUBTFUL" in c.summary()
    assert j.confidence.score > 0.9 and not j.confidence.doubtful  # the original is unchanged
    write_joints(tmp_path / "joints.json", [d])
    back = read_joints(tmp_path / "joints.json")[0].confidence
    assert back.doubtful and back.score == 0.0 and back.reasons == c.reasons


def test_silhouettes_that_fit_clearly_better_elsewhere_make_a_joint_doubtful():
    from structuregs.articulate.joints import _silhouettes_elsewhere
    from structuregs.articulate.refine_types import Refinement

    cfg = JointConfig()  # silhouette_min_gain 10 %, silhouette_min_px 0.02
    far = Refinement(used=True, reason="", silhouette_before=0.32, silhouette_after=0.14)
    assert _silhouettes_elsewhere(far, cfg)  # 0.32 -> 0.14 px, not taken (beyond a bound)
    taken = Refinement(used=True, reason="", silhouette_before=0.32, silhouette_after=0.14)
    taken.silhouette_used = True
    assert not _silhouettes_elsewhere(taken, cfg)
    agree = Refinement(used=True, reason="", silhouette_before=0.24, silhouette_after=0.24)
    assert not _silhouettes_elsewhere(agree, cfg)
    small = Refinement(used=True, reason="", silhouette_before=0.10, silhouette_after=0.095)
    assert not _silhouettes_elsewhere(small, cfg)  # 5 %: under the step's own gain bound
    assert not _silhouettes_elsewhere(Refinement(used=False, reason="x"), cfg)  # never run
