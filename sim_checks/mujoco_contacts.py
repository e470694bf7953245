"""MuJoCo contact geometry, read from MuJoCo's own collision pipeline.

Contacts come from ``mj_collision`` after ``mj_kinematics`` (broad phase, contype/conaffinity, ``<exclude>``, the
parent-child filter, ``<flag contact="disable"/>``, explicit ``<pair>``s), so a pair MuJoCo
never collides is never reported. Only self-collision counts: contacts between two bodies of
one kinematic tree (the same root body below the world). The floor, a table or a free object
touching the model are its environment, listed in the details but never failed.

Of the self-collisions, only parts articulated on a common body are judged: each of the two
bodies is at most one jointed body away from their lowest common ancestor (a door and its
frame, a drawer and a door on one cabinet, two fingers on one palm). Long limbs meeting at
extreme poses (a humanoid's feet, a dog's toes) are what independent joint ranges allow, not a
defect; they are listed as distant contacts.

A URDF cannot exclude contacts, MuJoCo collides a link welded to the world with the links on
it (its parent filter skips the world), and PyBullet runs URDFs without self-collision: in a
URDF an overlap with the world-welded base is a house rule (warn; fail under --strict, as our
exports are checked). In an MJCF the same holds for a body welded to the world against its own
jointed child: MuJoCo's parent filter would drop the pair if the body were not welded to the
world, and PyBullet's ``loadMJCF`` makes such a root a floating base and never collides a parent
with its child (pybullet_data's humanoids, whose torso has no free joint, are read that way).
Overlaps between two moving links, or with a grandchild of the welded body, fail.

At rest, a judged overlap deeper than the tolerance fails. At a joint limit, what counts is
what the motion adds: a pair that overlaps at the limit by more than the tolerance beyond its
overlap at rest (a rest overlap is reported once, by the rest rule).
"""

from __future__ import annotations

import numpy as np

from sim_checks.config import CheckConfig
from sim_checks.mujoco_model import element_name, geom_label, movable_joints, rest_qpos
from sim_checks.report import FAIL, PASS, SKIP, WARN, CheckResult

Pair = tuple[int, int]


def _jointed_steps(m, b: int, stop: int) -> int:
    """Bodies with degrees of freedom on the way up from b to its ancestor `stop` (excluded)."""
    n = 0
    while b != stop and b > 0:
        n += int(m.body_dofnum[b] > 0)
        b = int(m.body_parentid[b])
    return n


def near_pair(m, b1: int, b2: int, cache: dict | None = None) -> bool:
    """Each body at most one jointed body below their lowest common ancestor."""
    key = (b1, b2)
    if cache is not None and key in cache:
        return cache[key]
    up1 = set()
    b = b1
    while True:
        up1.add(b)
        if b == 0:
            break
        b = int(m.body_parentid[b])
    b = b2
    while b not in up1:
        b = int(m.body_parentid[b])
    near = _jointed_steps(m, b1, b) <= 1 and _jointed_steps(m, b2, b) <= 1
    if cache is not None:
        cache[key] = near
    return near


# near_pair answers per body tree (it depends on parents and dofs only)
_near_cache: dict[bytes, dict] = {}


def contact_depths(m, d, q: np.ndarray) -> tuple[dict[Pair, float], dict[Pair, float]]:
    """({(g1, g2): depth} of judged self-collisions, same for the rest: environment contacts
    and distant self-contacts) at joint values q.

    Depth > 0 is overlap (MuJoCo's contact distance, negated); the deepest contact of a pair
    is kept. d is overwritten."""
    import mujoco

    d.qpos[:] = q
    d.qvel[:] = 0
    if m.nflex:
        mujoco.mj_fwdPosition(m, d)
    else:
        # contacts need only the poses: the rest of mj_fwdPosition (composite inertias, the
        # mass matrix factorisation, constraints) costs O(bodies x depth), 5x the time at 300
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
    own: dict[Pair, float] = {}
    env: dict[Pair, float] = {}
    root = m.body_rootid
    cache = _near_cache.setdefault(m.body_parentid.tobytes() + m.body_dofnum.tobytes(), {})
    for c in d.contact[: d.ncon]:
        if c.dist >= 0:
            continue
        g1, g2 = sorted((int(c.geom1), int(c.geom2)))
        if g1 < 0:  # flex contacts carry no geom
            continue
        b1, b2 = int(m.geom_bodyid[g1]), int(m.geom_bodyid[g2])
        judged = root[b1] == root[b2] and root[b1] != 0 and near_pair(m, b1, b2, cache)
        box = own if judged else env
        box[(g1, g2)] = max(box.get((g1, g2), 0.0), -float(c.dist))
    return own, env


def _is_ancestor(m, a: int, b: int) -> bool:
    while b > 0:
        b = int(m.body_parentid[b])
        if b == a:
            return True
    return a == 0


def motion_pair_status(m, pair: Pair, cfg: CheckConfig, urdf: bool) -> str:
    """Status of an overlap a joint's motion creates: FAIL when one body lies on the other's
    branch (a door into its frame, a finger into its palm); a house rule when they are on
    sibling branches (a humanoid's thighs at the hip limits, a door meeting a drawer), since
    independent joint ranges do not promise that siblings never meet."""
    b1, b2 = (int(m.geom_bodyid[g]) for g in pair)
    if not (_is_ancestor(m, b1, b2) or _is_ancestor(m, b2, b1)):
        return cfg.opinion
    return pair_status(m, pair, cfg, urdf)


def pair_status(m, pair: Pair, cfg: CheckConfig, urdf: bool) -> str:
    """FAIL, or the house-rule status for an overlap only MuJoCo's world weld creates: in a
    URDF, any pair with a link welded to the world (a URDF cannot exclude contacts, and PyBullet
    runs without self-collision); in an MJCF, a world-welded body against its own child."""
    return cfg.opinion if world_weld_reason(m, pair, urdf) else FAIL


def _welded_parent_pair(m, b1: int, b2: int) -> bool:
    """b1 welded to the world and b2 its child across a joint: the pair MuJoCo's parent filter
    (``filterparent``) drops for any parent body except one welded to the world."""
    import mujoco

    if m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT):
        return False  # the model asks for parent-child contacts everywhere
    w2 = int(m.body_weldid[b2])
    return (
        b1 > 0
        and int(m.body_weldid[b1]) == 0
        and w2 != 0
        and int(m.body_weldid[m.body_parentid[w2]]) == 0
    )


def world_weld_reason(m, pair: Pair, urdf: bool) -> str:
    """Why an overlap of this pair is a house rule, or "" when it is a defect."""
    from sim_checks.mujoco_model import element_name

    b1, b2 = (int(m.geom_bodyid[g]) for g in pair)
    if urdf and (m.body_weldid[b1] == 0 or m.body_weldid[b2] == 0):
        return (
            "MuJoCo collides the world-welded base with the links on it (a URDF cannot "
            "exclude the pair), PyBullet does not"
        )
    for parent, child in ((b1, b2), (b2, b1)):
        if _welded_parent_pair(m, parent, child):
            pn, cn = element_name(m, "body", parent), element_name(m, "body", child)
            return (
                f"MuJoCo collides {pn!r}, welded to the world, with its child {cn!r} (its "
                "parent filter skips bodies welded to the world); PyBullet loads such a root "
                "as a floating base and never collides a parent with its child; add "
                f'<exclude body1="{pn}" body2="{cn}"/> if MuJoCo should not either'
            )
    return ""


def contacts_disabled(m) -> bool:
    import mujoco

    return bool(m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONTACT))


def _rows(m, depths: dict[Pair, float], limit: int = 10) -> list:
    items = sorted(depths.items(), key=lambda kv: -kv[1])[:limit]
    return [[geom_label(m, a), geom_label(m, b), round(dep, 6)] for (a, b), dep in items]


def check_rest_penetration(m, cfg: CheckConfig, urdf: bool = False) -> list[CheckResult]:
    import mujoco

    tol = cfg.tolerances
    name = "mujoco.rest_penetration"
    if contacts_disabled(m):
        return [CheckResult(name, PASS, 'contacts are disabled (<flag contact="disable"/>)')]
    d = mujoco.MjData(m)
    own, env = contact_depths(m, d, rest_qpos(m))
    deep = {p: v for p, v in own.items() if v > tol.penetration}
    det = {
        "pose": "rest pose",
        "penetrations": _rows(m, deep),
        "resting_contacts": _rows(m, {p: v for p, v in own.items() if p not in deep}),
        "environment_contacts": _rows(m, env),
    }
    if deep:
        out = []
        for status in (FAIL, WARN):
            some = {p: v for p, v in deep.items() if pair_status(m, p, cfg, urdf) == status}
            if not some:
                continue
            (a, b), dep = max(some.items(), key=lambda kv: kv[1])
            more = "" if len(some) == 1 else f"; {len(some)} pairs in all"
            why = "" if status == FAIL else f"; {world_weld_reason(m, (a, b), urdf)}"
            out.append(
                CheckResult(
                    name,
                    status,
                    f"rest pose: {geom_label(m, a)} penetrates {geom_label(m, b)} by "
                    f"{dep * 1000:.2f} mm (> {tol.penetration * 1000:.2f} mm){more}{why}",
                    details=det,
                )
            )
        return out
    n_rest = len(own)
    rest = f"; {n_rest} resting contacts (<= {tol.penetration * 1000:.2f} mm)" if n_rest else ""
    envs = f"; {len(env)} contacts with the environment not judged" if env else ""
    return [CheckResult(name, PASS, f"rest pose: no self-penetration{rest}{envs}", details=det)]


def limit_poses(m) -> list[tuple[str, str, np.ndarray]]:
    """(subject, description, qpos): each limited hinge/slide at each limit, others at rest."""
    q0 = rest_qpos(m)
    out = []
    for j in movable_joints(m):
        if not m.jnt_limited[j]:
            continue
        jn = element_name(m, "joint", j)
        for side, val in (("lower", m.jnt_range[j, 0]), ("upper", m.jnt_range[j, 1])):
            q = q0.copy()
            q[m.jnt_qposadr[j]] = val
            out.append((jn, f"joint {jn!r} at {side} limit {val:g}", q))
    return out


def check_limit_penetration(m, cfg: CheckConfig, urdf: bool = False) -> list[CheckResult]:
    """Each limited joint at each limit (others at rest) must not add an overlap deeper than
    the tolerance. All joints at their lower (upper) limits at once is a house rule: parts
    that open together must not collide (a door and a drawer), which independent joint
    ranges of a humanoid do not promise; it warns, and fails under --strict."""
    import mujoco

    name = "mujoco.limit_penetration"
    tol = cfg.tolerances.penetration
    limited = [j for j in movable_joints(m) if m.jnt_limited[j]]
    if not limited:
        return [CheckResult(name, SKIP, "no limited hinge/slide joints")]
    if contacts_disabled(m):
        return [CheckResult(name, PASS, 'contacts are disabled (<flag contact="disable"/>)')]
    d = mujoco.MjData(m)
    q0 = rest_qpos(m)
    rest, _ = contact_depths(m, d, q0)
    poses = [(subj, where, q, FAIL) for subj, where, q in limit_poses(m)]
    if len(limited) > 1:
        for side, k in (("lower", 0), ("upper", 1)):
            q = q0.copy()
            for j in limited:
                q[m.jnt_qposadr[j]] = m.jnt_range[j, k]
            poses.append((f"all@{side}", f"all joints at {side} limits", q, cfg.opinion))
    out: list[CheckResult] = []
    for subj, where, q, status in poses:
        own, env = contact_depths(m, d, q)
        added = {p: v for p, v in own.items() if v > tol and v > rest.get(p, 0.0) + tol}
        if not added:
            continue
        if status == FAIL and all(motion_pair_status(m, p, cfg, urdf) != FAIL for p in added):
            status = cfg.opinion
        (a, b), dep = max(added.items(), key=lambda kv: kv[1])
        at_rest = rest.get((a, b), 0.0)
        was = f" ({at_rest * 1000:.2f} mm at rest)" if at_rest > 0 else ""
        more = "" if len(added) == 1 else f"; {len(added)} pairs in all"
        weld = world_weld_reason(m, (a, b), urdf) if status != FAIL else ""
        out.append(
            CheckResult(
                name,
                status,
                f"{where}: {geom_label(m, a)} penetrates {geom_label(m, b)} by "
                f"{dep * 1000:.2f} mm{was} (> {tol * 1000:.2f} mm){more}"
                + (f"; {weld}" if weld else ""),
                subject=subj,
                details={
                    "pose": where,
                    "penetrations": _rows(m, added),
                    "environment_contacts": _rows(m, env),
                },
            )
        )
    if out:
        return out
    return [
        CheckResult(
            name,
            PASS,
            f"{len(poses)} limit poses: no self-penetration deeper than {tol * 1000:.2f} mm "
            "beyond the rest pose's",
            details={"poses": [p[1] for p in poses]},
        )
    ]
