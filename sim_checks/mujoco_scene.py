"""``mujoco.scene_floor``: the asset's ``scene.xml`` (model + floor) at the rest and limit poses.

A floor placed under the rest pose only is under an oven's closed door; opened, the door goes
into the floor and stops short of its limit. The rule compiles ``scene.xml`` as a user would
load it, puts the model at rest, at each limit of each limited joint (others at rest) and at
every corner of its limit box (all combinations of lower/upper limits, at most
``MAX_CORNER_JOINTS`` joints; beyond, all at lower and all at upper), and fails where a moving
geom is deeper in a world geom (the floor) than the penetration tolerance.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from sim_checks.config import CheckConfig
from sim_checks.mujoco_contacts import limit_poses
from sim_checks.mujoco_model import (
    capture_warnings,
    element_name,
    geom_label,
    movable_joints,
    rest_qpos,
)
from sim_checks.report import FAIL, PASS, SKIP, CheckResult

NAME = "mujoco.scene_floor"
SCENE_FILE = "scene.xml"
MAX_CORNER_JOINTS = 8


def scene_poses(m) -> list[tuple[str, str, np.ndarray]]:
    """(subject, description, qpos): rest, each limit, the limit box's corners."""
    q0 = rest_qpos(m)
    out = [("", "rest pose", q0)] + limit_poses(m)
    limited = [j for j in movable_joints(m) if m.jnt_limited[j]]
    if len(limited) > 1:
        corners = (
            itertools.product((0, 1), repeat=len(limited))
            if len(limited) <= MAX_CORNER_JOINTS
            else [(0,) * len(limited), (1,) * len(limited)]
        )
        for corner in corners:
            q = q0.copy()
            for j, k in zip(limited, corner):
                q[m.jnt_qposadr[j]] = m.jnt_range[j, k]
            sides = ", ".join(
                f"{element_name(m, 'joint', j)}@{'upper' if k else 'lower'}"
                for j, k in zip(limited, corner)
            )
            out.append(("limits", f"joints at {sides}", q))
    return out


def floor_contacts(m, d, q: np.ndarray) -> dict[tuple[int, int], float]:
    """{(world geom, moving geom): depth} for moving geoms inside a world-body geom at ``q``."""
    import mujoco

    d.qpos[:] = q
    d.qvel[:] = 0
    mujoco.mj_forward(m, d)
    out: dict[tuple[int, int], float] = {}
    for c in d.contact[: d.ncon]:
        g1, g2 = int(c.geom1), int(c.geom2)
        b1, b2 = int(m.geom_bodyid[g1]), int(m.geom_bodyid[g2])
        if b2 == 0:
            g1, g2, b1, b2 = g2, g1, b2, b1
        if b1 != 0 or int(m.body_weldid[b2]) == 0:
            continue
        depth = -float(c.dist)
        if depth > out.get((g1, g2), 0.0):
            out[(g1, g2)] = depth
    return out


def check_scene_floor(scene: Path, cfg: CheckConfig) -> list[CheckResult]:
    """The rule on one ``scene.xml`` (see the module doc)."""
    import mujoco

    try:
        with capture_warnings():
            m = mujoco.MjModel.from_xml_path(str(scene))
    except Exception as e:  # noqa: BLE001
        return [
            CheckResult(
                NAME,
                FAIL,
                f"{scene.name} does not compile in MuJoCo: {str(e).strip()}",
                subject=scene.name,
            )
        ]
    if not any(int(m.geom_bodyid[g]) == 0 for g in range(m.ngeom)):
        return [CheckResult(NAME, SKIP, f"{scene.name} has no floor (no geom in the worldbody)")]
    tol = cfg.tolerances.penetration
    d = mujoco.MjData(m)
    poses = scene_poses(m)
    out: list[CheckResult] = []
    with capture_warnings():
        for subject, where, q in poses:
            deep = {k: v for k, v in floor_contacts(m, d, q).items() if v > tol}
            if not deep:
                continue
            (gw, gm), depth = max(deep.items(), key=lambda kv: kv[1])
            out.append(
                CheckResult(
                    NAME,
                    FAIL,
                    f"{scene.name}, {where}: {geom_label(m, gm)} is {depth * 1000:.1f} mm into "
                    f"{geom_label(m, gw)} (> {tol * 1000:.2f} mm): the part cannot reach this "
                    "pose standing on the floor; lower the floor under the lowest point over "
                    "the joints' range (re-export)",
                    subject=subject or scene.name,
                    details={"pose": where, "depth": depth, "pairs": len(deep)},
                )
            )
    if out:
        return out
    return [
        CheckResult(
            NAME,
            PASS,
            f"{scene.name}: the floor is clear of the model at {len(poses)} poses "
            "(rest, limits, limit corners)",
            details={"poses": len(poses)},
        )
    ]
