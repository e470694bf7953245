"""``mujoco.rest_drift``: each passive joint, left at rest under gravity, stays there.

A real drawer or door stays where it is left; a fitted axis that tilts a fraction of a degree
makes a frictionless part slide or swing off on its own. The model starts at rest (limited
joints clipped into range, zero velocity), gravity on, for ``DRIFT_SECONDS``; actuated joints
are held where they are (what a controller does with them is its business) and only hinge and
slide joints no actuator drives are judged, those below a free or ball joint excepted (a
floating base falls). A joint fails when it moves more than ``rest_drift`` (slide, m) or
``rest_drift_angle`` (hinge, rad) from its rest value. A house rule: a pendulum or a cart-pole
swings by design (warns; fails under ``--strict``, as our exports are checked).
"""

from __future__ import annotations

import numpy as np

from sim_checks.config import CheckConfig
from sim_checks.mujoco_model import element_name, movable_joints, rest_qpos
from sim_checks.report import PASS, SKIP, CheckResult

NAME = "mujoco.rest_drift"
DRIFT_SECONDS = 2.0


def actuated_joints(m) -> set[int]:
    import mujoco

    out = set()
    for a in range(m.nu):
        if int(m.actuator_trntype[a]) in (
            int(mujoco.mjtTrn.mjTRN_JOINT),
            int(mujoco.mjtTrn.mjTRN_JOINTINPARENT),
        ):
            out.add(int(m.actuator_trnid[a, 0]))
    return out


def _below_floating(m, j: int) -> bool:
    import mujoco

    b = int(m.jnt_bodyid[j])
    kinds = (int(mujoco.mjtJoint.mjJNT_FREE), int(mujoco.mjtJoint.mjJNT_BALL))
    while b > 0:
        for k in range(int(m.body_jntadr[b]), int(m.body_jntadr[b]) + int(m.body_jntnum[b])):
            if int(m.jnt_type[k]) in kinds:
                return True
        b = int(m.body_parentid[b])
    return False


def rest_drift(
    m, seconds: float = DRIFT_SECONDS, limits=None
) -> tuple[dict[int, float], list[int]]:
    """{joint: largest |q - q_rest|} of the judged joints over ``seconds`` at rest under gravity,
    and the joints left out (actuated, or below a floating joint). ``limits`` (joint -> drift
    allowed): the run stops early once every judged joint is past its limit."""
    import mujoco

    act = actuated_joints(m)
    judged = [j for j in movable_joints(m) if j not in act and not _below_floating(m, j)]
    held = [j for j in range(m.njnt) if j in act or _below_floating(m, j)]
    d = mujoco.MjData(m)
    q0 = rest_qpos(m)
    d.qpos[:] = q0
    d.ctrl[:] = 0
    mujoco.mj_forward(m, d)
    held_q = [(int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j]), _width(m, j)) for j in held]
    adr = np.array([int(m.jnt_qposadr[j]) for j in judged], int)
    worst = np.zeros(len(judged))
    stop = np.array([limits(j) for j in judged]) if limits is not None else None
    for _ in range(max(1, int(round(seconds / m.opt.timestep)))):
        mujoco.mj_step(m, d)
        for qa, va, (nq, nv) in held_q:
            d.qpos[qa : qa + nq] = q0[qa : qa + nq]
            d.qvel[va : va + nv] = 0
        if len(adr):
            worst = np.maximum(worst, np.abs(d.qpos[adr] - q0[adr]))
        if not np.all(np.isfinite(d.qpos)):
            worst[:] = np.inf
            break
        if stop is not None and len(adr) and np.all(worst > stop):
            break  # every judged joint already fails: the rest of the run decides nothing
    return {j: float(w) for j, w in zip(judged, worst)}, [j for j in held if j in act]


def _width(m, j: int) -> tuple[int, int]:
    import mujoco

    t = int(m.jnt_type[j])
    if t == int(mujoco.mjtJoint.mjJNT_FREE):
        return 7, 6
    if t == int(mujoco.mjtJoint.mjJNT_BALL):
        return 4, 3
    return 1, 1


# A URDF cannot set how soft MuJoCo makes its joint friction: its import uses MuJoCo's
# defaults, under which a friction that holds a heavy lever still lets it creep (about 1 ms
# times its free acceleration). The URDF is judged with the stiffer friction softness our
# MJCF exports write (exporters.mjcf.FRICTION_SOLREF / FRICTION_SOLIMP): whether its friction
# holds the part, not how MuJoCo's importer regularizes it.
URDF_FRICTION_SOLREF = (0.004, 1.0)
URDF_FRICTION_SOLIMP = (0.99, 0.99)


def check_rest_drift(m, cfg: CheckConfig, urdf: bool = False) -> list[CheckResult]:
    import mujoco

    if urdf and m.nv:
        saved = (m.dof_solref.copy(), m.dof_solimp.copy())
        try:
            m.dof_solref[:] = [max(URDF_FRICTION_SOLREF[0], 2 * m.opt.timestep), 1.0]
            m.dof_solimp[:, :2] = URDF_FRICTION_SOLIMP
            return check_rest_drift(m, cfg)
        finally:
            m.dof_solref[:], m.dof_solimp[:] = saved

    if (
        m.opt.gravity is None
        or float(np.linalg.norm(m.opt.gravity)) == 0
        or (m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_GRAVITY))
    ):
        return [CheckResult(NAME, SKIP, "gravity is off in the model")]
    tol = cfg.tolerances

    def allowed(j: int) -> float:
        hinge = int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE)
        return tol.rest_drift_angle if hinge else tol.rest_drift

    drift, actuated = rest_drift(m, limits=allowed)
    if not drift:
        return [CheckResult(NAME, SKIP, "no passive hinge/slide joint to judge")]
    out = []
    for j, w in drift.items():
        hinge = int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE)
        limit = allowed(j)
        if w <= limit:
            continue
        jn = element_name(m, "joint", j)
        dof = int(m.jnt_dofadr[j])
        amount = f"{np.degrees(w):.2f} deg" if hinge else f"{w * 1000:.1f} mm"
        cap = f"{np.degrees(limit):.2f} deg" if hinge else f"{limit * 1000:.1f} mm"
        out.append(
            CheckResult(
                NAME,
                cfg.opinion,
                f"joint {jn!r} left at rest moves {amount} within {DRIFT_SECONDS:g} s under gravity "
                f"(> {cap}; frictionloss {float(m.dof_frictionloss[dof]):.3g}): give it the "
                "friction that holds its part (a real drawer or door stays where it is left)",
                subject=jn,
                details={"drift": w, "frictionloss": float(m.dof_frictionloss[dof])},
            )
        )
    if out:
        return out
    worst = max(drift.values())
    return [
        CheckResult(
            NAME,
            PASS,
            f"{len(drift)} passive joints stay at rest under gravity for {DRIFT_SECONDS:g} s "
            f"(largest drift {worst:.2g})",
            details={
                "drift": {element_name(m, "joint", j): w for j, w in drift.items()},
                "actuated_held": [element_name(m, "joint", j) for j in actuated],
            },
        )
    ]
