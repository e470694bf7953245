"""PyBullet side of the checks, run as ``python -m sim_checks._pybullet_worker REQUEST OUT``.

It runs in its own process because PyBullet segfaults on some malformed URDFs (duplicate joint
names, several roots). It only measures; the parent compares. Each stage appends one JSON line
to OUT as soon as it finishes, so a crash mid-way still leaves the earlier stages' data.
"""

from __future__ import annotations

import json
import math
import os
import sys

from sim_checks._capture import captured_fds

STAGES = ("load", "joints", "passive", "position", "fk")
# joints driven together when at most this many of them lie on one root-to-leaf path: a 7-dof
# arm with its gripper moves at once; a long chain is driven in spaced groups, since n joints in
# series at their velocity limits spin the tip at n times that speed and its inertial loads
# exceed every motor (the chain would then say nothing about any one joint)
MAX_DRIVEN_IN_SERIES = 8
DT = 1.0 / 240.0  # PyBullet's default step


def emit(out, stage: str, data: dict) -> None:
    out.write(json.dumps({"stage": stage, **data}) + "\n")
    out.flush()
    os.fsync(out.fileno())


def main(req_path: str, out_path: str) -> int:
    import pybullet as p

    with open(req_path) as f:
        req = json.load(f)
    with open(out_path, "a") as out:
        return _run(p, req, out)


def _run(p, req: dict, out) -> int:
    emit(out, "start", {})
    cid = p.connect(p.DIRECT)
    with captured_fds() as text:
        # self-collision off, PyBullet's default and how its models are run: overlaps and parts
        # in the way are MuJoCo's contact rules' business (judged there from MuJoCo's pipeline)
        body = p.loadURDF(req["urdf"], useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE)
    nj = p.getNumJoints(body)
    try:
        p.getBasePositionAndOrientation(body)
        state_error = None
    except p.error as e:  # PyBullet's state buffers hold 128 links: beyond, every query fails
        state_error = f"{e}".strip()
    emit(out, "load", {"body": body, "output": text[0], "state_error": state_error, "joints": nj})
    if state_error:
        why = (
            f"PyBullet loads the {nj}-joint body but cannot report its state "
            f"({state_error!r}: its state queries stop at 127 joints)"
        )
        for stage in ("joints", "passive", "position", "fk"):
            emit(out, stage, {"skipped": why})
        p.disconnect(cid)
        emit(out, "done", {})
        return 0
    base_name = p.getBodyInfo(body)[0].decode()
    joints = []
    for i in range(nj):
        ji = p.getJointInfo(body, i)
        dyn = p.getDynamicsInfo(body, i)
        joints.append(
            {
                "index": i,
                "name": ji[1].decode(),
                "type": ji[2],
                "qindex": ji[3],
                "damping": ji[6],
                "friction": ji[7],
                "lower": ji[8],
                "upper": ji[9],
                "max_force": ji[10],
                "max_velocity": ji[11],
                "link": ji[12].decode(),
                "axis": list(ji[13]),
                "parent_index": ji[16],
                "mass": dyn[0],
                "inertia_diagonal": list(dyn[2]),
                "inertial_pos": list(dyn[3]),
                "inertial_orn": list(dyn[4]),
            }
        )
    bdyn = p.getDynamicsInfo(body, -1)
    movable = [j for j in joints if j["type"] in (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC)]
    idx = [j["index"] for j in movable]
    rest = {
        j["index"]: (min(max(0.0, j["lower"]), j["upper"]) if j["lower"] < j["upper"] else 0.0)
        for j in movable
    }
    emit(
        out,
        "joints",
        {
            "base": base_name,
            "base_mass": bdyn[0],
            "base_inertia_diagonal": list(bdyn[2]),
            "joints": joints,
            "damping": damping_modes(p, body, joints, rest),
            "dt": DT,
        },
    )
    dt = DT

    def reset():
        for i in idx:
            p.resetJointState(body, i, rest[i], 0.0)
        # PyBullet holds every joint with a velocity motor by default: switch them off
        if idx:
            p.setJointMotorControlArray(body, idx, p.VELOCITY_CONTROL, forces=[0.0] * len(idx))

    big = nj > req.get("max_dynamic_joints", 100)
    if big:
        why = (
            f"{nj} joints: PyBullet steps a model this size too slowly for its dynamic "
            "checks (MuJoCo's reachability and stability cover the limits)"
        )
        emit(out, "passive", {"skipped": why, "range_seen": {}})
        emit(out, "position", {"skipped": why, "reach": []})
    # passive: motors off, gravity on, joints must stay within their limits
    p.setGravity(0, 0, -9.81)
    p.setTimeStep(dt)
    reset()
    lo = {i: math.inf for i in idx}
    hi = {i: -math.inf for i in idx}
    for _ in range(0 if big else int(req.get("passive_seconds", 2.0) / dt)):
        p.stepSimulation()
        if idx:
            for i, st in zip(idx, p.getJointStates(body, idx)):
                lo[i], hi[i] = min(lo[i], st[0]), max(hi[i], st[0])
    # rest drift: gravity on, each joint's URDF friction applied as PyBullet's documented
    # joint friction (a velocity motor with target 0 and that force); a part must stay put
    drift = {i: 0.0 for i in idx}
    if not big and idx:
        reset()
        friction = [max(0.0, float(j["friction"])) for j in movable]
        p.setJointMotorControlArray(
            body, idx, p.VELOCITY_CONTROL, targetVelocities=[0.0] * len(idx), forces=friction
        )
        lim_rev, lim_pri = req.get("drift_limits", [math.inf, math.inf])
        allowed = {
            j["index"]: lim_rev if j["type"] == p.JOINT_REVOLUTE else lim_pri for j in movable
        }
        for _ in range(int(req.get("drift_seconds", 2.0) / dt)):
            p.stepSimulation()
            for i, st in zip(idx, p.getJointStates(body, idx)):
                drift[i] = max(drift[i], abs(st[0] - rest[i]))
            if all(drift[i] > allowed[i] for i in idx):
                break  # every joint already fails: the rest of the run decides nothing
    if not big:
        emit(
            out,
            "passive",
            {
                "range_seen": {str(i): [lo[i], hi[i]] for i in idx},
                "drift": {str(i): drift[i] for i in idx},
            },
        )

    # position control toward each limit, gravity off: every joint at once, then the joints
    # that missed alone (a neighbour in the way is not blamed on them)
    p.setGravity(0, 0, 0)
    limited = [j for j in movable if j["lower"] < j["upper"]]

    def tol(j):
        return max(
            req.get("reach_frac", 0.02) * (j["upper"] - j["lower"]), req.get("reach_abs", 2e-3)
        )

    def settled(group, side) -> bool:
        # within tolerance and moving less than the tolerance in 0.1 s
        states = p.getJointStates(body, [j["index"] for j in group])
        return all(
            abs(st[0] - j[side]) <= tol(j) and abs(st[1]) * 0.1 <= tol(j)
            for j, st in zip(group, states)
        )

    def drive(group, side):
        reset()
        t = 2.0
        for j in group:
            force = j["max_force"] if j["max_force"] > 0 else 1e3
            vel = j["max_velocity"] if j["max_velocity"] > 0 else 1.0
            t = max(t, 3.0 * (j["upper"] - j["lower"]) / vel + 1.0)
            p.setJointMotorControl2(
                body,
                j["index"],
                p.POSITION_CONTROL,
                targetPosition=j[side],
                force=force,
                maxVelocity=vel,
            )
        for step in range(int(t / dt)):
            p.stepSimulation()
            if step % 12 == 11 and settled(group, side):
                break
        states = p.getJointStates(body, [j["index"] for j in group])
        return [
            {
                "index": j["index"],
                "name": j["name"],
                "side": side,
                "target": j[side],
                "final": st[0],
            }
            for j, st in zip(group, states)
        ]

    reach = []
    retries = req.get("max_alone_retries", 12)
    groups = drive_groups(limited, joints)
    for side in ("lower", "upper"):
        for group in groups if not big else []:
            for j, r in zip(group, drive(group, side)):
                if abs(r["final"] - r["target"]) > tol(j) and len(limited) > 1 and retries > 0:
                    retries -= 1
                    r = drive([j], side)[0]
                reach.append(r)
    if not big:
        emit(out, "position", {"reach": reach, "groups": len(groups)})

    # forward kinematics: link frames relative to the base link frame
    frames = []
    com_pos, com_orn = p.getBasePositionAndOrientation(body)
    inv_pos, inv_orn = p.invertTransform(bdyn[3], bdyn[4])
    base_pos, base_orn = p.multiplyTransforms(com_pos, com_orn, inv_pos, inv_orn)
    inv_base = p.invertTransform(base_pos, base_orn)
    by_name = {j["name"]: j for j in joints}
    spherical = [j["index"] for j in joints if j["type"] == p.JOINT_SPHERICAL]
    for sample in req.get("fk_samples", []):
        # every joint a sample does not set at its rest pose, as the other libraries take it
        # (the drives above leave ball joints wherever their reactions pushed them)
        reset()
        for i in spherical:
            p.resetJointStateMultiDof(body, i, [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0])
        for jn, q in sample.items():
            if jn in by_name and by_name[jn]["type"] in (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC):
                p.resetJointState(body, by_name[jn]["index"], q, 0.0)
        f = {base_name: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]}
        for j in joints:
            st = p.getLinkState(body, j["index"], computeForwardKinematics=True)
            pos, orn = p.multiplyTransforms(inv_base[0], inv_base[1], st[4], st[5])
            f[j["link"]] = [list(pos), list(orn)]
        frames.append(f)
    emit(out, "fk", {"frames": frames})
    p.disconnect(cid)
    emit(out, "done", {})
    return 0


def drive_groups(limited: list[dict], joints: list[dict]) -> list[list[dict]]:
    """Limited joints in groups with at most MAX_DRIVEN_IN_SERIES of a group on any path from
    the root: the joint d-th along its path (counting limited joints) goes to group
    (d - 1) mod n_groups, so a group's joints on one path are n_groups apart."""
    parent = {j["index"]: j["parent_index"] for j in joints}  # PyBullet: link i = joint i
    driven = {j["index"] for j in limited}
    depth: dict[int, int] = {}
    for j in limited:
        d, k = 1, parent[j["index"]]
        while k >= 0:
            d += k in driven
            k = parent[k]
        depth[j["index"]] = d
    if not limited:
        return []
    n_groups = -(-max(depth.values()) // MAX_DRIVEN_IN_SERIES)
    groups = [
        [j for j in limited if (depth[j["index"]] - 1) % n_groups == g] for g in range(n_groups)
    ]
    return [g for g in groups if g]


def damping_modes(p, body: int, joints: list[dict], rest: dict[int, float]) -> dict:
    """How PyBullet's explicit joint damping behaves at its step, linearised at the rest pose.

    PyBullet adds -B qdot to the joint forces and integrates explicitly, so with the motors off
    each step maps qdot to (I - dt M^-1 B) qdot: stable while every eigenvalue (the rate) of
    dt M^-1 B stays below 2. Returns the largest rate and, per unstable mode, the joint that
    leads it (largest velocity component)."""
    import numpy as np

    dofs = [j for j in joints if j["type"] in (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC)]
    damping = np.array([j["damping"] for j in dofs], dtype=float)
    if not dofs or not (damping > 0).any():
        return {"max_rate": 0.0, "unstable": []}
    try:
        mass = np.asarray(
            p.calculateMassMatrix(body, [rest.get(j["index"], 0.0) for j in dofs]), dtype=float
        )
        chol_inv = np.linalg.inv(np.linalg.cholesky(mass))  # M = L L^T
    except (p.error, np.linalg.LinAlgError):
        return {}
    # eigenvalues of M^-1 B are those of the symmetric L^-1 B L^-T
    lam, w = np.linalg.eigh(chol_inv @ np.diag(damping) @ chol_inv.T)
    modes = chol_inv.T @ w  # in joint velocities
    rates = lam * DT
    unstable: dict[str, dict] = {}
    for k in np.nonzero(rates > 2.0)[0]:
        lead = int(np.argmax(np.abs(modes[:, k])))
        name = dofs[lead]["name"]
        if name not in unstable or unstable[name]["rate"] < rates[k]:
            unstable[name] = {
                "name": name,
                "damping": float(damping[lead]),
                "rate": float(rates[k]),
            }
    return {"max_rate": float(rates.max()), "unstable": list(unstable.values())}


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
