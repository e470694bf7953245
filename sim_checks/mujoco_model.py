"""Helpers on a MuJoCo model that every MuJoCo rule module shares: warning capture, names and
labels of elements, the movable joints and the rest pose, link frames for FK comparisons.

This module imports none of the rule modules (``mujoco_checks``, ``mujoco_contacts``,
``mujoco_reach``, ``mujoco_stability``), so they can all import it without a cycle.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np


@contextlib.contextmanager
def capture_warnings() -> Iterator[list[str]]:
    """Collect mju_warning messages (compile and step) instead of letting MuJoCo print them."""
    import mujoco

    msgs: list[str] = []
    prev = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda m: msgs.append(str(m).strip()))
    try:
        yield msgs
    finally:
        mujoco.set_mju_user_warning(prev)


def element_name(m, obj: str, i: int) -> str:
    import mujoco

    kind = {
        "body": mujoco.mjtObj.mjOBJ_BODY,
        "geom": mujoco.mjtObj.mjOBJ_GEOM,
        "joint": mujoco.mjtObj.mjOBJ_JOINT,
    }[obj]
    n = mujoco.mj_id2name(m, kind, i)
    return n if n else f"{obj}#{i}"


def geom_label(m, g: int) -> str:
    gn = element_name(m, "geom", g)
    body = element_name(m, "body", int(m.geom_bodyid[g]))
    return f"{gn} of body {body!r}" if gn.startswith("geom#") else f"geom {gn!r} of body {body!r}"


def movable_joints(m) -> list[int]:
    import mujoco

    kinds = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    return [j for j in range(m.njnt) if int(m.jnt_type[j]) in kinds]


def rest_qpos(m) -> np.ndarray:
    """qpos0 with every limited joint clipped into its range."""
    q = m.qpos0.copy()
    for j in movable_joints(m):
        if m.jnt_limited[j]:
            a = m.jnt_qposadr[j]
            q[a] = np.clip(q[a], m.jnt_range[j, 0], m.jnt_range[j, 1])
    return q


def fk_frames(
    m, samples: list[dict[str, float]], links: list[str], root: str | None = None
) -> list[dict[str, np.ndarray]]:
    """Link frames relative to the root link, one dict per joint sample. [4, 4] each.

    root: the root link's name; a URDF root link named ``world`` is MuJoCo's world body.
    Default: the first body below the world."""
    import mujoco

    d = mujoco.MjData(m)
    bodies = {ln: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, ln) for ln in links}
    rid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, root) if root else -1
    root_id = (
        rid if rid >= 0 else next((b for b in range(1, m.nbody) if m.body_parentid[b] == 0), 0)
    )
    out = []
    for s in samples:
        d.qpos[:] = m.qpos0
        for jn, q in s.items():
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, jn)
            if jid >= 0:
                d.qpos[m.jnt_qposadr[jid]] = q
        mujoco.mj_kinematics(m, d)
        T_root = body_pose(d.xpos[root_id], d.xmat[root_id])
        inv = np.linalg.inv(T_root)
        out.append(
            {ln: inv @ body_pose(d.xpos[b], d.xmat[b]) for ln, b in bodies.items() if b >= 0}
        )
    return out


def body_pose(p, xmat) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.asarray(xmat).reshape(3, 3)
    T[:3, 3] = p
    return T
