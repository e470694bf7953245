"""An asset folder with both model.urdf and model.xml: do the two files describe one object?

Compared on the two compiled MuJoCo models (so both are read the same way): movable joints
(names, types, ranges), joint axes and anchors in the root link's frame, link frames at seeded
random joint values, and link masses. Frames are taken relative to the root link because an
MJCF may place the whole object anywhere in its world.
"""

from __future__ import annotations

import math

import numpy as np

from sim_checks.config import CheckConfig
from sim_checks.model_info import ModelInfo
from sim_checks.report import FAIL, PASS, SKIP, WARN, CheckResult

NAME = "consistency.urdf_mjcf"


def _root(m) -> int:
    return next((b for b in range(1, m.nbody) if m.body_parentid[b] == 0), 0)


def _joint_table(m):
    import mujoco

    from sim_checks.mujoco_model import movable_joints

    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    r = _root(m)
    R0, p0 = d.xmat[r].reshape(3, 3), d.xpos[r]
    out = {}
    for j in movable_joints(m):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)
        out[name] = {
            "type": int(m.jnt_type[j]),
            "limited": bool(m.jnt_limited[j]),
            "range": m.jnt_range[j].copy(),
            "axis": R0.T @ d.xaxis[j],
            "anchor": R0.T @ (d.xanchor[j] - p0),
        }
    return out


def check_consistency(urdf_info: ModelInfo, m_urdf, m_mjcf, cfg: CheckConfig) -> list[CheckResult]:
    import mujoco

    from sim_checks.mujoco_model import fk_frames
    from sim_checks.urdf_checks import fk_samples

    if m_urdf is None or m_mjcf is None:
        return [CheckResult(NAME, SKIP, "one of the two models did not compile in MuJoCo")]
    tol = cfg.tolerances
    bad: list[CheckResult] = []
    ju, jm = _joint_table(m_urdf), _joint_table(m_mjcf)
    for name in sorted(set(ju) ^ set(jm)):
        where = "model.urdf" if name in ju else "model.xml"
        bad.append(
            CheckResult(NAME, FAIL, f"movable joint {name!r} is only in {where}", subject=name)
        )
    for name in sorted(set(ju) & set(jm)):
        a, b = ju[name], jm[name]
        if a["type"] != b["type"] or a["limited"] != b["limited"]:
            bad.append(
                CheckResult(
                    NAME,
                    FAIL,
                    f"joint {name!r}: type/limited differ between model.urdf and model.xml",
                    subject=name,
                )
            )
            continue
        if a["limited"] and np.max(np.abs(a["range"] - b["range"])) > 1e-6:
            bad.append(
                CheckResult(
                    NAME,
                    FAIL,
                    f"joint {name!r}: range {a['range'].tolist()} in model.urdf, "
                    f"{b['range'].tolist()} in model.xml",
                    subject=name,
                )
            )
        ang = math.degrees(math.acos(float(np.clip(np.dot(a["axis"], b["axis"]), -1, 1))))
        if ang > 1e-3:
            bad.append(
                CheckResult(
                    NAME,
                    FAIL,
                    f"joint {name!r}: axes differ by {ang:.3g} deg (root frame)",
                    subject=name,
                )
            )
        if int(a["type"]) == int(mujoco.mjtJoint.mjJNT_HINGE):
            # the pivot line must agree; the anchor may slide along the axis
            dv = a["anchor"] - b["anchor"]
            off = float(np.linalg.norm(dv - np.dot(dv, a["axis"]) * a["axis"]))
            if off > 1e-6:
                bad.append(
                    CheckResult(
                        NAME,
                        FAIL,
                        f"joint {name!r}: pivot lines are {off * 1000:.3g} mm apart",
                        subject=name,
                    )
                )
    links = [lk.name for lk in urdf_info.links]
    mj_bodies = {
        mujoco.mj_id2name(m_mjcf, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(m_mjcf.nbody)
    }
    shared = [ln for ln in links if ln in mj_bodies]
    missing = [ln for ln in links if ln not in mj_bodies]
    samples = fk_samples(urdf_info, cfg.fk_samples, cfg.seed + 1)
    if _root_name(m_urdf) != _root_name(m_mjcf):
        bad.append(
            CheckResult(
                NAME,
                WARN,
                f"root bodies differ ({_root_name(m_urdf)!r} vs {_root_name(m_mjcf)!r}); "
                "link frames not compared",
            )
        )
    else:
        fu, fm = fk_frames(m_urdf, samples, shared), fk_frames(m_mjcf, samples, shared)
        worst = (0.0, "", -1)
        for k, (a, b) in enumerate(zip(fu, fm)):
            for ln in a:
                if ln in b:
                    err = max(
                        float(np.linalg.norm(a[ln][:3, 3] - b[ln][:3, 3])),
                        float(np.linalg.norm(a[ln][:3, :3] - b[ln][:3, :3])),
                    )
                    if err > worst[0]:
                        worst = (err, ln, k)
        if worst[0] > tol.fk:
            bad.append(
                CheckResult(
                    NAME,
                    FAIL,
                    f"link {worst[1]!r}: model.urdf and model.xml frames differ by "
                    f"{worst[0]:.3g} (> {tol.fk:g}) at {samples[worst[2]]}",
                    subject=worst[1],
                    details={"max_error": worst[0]},
                )
            )
    for ln in shared:
        bu = mujoco.mj_name2id(m_urdf, mujoco.mjtObj.mjOBJ_BODY, ln)
        bm = mujoco.mj_name2id(m_mjcf, mujoco.mjtObj.mjOBJ_BODY, ln)
        mu, mm = float(m_urdf.body_mass[bu]), float(m_mjcf.body_mass[bm])
        if abs(mu - mm) > tol.match_rel * max(mu, mm, 1e-12):
            bad.append(
                CheckResult(
                    NAME,
                    FAIL,
                    f"link {ln!r}: mass {mu:.6g} kg in model.urdf, {mm:.6g} kg in model.xml",
                    subject=ln,
                )
            )
    if missing:
        bad.append(
            CheckResult(
                NAME,
                WARN,
                f"links {missing} of model.urdf have no body in model.xml",
                subject=",".join(missing),
            )
        )
    return bad or [
        CheckResult(
            NAME,
            PASS,
            f"model.urdf and model.xml agree: {len(ju)} joints, {len(shared)} link frames "
            f"over {len(samples)} poses, masses",
        )
    ]


def _root_name(m) -> str:
    import mujoco

    return mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, _root(m)) or ""
