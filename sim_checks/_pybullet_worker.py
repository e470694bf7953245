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
    emit(out, "load", {"body": body, "output": text[0]})
    nj = p.getNumJoints(body)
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
    emit(
        out,
        "joints",
        {
            "base": base_name,
            "base_mass": bdyn[0],
            "base_inertia_diagonal": list(bdyn[2]),
            "joints": joints,
        },
    )
    movable = [j for j in joints if j["type"] in (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC)]
    idx = [j["index"] for j in movable]
    rest = {
        j["index"]: (min(max(0.0, j["lower"]), j["upper"]) if j["lower"] < j["upper"] else 0.0)
        for j in movable
    }
    dt = 1.0 / 240.0

    def reset():
        for i in idx:
            p.resetJointState(body, i, rest[i], 0.0)
        # PyBullet holds every joint with a velocity motor by default: switch them off
        if idx:
            p.setJointMotorControlArray(body, idx, p.VELOCITY_CONTROL, forces=[0.0] * len(idx))

    big = nj > req.get("max_dynamic_joints", 100)
    if big:
        why = (f"{nj} joints: PyBullet steps a model this size too slowly for its dynamic "
               "checks (MuJoCo's reachability and stability cover the limits)")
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
    if not big:
        emit(out, "passive", {"range_seen": {str(i): [lo[i], hi[i]] for i in idx}})

    # position control toward each limit, gravity off: every joint at once, then the joints
    # that missed alone (a neighbour in the way is not blamed on them)
    p.setGravity(0, 0, 0)
    limited = [j for j in movable if j["lower"] < j["upper"]]

    def tol(j):
        return max(req.get("reach_frac", 0.02) * (j["upper"] - j["lower"]),
                   req.get("reach_abs", 2e-3))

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
        for _ in range(int(t / dt)):
            p.stepSimulation()
        states = p.getJointStates(body, [j["index"] for j in group])
        return [
            {"index": j["index"], "name": j["name"], "side": side, "target": j[side],
             "final": st[0]}
            for j, st in zip(group, states)
        ]

    reach = []
    retries = req.get("max_alone_retries", 12)
    for side in ("lower", "upper"):
        batch = drive(limited, side) if limited and not big else []
        for j, r in zip(limited, batch):
            if abs(r["final"] - r["target"]) > tol(j) and len(limited) > 1 and retries > 0:
                retries -= 1
                r = drive([j], side)[0]
            reach.append(r)
    if not big:
        emit(out, "position", {"reach": reach})

    # forward kinematics: link frames relative to the base link frame
    frames = []
    com_pos, com_orn = p.getBasePositionAndOrientation(body)
    inv_pos, inv_orn = p.invertTransform(bdyn[3], bdyn[4])
    base_pos, base_orn = p.multiplyTransforms(com_pos, com_orn, inv_pos, inv_orn)
    inv_base = p.invertTransform(base_pos, base_orn)
    by_name = {j["name"]: j for j in joints}
    for sample in req.get("fk_samples", []):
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


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
