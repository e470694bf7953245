"""MuJoCo dynamics: limits reachable and respected under a push; a seeded random-actuation run
that stays stable (MuJoCo hides divergence by NaN autoreset, so ``data.warning`` is read)."""

from __future__ import annotations

import math

import numpy as np

from sim_checks.config import CheckConfig
from sim_checks.mujoco_model import element_name, geom_label, movable_joints, rest_qpos
from sim_checks.report import FAIL, PASS, SKIP, CheckResult

# The hold push: a joint starts a little short of its limit at PUSH_SPEED toward it and is
# pressed on by a constant force, PUSH_ACCEL times its effective inertia plus what friction
# loss, damping and springs take; the steady dent into MuJoCo's soft limit is then about
# PUSH_ACCEL * timeconst^2 (~ 4 mm / mrad).
PUSH_SPEED = {"hinge": 1.0, "slide": 0.25}  # rad/s, m/s
PUSH_ACCEL = {"hinge": 10.0, "slide": 5.0}  # rad/s^2, m/s^2
PASSIVE_SECONDS = 1.0  # unactuated tail of the stability run, where energy must not grow
NOISE_HOLD_SECONDS = 0.1  # the random forces change this often (piecewise constant)
NOISE_GAIN = 3.0  # random forces up to 3x the push force: enough to bang joints into their limits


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


def _kind(m, j: int) -> str:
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
    vcap = PUSH_SPEED[_kind(m, j)]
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


def push_all(m, pushes: list[tuple[int, float, float]], q0: np.ndarray) -> list[dict]:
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

    d = mujoco.MjData(m)
    spec = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
    nstate = mujoco.mj_stateSize(m, spec)
    qpos_at = 1  # FULLPHYSICS starts with time, then qpos
    init = np.zeros((len(pushes), nstate))
    ctrl = np.zeros((len(pushes), 1, m.nv))
    info = []
    for i, (j, sign, gap) in enumerate(pushes):
        kind = _kind(m, j)
        adr, dof = m.jnt_qposadr[j], m.jnt_dofadr[j]
        target = float(m.jnt_range[j, 0 if sign < 0 else 1])
        mujoco.mj_resetData(m, d)
        d.qpos[:] = q0
        d.qpos[adr] = target - sign * gap
        mujoco.mj_forward(m, d)
        vcap = PUSH_SPEED[kind]
        mii = _joint_mass(m, d, dof)
        # sized from the effective inertia, at most a few times over (the geometric mean
        # with the rigid inertia): a long chain's far links flex away first, so the effective
        # inertia alone stalls it, and the rigid one whips the links beyond
        rigid = max(_rigid_mass(m, d, dof), mii)
        fmax = math.sqrt(rigid * mii) * PUSH_ACCEL[kind] + _passive_load(m, j, vcap)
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


SWEEP_STEP = {"hinge": 0.05, "slide": 0.005}  # rad, m between the poses of a sweep
SWEEP_MAX_POSES = 40


def _subtree(m, body: int) -> np.ndarray:
    """[nbody] bool: the bodies a joint of `body` moves (the body and its descendants)."""
    # MuJoCo numbers bodies depth first: a parent always comes before its children
    inside = np.zeros(m.nbody, dtype=bool)
    inside[body] = True
    parent = m.body_parentid
    for b in range(body + 1, m.nbody):
        inside[b] = inside[parent[b]]
    return inside


def sweep_blocked(m, d, j: int, sign: float, q0: np.ndarray, tol: float, rest: dict):
    """Move joint j from rest toward its limit pose by pose (others at rest); the first pose
    where a part it moves overlaps a part it does not move by more than `tol` beyond their
    overlap at rest: (q, geom1, geom2, depth), or None. Contacts from MuJoCo's pipeline."""
    from sim_checks.mujoco_contacts import contact_depths

    adr = m.jnt_qposadr[j]
    target = m.jnt_range[j, 0 if sign < 0 else 1]
    start = float(np.clip(q0[adr], *m.jnt_range[j]))
    n = int(min(SWEEP_MAX_POSES, max(1, math.ceil(abs(target - start) / SWEEP_STEP[_kind(m, j)]))))
    moved = _subtree(m, int(m.jnt_bodyid[j]))
    q = q0.copy()
    for k in range(1, n + 1):
        q[adr] = start + (target - start) * k / n
        own, _ = contact_depths(m, d, q)
        for (g1, g2), depth in sorted(own.items(), key=lambda kv: -kv[1]):
            b1, b2 = int(m.geom_bodyid[g1]), int(m.geom_bodyid[g2])
            if moved[b1] != moved[b2] and depth > tol and depth > rest.get((g1, g2), 0.0) + tol:
                return float(q[adr]), g1, g2, depth
    return None


def check_reachability(m, cfg: CheckConfig, urdf: bool = False) -> list[CheckResult]:
    """Can each limited joint reach both limits, and does each limit hold?

    Reach: the joint is swept from rest to each limit (others at rest) and must not run into
    another part of its own model deeper than the penetration tolerance (MuJoCo's contacts;
    the floor and free objects are environment). Hold: gravity, contacts, actuators and
    equality constraints off (a position servo, a mocap weld or a coupling would hold the
    joint: that is the controller's business, not the joint's), each joint (others at rest)
    hits each limit at the push speed and is pressed on by a constant force; it must stay
    there and pass the limit by no more than the limit's own softness allows."""
    import mujoco

    from sim_checks.mujoco_contacts import (
        contact_depths,
        contacts_disabled,
        motion_pair_status,
        world_weld_reason,
    )

    tol = cfg.tolerances
    name = "mujoco.reachability"
    limited = [j for j in movable_joints(m) if m.jnt_limited[j]]
    if not limited:
        return [CheckResult(name, SKIP, "no limited hinge/slide joints")]
    d = mujoco.MjData(m)
    q0 = rest_qpos(m)
    out: list[CheckResult] = []
    blocked: set[tuple[int, str]] = set()
    if not contacts_disabled(m):
        rest, _ = contact_depths(m, d, q0)
        for j in limited:
            for side, sign in (("lower", -1.0), ("upper", 1.0)):
                hit = sweep_blocked(m, d, j, sign, q0, tol.penetration, rest)
                if hit is None:
                    continue
                q, g1, g2, depth = hit
                jn = element_name(m, "joint", j)
                target = float(m.jnt_range[j, 0 if sign < 0 else 1])
                blocked.add((j, side))
                status = motion_pair_status(m, (g1, g2), cfg, urdf)
                weld = world_weld_reason(m, (g1, g2), urdf) if status != FAIL else ""
                out.append(
                    CheckResult(
                        name,
                        status,
                        f"joint {jn!r}: moving toward its {side} limit {target:g} it stopped at "
                        f"{q:.4g}, blocked by contact {geom_label(m, g1)} / {geom_label(m, g2)} "
                        f"({depth * 1000:.2f} mm deep)" + (f"; {weld}" if weld else ""),
                        subject=jn,
                        details={
                            "target": target,
                            "blocked_at": q,
                            "depth": depth,
                            "contacts": [geom_label(m, g1), geom_label(m, g2)],
                        },
                    )
                )
    saved = (m.opt.gravity.copy(), int(m.opt.disableflags))
    m.opt.gravity[:] = 0
    m.opt.disableflags |= (
        int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
        | int(mujoco.mjtDisableBit.mjDSBL_EQUALITY)
        | int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    )
    summary = []
    try:
        rng = np.array([m.jnt_range[j, 1] - m.jnt_range[j, 0] for j in limited])
        reach_tol = np.maximum(tol.reach_abs, tol.reach_frac * rng) + np.array(
            [float(m.jnt_margin[j]) for j in limited]
        )
        todo = [
            (i, j, side, sign)
            for side, sign in (("lower", -1.0), ("upper", 1.0))
            for i, j in enumerate(limited)
            if (j, side) not in blocked
        ]
        n_all = len(todo)
        budget = push_budget(m)
        if n_all > budget:
            todo = [todo[k] for k in np.linspace(0, n_all - 1, budget).round().astype(int)]
        # start 3 reach tolerances short of the limit, so a joint something holds back is
        # seen to stop short; at most half the range, and at most 0.1 s of travel at the push
        # speed, so a long slide does not gather speed before it hits its limit
        pushes = [
            (j, sign, min(3.0 * reach_tol[i], 0.5 * rng[i], 0.1 * PUSH_SPEED[_kind(m, j)]))
            for i, j, _, sign in todo
        ]
        results = push_all(m, pushes, q0) if pushes else []
        for (i, j, side, _), (_, _, gap), r in zip(todo, pushes, results):
            kind = _kind(m, j)
            accel = r["fmax"] / max(r["mii"], 1e-12)
            impact = math.sqrt(PUSH_SPEED[kind] ** 2 + 2.0 * accel * gap)
            over_tol = max(
                tol.overshoot_abs,
                tol.overshoot_frac * rng[i],
                SOFTNESS_MARGIN * soft_limit_dent(m, j, impact, accel),
            )
            verdict = _judge_push(m, d, j, side, r, reach_tol[i], over_tol, name)
            if verdict is None:
                summary.append(
                    {
                        "joint": element_name(m, "joint", j),
                        "side": side,
                        "target": float(r["targets"]),
                        "final": float(r["final"]),
                        "overshoot": float(r["overshoot"]),
                        "reach_tol": float(reach_tol[i]),
                        "overshoot_tol": float(over_tol),
                    }
                )
            else:
                out.append(verdict)
    finally:
        m.opt.gravity[:] = saved[0]
        m.opt.disableflags = saved[1]
    sampled = (
        f" (limits held: {len(summary)} of {2 * len(limited)} pushes, evenly spaced)"
        if 2 * len(limited) > push_budget(m)
        else ""
    )
    return out or [
        CheckResult(
            name,
            PASS,
            f"{len(limited)} joints reach both limits unobstructed and stay within them{sampled}",
            details={"pushes": summary, "pushes_total": 2 * len(limited)},
        )
    ]


def _judge_push(m, d, j, side, r, reach_tol, over_tol, name) -> CheckResult | None:
    jn = element_name(m, "joint", j)
    target, q, overshoot = float(r["targets"]), float(r["final"]), float(r["overshoot"])
    det = {
        "target": target,
        "final": q,
        "overshoot": overshoot,
        "max_force": float(r["fmax"]),
        "reach_tol": float(reach_tol),
        "overshoot_tol": float(over_tol),
    }
    if not r["finite"] or not math.isfinite(q):
        return CheckResult(
            name,
            FAIL,
            f"joint {jn!r}: state became non-finite while pushed to its {side} limit",
            subject=jn,
            details=det,
        )
    if overshoot > over_tol:
        return CheckResult(
            name,
            FAIL,
            f"joint {jn!r}: pushed toward its {side} limit {target:g} it passed it by "
            f"{overshoot:.4g} (> {over_tol:.3g}, the limit's softness included); the limit "
            "does not hold",
            subject=jn,
            details=det,
        )
    if r["short"] > reach_tol:  # never got there (past it is the overshoot's business)
        return CheckResult(
            name,
            FAIL,
            f"joint {jn!r}: pushed toward its {side} limit {target:g} with contacts off it "
            f"got no closer than {r['closest']:.4g} ({r['short']:.3g} short, tol "
            f"{reach_tol:.3g}); a tendon, a spring or friction holds it",
            subject=jn,
            details=det,
        )
    return None


def _actuation_plan(m, d):
    """(ctrl_lo, ctrl_hi, force_scale): random controls within each actuator's own range, and
    random joint forces, from inertia alone, only on hinges/slides that no actuator drives and
    that do not move a whole tree (an unactuated root stays passive)."""
    import mujoco

    lo = np.full(m.nu, -1.0)
    hi = np.full(m.nu, 1.0)
    driven: set[int] = set()
    for a in range(m.nu):
        if m.actuator_ctrllimited[a]:
            lo[a], hi[a] = m.actuator_ctrlrange[a]
        trn = int(m.actuator_trntype[a])
        if trn in (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT)):
            j = int(m.actuator_trnid[a, 0])
            driven.add(j)
            servo = m.actuator_biastype[a] == int(mujoco.mjtBias.mjBIAS_AFFINE) and (
                m.actuator_biasprm[a, 1] < 0
            )
            if servo and not m.actuator_ctrllimited[a] and m.jnt_limited[j]:
                lo[a], hi[a] = m.jnt_range[j]  # a position servo's target: the joint's range
    scale = np.zeros(m.nv)
    for j in movable_joints(m):
        body = int(m.jnt_bodyid[j])
        if j in driven or m.body_parentid[body] == 0:
            continue
        travel = (m.jnt_range[j, 1] - m.jnt_range[j, 0]) if m.jnt_limited[j] else 1.0
        scale[m.jnt_dofadr[j]] = NOISE_GAIN * push_force(m, d, j, travel)[0]
    return lo, hi, scale


def _servo_actuators(m) -> list[int]:
    """Actuators with a position-like bias (a servo's spring): off in the passive phase, since
    MuJoCo's energy does not count the energy stored in them."""
    import mujoco

    return [
        a
        for a in range(m.nu)
        if m.actuator_biastype[a] == int(mujoco.mjtBias.mjBIAS_AFFINE)
        and m.actuator_biasprm[a, 1] < 0
    ]


def check_stability(m, cfg: CheckConfig) -> list[CheckResult]:
    """Gravity on, seeded random actuation for cfg.duration s, then 1 s passive.

    Actuation is the model's own: each actuator's control drawn within its range; joints no
    actuator drives get random forces scaled from their inertia; an unactuated root is left
    alone. Only bodies welded to the world count as a base that must not move: a floating or
    sliding root (a hopper, a cart) is free by design."""
    import mujoco

    name = "mujoco.stability"
    tol = cfg.tolerances
    flags = m.opt.enableflags
    m.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_ENERGY)
    servos = _servo_actuators(m)
    saved_prm = (m.actuator_gainprm[servos].copy(), m.actuator_biasprm[servos].copy())
    d = mujoco.MjData(m)
    try:
        rng = np.random.default_rng(cfg.seed)
        d.qpos[:] = rest_qpos(m)
        mujoco.mj_forward(m, d)
        ctrl_lo, ctrl_hi, scale = _actuation_plan(m, d)
        # mocap bodies are moved by the user, not the physics: neither base nor floating
        all_roots = [
            b for b in range(1, m.nbody) if m.body_parentid[b] == 0 and m.body_mocapid[b] < 0
        ]
        fixed = [b for b in all_roots if m.body_weldid[b] == 0]
        free_roots = [b for b in all_roots if m.body_weldid[b] != 0]
        x0 = d.xpos[fixed].copy() if fixed else np.zeros((0, 3))
        dt = m.opt.timestep
        n_act = round(cfg.duration / dt)
        n_pas = round(PASSIVE_SECONDS / dt)
        hold = max(1, round(NOISE_HOLD_SECONDS / dt))
        vmax, drift = 0.0, 0.0
        ke_max, pe_min, pe_max = 0.0, np.inf, -np.inf
        e_pas0 = None
        bad_state_at = None
        noise = np.zeros(m.nv)
        for k in range(n_act + n_pas):
            if k < n_act:
                if k % hold == 0:
                    noise = rng.uniform(-1.0, 1.0, m.nv) * scale
                    if m.nu:
                        d.ctrl[:] = rng.uniform(ctrl_lo, ctrl_hi)
                d.qfrc_applied[:] = noise
            elif k == n_act:
                d.qfrc_applied[:] = 0
                d.ctrl[:] = np.clip(0.0, ctrl_lo, ctrl_hi)
                if servos:
                    m.actuator_gainprm[servos] = 0
                    m.actuator_biasprm[servos] = 0
                mujoco.mj_forward(m, d)
                e_pas0 = float(d.energy[0] + d.energy[1])
            mujoco.mj_step(m, d)
            if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
                bad_state_at = k * dt
                break
            if m.nv:
                vmax = max(vmax, float(np.max(np.abs(d.qvel))))
            if fixed:
                drift = max(drift, float(np.max(np.linalg.norm(d.xpos[fixed] - x0, axis=1))))
            pe, ke = float(d.energy[0]), float(d.energy[1])
            ke_max, pe_min, pe_max = max(ke_max, ke), min(pe_min, pe), max(pe_max, pe)
        e_end = float(d.energy[0] + d.energy[1])
        warns = {
            mujoco.mjtWarning(i).name: int(d.warning[i].number)
            for i in range(len(d.warning))
            if d.warning[i].number > 0
        }
        e_scale = ke_max + (pe_max - pe_min if np.isfinite(pe_max) else 0.0) + 1e-9
        growth = (e_end - e_pas0) if e_pas0 is not None else 0.0
        det = {
            "seconds": cfg.duration,
            "seed": cfg.seed,
            "max_speed": vmax,
            "base_drift": drift,
            "energy_passive_start": e_pas0,
            "energy_end": e_end,
            "energy_scale": e_scale,
            "warnings": warns,
            "floating_roots": [element_name(m, "body", b) for b in free_roots],
            "actuators": int(m.nu),
            "forced_joints": int(np.count_nonzero(scale)),
        }
        out: list[CheckResult] = []
        if warns:
            out.append(
                CheckResult(
                    name,
                    FAIL,
                    f"MuJoCo raised warnings {warns} during {cfg.duration:g} s of random "
                    "actuation (NaN autoreset may have hidden a divergence)",
                    details=det,
                )
            )
        if bad_state_at is not None:
            out.append(
                CheckResult(
                    name, FAIL, f"state became non-finite at t={bad_state_at:.3f} s", details=det
                )
            )
        if vmax > tol.velocity:
            out.append(
                CheckResult(
                    name,
                    FAIL,
                    f"joint speed reached {vmax:.3g} (> {tol.velocity:g}); the model is unstable",
                    details=det,
                )
            )
        # Soft limits and contacts may hold up to `penetration` of overlap; settling out of it
        # releases at most (moving mass) * g * penetration. Growth within that is not divergence.
        moving = [b for b in range(1, m.nbody) if m.body_weldid[b] != 0]
        settle = (
            float(m.body_mass[moving].sum())
            * float(np.linalg.norm(m.opt.gravity))
            * tol.penetration
        )
        det["energy_settle_allowance"] = settle
        if growth > tol.energy_growth * e_scale + settle + 1e-6:
            out.append(
                CheckResult(
                    name,
                    FAIL,
                    f"energy grew by {growth:.3g} J in the passive phase (scale "
                    f"{e_scale:.3g} J, settling allowance {settle:.3g} J); the integration "
                    "gains energy",
                    details=det,
                )
            )
        if drift > tol.base_motion:
            out.append(
                CheckResult(
                    name,
                    FAIL,
                    f"the fixed base moved {drift * 1000:.3g} mm (> {tol.base_motion * 1000:g} mm)",
                    subject=element_name(m, "body", fixed[0]) if fixed else "",
                    details=det,
                )
            )
        how = f"{m.nu} actuators within their ranges" if m.nu else "inertia-scaled joint forces"
        base = f"{len(free_roots)} floating/sliding roots left free" if free_roots else "base still"
        return out or [
            CheckResult(
                name,
                PASS,
                f"{cfg.duration:g} s random actuation ({how}) + {PASSIVE_SECONDS:g} s passive: "
                f"no warnings, max speed {vmax:.3g}, energy change {growth:+.2g} J, {base}",
                details=det,
            )
        ]
    finally:
        m.opt.enableflags = flags
        if servos:
            m.actuator_gainprm[servos] = saved_prm[0]
            m.actuator_biasprm[servos] = saved_prm[1]
