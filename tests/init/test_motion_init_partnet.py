"""The motion estimate on a real asset, rendered like the benchmark's sparse setting: PartNet
40147 (a door and a drawer), 10 training views at 160 px with depth. A flat door turned by
180 deg minus its opening lands on its closed place as well as the closing turn does; the door's
two faces differ in colour, which the joint choice uses (structuregs.model.motion_init)."""

import math

import numpy as np

from structuregs.capture.io import read_capture
from structuregs.capture.render import RenderConfig, render_capture
from structuregs.model.init import InitConfig, initialize_parts
from structuregs.model.motion_init import MotionInitConfig
from structuregs.pipeline.stages import split_holdout


def _angle(R):
    return math.degrees(math.acos(np.clip((np.trace(R) - 1) / 2, -1, 1)))


def test_sparse_40147_door_is_not_flipped(tmp_path, partnet_dir):
    cap_dir = render_capture(
        str(partnet_dir / "sapien_storage_40147"),
        tmp_path / "cap",
        RenderConfig(views=11, width=160, height=160, seed=0, depth=True, progress=False),
    )
    cap, _ = split_holdout(read_capture(cap_dir), 8)
    assert len(cap.states[0].views) == 10
    res = initialize_parts(cap, InitConfig(num_parts=3))
    by_angle = sorted(res.estimated_parts, key=lambda k: _angle(res.motions[k].R))
    assert len(by_angle) == 2, res.diagnostics["motion_estimate"]
    drawer, door = by_angle
    assert _angle(res.motions[drawer].R) < 2.0
    assert abs(np.linalg.norm(res.motions[drawer].t) - 0.3) < 0.02
    assert abs(_angle(res.motions[door].R) - 45.0) < 3.0, res.diagnostics["motion_estimate"]
    # without the colour term the flipped door (about 134 deg) wins here
    flat = initialize_parts(cap, InitConfig(num_parts=3, motion=MotionInitConfig(color_weight=0.0)))
    angles = sorted(_angle(flat.motions[k].R) for k in flat.estimated_parts)
    assert angles[-1] > 120.0, flat.diagnostics["motion_estimate"]
