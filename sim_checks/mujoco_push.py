"""The push a joint gets in the MuJoCo limit checks: the force sized from the joint's own inertia,
how far MuJoCo's soft limit lets it pass, and all pushes of a model run as one batch of rollouts.
"""

from __future__ import annotations

import math

import numpy as np

# The hold push: a joint starts a little short of its limit at PUSH_SPEED toward it and is
# pressed on by a constant force, PUSH_ACCEL times its effective inertia plus what friction
# loss, damping and springs take; the steady dent into MuJoCo's soft limit is then about
# PUSH_ACCEL * timeconst^2 (~ 4 mm / mrad).
PUSH_SPEED = {"hinge": 1.0, "slide": 0.25}  # rad/s, m/s
PUSH_ACCEL = {"hinge": 10.0, "slide": 5.0}  # rad/s^2, m/s^2


def _joint_mass(m, d, dof: int) -> float:
    """Effective inertia of one dof, 1 / (M^-1)_ii (armature included): what a force on that
    dof alone accelerates, with every other dof free to move. In a chain it is far below the
    diagonal M_ii, and forces sized from M_ii whip the links beyond it. d must be forwarded."""
    import mujoco

    e = np.zeros((1, m.nv))
    e[0, dof] = 1.0
    x = np.zeros((1, m.nv))
    mujoco.mj_solveM(m, d, x, e)
    return 1.0 / max(float(x[0, dof]), 1e-300)


def _rigid_mass(m, d, dof: int) -> float:
    """M_ii: the inertia of everything the dof moves, held rigid. d must be forwarded."""
    import mujoco

    e = np.zeros(m.nv)
    e[dof] = 1.0
    col = np.zeros(m.nv)
    mujoco.mj_mulM(m, d, col, e)  # MuJoCo 4 has no dense qM; M e_i is the i-th column
    return float(col[dof])


def joint_kind(m, j: int) -> str:
    import mujoco

    return "hinge" if int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE) else "slide"


def _passive_load(m, j: int, speed: float) -> float:
    """Force needed to keep moving at `speed` against friction loss, damping and the spring."""
    dof = m.jnt_dofadr[j]
    spring = float(m.jnt_stiffness[j]) * (
        abs(m.jnt_range[j, 1] - m.jnt_range[j, 0]) + abs(m.qpos_spring[m.jnt_qposadr[j]])
    )
    return (
        1.5 * float(m.dof_frictionloss[dof])
        + 1.2 * float(m.dof_damping[dof]) * speed
        + 1.5 * spring
    )


def push_force(m, d, j: int, travel: float) -> tuple[float, float]:
    """(force, seconds): a constant generalized force that moves joint j over `travel` in about
    `seconds`, from the joint's inertia alone (no damping or spring scaling: those can be
    orders of magnitude above what the model's own actuators deliver); d must be forwarded.
    Scales the random forces of the stability run on unactuated joints."""
    vcap = PUSH_SPEED[joint_kind(m, j)]
    t = max(0.5, 2.0 * travel / vcap)
    acc = 2.0 * travel / t**2
    mii = _joint_mass(m, d, m.jnt_dofadr[j])
    return 1.5 * mii * acc, t


def soft_limit_dent(m, j: int, speed: float, accel: float) -> float:
    """How far past its limit joint j goes when it hits the limit at `speed` and is then
    pushed on with `accel` (per unit joint inertia), from the limit's own solref/solimp.

    MuJoCo's limit is a soft constraint: past the limit by r the joint obeys
    r'' = (1 - d) a0 - d (b r' + k r), with impedance d from solimp and stiffness k, damping b
    from solref (``timeconst, dampratio`` or, negative, ``-stiffness, -damping``). That
    equation is integrated here (the softest impedance, dmin), plus one time step of travel
    (the limit engages only at the step after it is crossed)."""
    tc, dr = (float(x) for x in m.jnt_solref[j][:2])
    dmin, dmax = (float(np.clip(x, 1e-4, 0.9999)) for x in m.jnt_solimp[j][:2])
    dt = float(m.opt.timestep)
    if tc > 0:
        tc = max(tc, 2.0 * dt)  # MuJoCo's refsafe: time constants below 2 steps are raised
        k = 1.0 / (dmax**2 * tc**2 * dr**2)
        b = 2.0 / (dmax * tc)
    else:
        k, b = -tc / dmax**2, -dr / dmax
    imp = min(dmin, dmax)
    h = min(dt, 0.05 / max(math.sqrt(max(imp * k, 1e-12)), 1e-6), 1e-3)
    r, v, peak = 0.0, float(speed), 0.0
    for _ in range(int(2.0 / h)):
        a = (1.0 - imp) * accel - imp * (b * v + k * r)
        v += h * a
        r += h * v
        peak = max(peak, r)
        if v <= 0 and r < peak:
            break
    return peak + speed * dt + float(m.jnt_margin[j])


HOLD_SECONDS = 0.3  # how long a joint is pressed into its limit after the impact
# The dent estimate is for the pushed dof alone; the links beyond it arrive a little later
# and press on (a chain's whip): allow twice the estimate.
SOFTNESS_MARGIN = 2.0
ROLLOUT_DOUBLES = 20_000_000  # states kept in memory per batch of pushes (160 MB)
# Pushes simulated per model: every (joint, side) up to this many, an evenly spaced sample
# beyond (a step of a 300-link chain costs MuJoCo milliseconds: the mass matrix of a deep
# tree); the kinematic reach sweep always covers every joint.
MAX_PUSHES = 120


MIN_PUSHES = 12


def push_budget(m) -> int:
    """MAX_PUSHES, shrunk with the square of the body count beyond 60 bodies: a step's cost
    grows with bodies x depth (the mass matrix of a chain), so the pushes of a deep tree cost
    about the same in all (at least MIN_PUSHES: 12 of a 300-link chain's 598)."""
    return max(MIN_PUSHES, int(MAX_PUSHES * min(1.0, (60.0 / max(m.nbody, 1)) ** 2)))


def push_all(
    m, pushes: list[tuple[int, float, float]], q0: np.ndarray, coupled: bool = True
) -> list[dict]:
    """Each push (joint j, sign -1 lower / +1 upper, gap): j, others at rest, starts `gap`
    short of its limit moving toward it at the push speed, and a constant force of
    PUSH_ACCEL times its inertia (plus friction, damping and spring loads) presses
    it on for HOLD_SECONDS (the force is sized from the inertia of what it carries held
    rigid; the dent allowance from the effective inertia). All pushes run as one batch of MuJoCo rollouts (in C, on every
    core). Per push: final value, largest overshoot past the limit, finite, force and
    effective inertia."""
    import os

    import mujoco
    from mujoco import rollout

    from sim_checks.mujoco_coupling import coupled_pose, coupling_groups, coupling_load, couplings

    cpl = couplings(m) if coupled else []
    groups = coupling_groups(m) if cpl else {}
    d = mujoco.MjData(m)
    spec = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
    nstate = mujoco.mj_stateSize(m, spec)
    qpos_at = 1  # FULLPHYSICS starts with time, then qpos
    init = np.zeros((len(pushes), nstate))
    ctrl = np.zeros((len(pushes), 1, m.nv))
    info = []
    for i, (j, sign, gap) in enumerate(pushes):
        kind = joint_kind(m, j)
        adr, dof = m.jnt_qposadr[j], m.jnt_dofadr[j]
        target = float(m.jnt_range[j, 0 if sign < 0 else 1])
        mujoco.mj_resetData(m, d)
        d.qpos[:] = q0
        d.qpos[adr] = target - sign * gap
        group = groups.get(j, [j])
        if len(group) > 1:
            d.qpos[:] = coupled_pose(m, d.qpos, j, cpl)
        mujoco.mj_forward(m, d)
        vcap = PUSH_SPEED[kind]
        dofs = [int(m.jnt_dofadr[k]) for k in group]
        mii = sum(_joint_mass(m, d, k) for k in dofs)
        # sized from the effective inertia, at most a few times over (the geometric mean
        # with the rigid inertia): a long chain's far links flex away first, so the effective
        # inertia alone stalls it, and the rigid one whips the links beyond
        rigid = max(sum(_rigid_mass(m, d, k) for k in dofs), mii)
        load = sum(_passive_load(m, k, vcap) for k in group)
        if len(group) > 1:
            load += coupling_load(m, group, cpl, vcap)
        fmax = math.sqrt(rigid * mii) * PUSH_ACCEL[kind] + load
        d.qvel[dof] = sign * vcap
        mujoco.mj_getState(m, d, init[i], spec)
        ctrl[i, 0, dof] = sign * fmax
        info.append((adr, sign, target, fmax, mii, gap / vcap))
    nstep = math.ceil((max(t for *_, t in info) + HOLD_SECONDS) / m.opt.timestep)
    per_batch = max(1, ROLLOUT_DOUBLES // max(1, nstep * nstate))
    threads = [mujoco.MjData(m) for _ in range(max(1, min(4, os.cpu_count() or 1)))]
    out = []
    for b0 in range(0, len(pushes), per_batch):
        states, _ = rollout.rollout(
            m,
            threads,
            init[b0 : b0 + per_batch],
            ctrl[b0 : b0 + per_batch],
            control_spec=int(mujoco.mjtState.mjSTATE_QFRC_APPLIED),
            nstep=nstep,
        )
        for k, (adr, sign, target, fmax, mii, _) in enumerate(info[b0 : b0 + per_batch]):
            q = states[k, :, qpos_at + adr]
            finite = bool(np.all(np.isfinite(q)))
            past = sign * (q[np.isfinite(q)] - target)
            best = float(past.max(initial=-np.inf))  # closest approach (> 0: past the limit)
            out.append(
                {
                    "final": float(q[-1]) if finite else float("nan"),
                    "closest": target + sign * best,
                    "overshoot": max(0.0, best),
                    "short": max(0.0, -best),
                    "finite": finite,
                    "targets": target,
                    "fmax": fmax,
                    "mii": mii,
                }
            )
    return out
