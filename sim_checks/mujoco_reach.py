"""MuJoCo limit check: every limited joint reaches both limits without running into its own model,
and each limit holds when the joint is pushed into it (``mujoco.reachability``)."""

from __future__ import annotations

import math

import numpy as np

from sim_checks.config import CheckConfig
from sim_checks.mujoco_model import element_name, geom_label, movable_joints, rest_qpos
from sim_checks.mujoco_push import (
    PUSH_SPEED,
    SOFTNESS_MARGIN,
    joint_kind,
    push_all,
    push_budget,
    soft_limit_dent,
)
from sim_checks.report import FAIL, PASS, SKIP, CheckResult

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
    n = int(
        min(SWEEP_MAX_POSES, max(1, math.ceil(abs(target - start) / SWEEP_STEP[joint_kind(m, j)])))
    )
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
    from sim_checks.mujoco_coupling import coupling_notes, held_equalities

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
    coupled = coupling_notes(m)
    saved = (m.opt.gravity.copy(), int(m.opt.disableflags), m.eq_active0.copy())
    m.opt.gravity[:] = 0
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ACTUATION) | int(
        mujoco.mjtDisableBit.mjDSBL_CONTACT
    )
    # couplings (joint and tendon equalities) stay: coupled joints move together, as in MuJoCo
    m.eq_active0[:] = held_equalities(m)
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
            (j, sign, min(3.0 * reach_tol[i], 0.5 * rng[i], 0.1 * PUSH_SPEED[joint_kind(m, j)]))
            for i, j, _, sign in todo
        ]
        results = push_all(m, pushes, q0) if pushes else []
        for (i, j, side, _), (_, _, gap), r in zip(todo, pushes, results):
            kind = joint_kind(m, j)
            accel = r["fmax"] / max(r["mii"], 1e-12)
            impact = math.sqrt(PUSH_SPEED[kind] ** 2 + 2.0 * accel * gap)
            over_tol = max(
                tol.overshoot_abs,
                tol.overshoot_frac * rng[i],
                SOFTNESS_MARGIN * soft_limit_dent(m, j, impact, accel),
            )
            verdict = _judge_push(m, d, j, side, r, reach_tol[i], over_tol, name, coupled.get(j))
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
        m.eq_active0[:] = saved[2]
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


def _judge_push(
    m, d, j, side, r, reach_tol, over_tol, name, coupled: str | None = None
) -> CheckResult | None:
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
            f"{reach_tol:.3g}); "
            + (
                f"it is coupled to {coupled}, which cannot follow it there within the coupled "
                "joints' ranges"
                if coupled
                else "a tendon, a spring or friction holds it"
            ),
            subject=jn,
            details=det,
        )
    return None
