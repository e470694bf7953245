"""Joints coupled by a tendon or an equality constraint (the fingers of a hand), as MuJoCo
couples them: a limited fixed tendon keeps ``sum(coef_k q_k)`` within its range, a joint
equality keeps ``q1 - q1_0 = poly(q2 - q2_0)`` (MuJoCo's ``polycoef``), a tendon equality does
the same on tendon lengths. Coupled joints reach their limits only together: the reachability
push starts from a pose where the coupling holds (``coupled_pose``) and moves the whole group.
"""

from __future__ import annotations

import numpy as np

PROJECTION_SWEEPS = 50


def _fixed_tendon_joints(m, t: int) -> list[tuple[int, float]]:
    import mujoco

    out = []
    for w in range(int(m.tendon_adr[t]), int(m.tendon_adr[t]) + int(m.tendon_num[t])):
        if int(m.wrap_type[w]) != int(mujoco.mjtWrap.mjWRAP_JOINT):
            return []  # a spatial tendon: geometry, not a joint coupling
        out.append((int(m.wrap_objid[w]), float(m.wrap_prm[w])))
    return out


def couplings(m) -> list[dict]:
    """Each coupling: {"kind": "tendon"|"joint_eq"|"tendon_eq", "name", "joints": [...], ...}."""
    import mujoco

    out: list[dict] = []
    eq_tendons: set[int] = set()
    for e in range(m.neq):
        kind = int(m.eq_type[e])
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_EQUALITY, e) or f"equality#{e}"
        a, b = int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
        poly = np.asarray(m.eq_data[e, :5], float)
        if kind == int(mujoco.mjtEq.mjEQ_JOINT):
            out.append({"kind": "joint_eq", "name": name, "eq": e, "j1": a, "j2": b,
                        "poly": poly, "joints": [a] + ([b] if b >= 0 else [])})  # fmt: skip
        elif kind == int(mujoco.mjtEq.mjEQ_TENDON):
            t1 = _fixed_tendon_joints(m, a)
            t2 = _fixed_tendon_joints(m, b) if b >= 0 else []
            if t1 and (b < 0 or t2):
                eq_tendons |= {a, b}
                joints = [j for j, _ in t1 + t2]
                out.append({"kind": "tendon_eq", "name": name, "eq": e, "t1": t1, "t2": t2,
                            "poly": poly, "joints": joints})  # fmt: skip
    for t in range(m.ntendon):
        if not m.tendon_limited[t] or t in eq_tendons:
            continue
        parts = _fixed_tendon_joints(m, t)
        if len(parts) > 1:
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_TENDON, t) or f"tendon#{t}"
            out.append({"kind": "tendon", "name": name, "parts": parts,
                        "range": tuple(float(x) for x in m.tendon_range[t]),
                        "joints": [j for j, _ in parts]})  # fmt: skip
    return out


def coupling_groups(m) -> dict[int, list[int]]:
    """{joint: every joint coupled to it, itself included} for the joints in some coupling."""
    parent: dict[int, int] = {}

    def find(x: int) -> int:
        while parent.setdefault(x, x) != x:
            x = parent[x]
        return x

    for c in couplings(m):
        js = [j for j in c["joints"] if j >= 0]
        for j in js[1:]:
            parent[find(j)] = find(js[0])
    groups: dict[int, list[int]] = {}
    for j in parent:
        groups.setdefault(find(j), []).append(j)
    return {j: sorted(g) for g in groups.values() if len(g) > 1 for j in g}


def _poly(p: np.ndarray, x: float) -> float:
    return float(sum(c * x**k for k, c in enumerate(p)))


def coupled_pose(m, q: np.ndarray, j: int, cpl: list[dict] | None = None) -> np.ndarray:
    """``q`` with the joints coupled to ``j`` moved (``j`` kept, every joint within its range)
    until each coupling holds, or as nearly as the ranges allow: cyclic projection."""
    cpl = couplings(m) if cpl is None else cpl
    q = q.copy()
    adr = m.jnt_qposadr
    q0 = m.qpos0

    def clip(k: int, v: float) -> float:
        if m.jnt_limited[k]:
            return float(np.clip(v, m.jnt_range[k, 0], m.jnt_range[k, 1]))
        return v

    def set_(k: int, v: float) -> None:
        if k != j:
            q[adr[k]] = clip(k, v)

    def length(parts) -> float:
        return sum(c * q[adr[k]] for k, c in parts)

    def spread(parts, delta: float) -> None:
        free = [(k, c) for k, c in parts if k != j and c != 0]
        norm = sum(c * c for _, c in free)
        for k, c in free:
            set_(k, q[adr[k]] + delta * c / norm)

    for _ in range(PROJECTION_SWEEPS):
        for c in cpl:
            if c["kind"] == "joint_eq":
                j1, j2 = c["j1"], c["j2"]
                x = q[adr[j2]] - q0[adr[j2]] if j2 >= 0 else 0.0
                want = q0[adr[j1]] + _poly(c["poly"], x)
                if j1 != j:
                    set_(j1, want)
                elif j2 >= 0 and c["poly"][1] != 0:  # j drives: invert the linear term
                    rest = _poly(np.r_[c["poly"][0], 0.0, c["poly"][2:]], x)
                    set_(j2, q0[adr[j2]] + (q[adr[j1]] - q0[adr[j1]] - rest) / c["poly"][1])
            elif c["kind"] == "tendon":
                lo, hi = c["range"]
                L = length(c["parts"])
                if lo > L or hi < L:
                    spread(c["parts"], float(np.clip(L, lo, hi)) - L)
            else:
                # tendon lengths relative to their lengths at qpos0, as MuJoCo compares them
                base1 = sum(cf * q0[adr[k]] for k, cf in c["t1"])
                base2 = sum(cf * q0[adr[k]] for k, cf in c["t2"])
                x = length(c["t2"]) - base2 if c["t2"] else 0.0
                want = base1 + _poly(c["poly"], x)
                spread(c["t1"], want - length(c["t1"]))
    return q


def coupling_load(m, group: list[int], cpl: list[dict], speed: float) -> float:
    """What the tendons of a coupling take to move at ``speed``: friction loss, damping and
    spring over their range (the joints' own loads are ``mujoco_push._passive_load``'s)."""
    load = 0.0
    for t in range(m.ntendon):
        parts = _fixed_tendon_joints(m, t)
        if not parts or not any(k in group for k, _ in parts):
            continue
        span = float(np.ptp(m.tendon_range[t])) if m.tendon_limited[t] else 1.0
        load += (
            1.5 * float(m.tendon_frictionloss[t])
            + 1.2 * float(m.tendon_damping[t]) * speed
            + 1.5 * float(np.max(m.tendon_stiffness[t])) * span
        )
    return load


def held_equalities(m) -> np.ndarray:
    """eq_active0 with only the couplings (joint and tendon equalities) left on: a weld or a
    connect to a mocap body holds a joint, which is the controller's business."""
    import mujoco

    keep = np.array(
        [
            int(t) in (int(mujoco.mjtEq.mjEQ_JOINT), int(mujoco.mjtEq.mjEQ_TENDON))
            for t in m.eq_type
        ],
        bool,
    )
    return np.asarray(m.eq_active0, bool) & keep


def coupling_notes(m) -> dict[int, str]:
    """{joint: "joints 'a', 'b' (tendon 'x')"}: what each coupled joint is coupled to."""
    from sim_checks.mujoco_model import element_name

    cpl = couplings(m)
    out: dict[int, str] = {}
    for j, group in coupling_groups(m).items():
        others = ", ".join(repr(element_name(m, "joint", k)) for k in group if k != j)
        via = [
            f"{c['kind'].replace('_eq', ' equality')} {c['name']!r}"
            for c in cpl
            if j in c["joints"]
        ]
        out[j] = f"joint{'s' if len(group) > 2 else ''} {others} ({', '.join(via)})"
    return out
