"""The PyBullet rules judged from what the worker (``_pybullet_worker``) measured: load warnings,
joint info against the file, limits under passive motion, position control, damping.

The worker reports one record per stage (``STAGE_ORDER``); a stage missing after a crash fails
the rule it belongs to (``STAGE_RULE``) and skips the rules after it.
"""

from __future__ import annotations

import math
import re

import numpy as np

from sim_checks.config import CheckConfig
from sim_checks.model_info import ModelInfo
from sim_checks.report import FAIL, PASS, SKIP, WARN, CheckResult
from structuregs.geometry import quat_to_matrix, quat_xyzw_to_wxyz

RULES = (
    "pybullet.load",
    "pybullet.joint_info",
    "pybullet.passive_limits",
    "pybullet.position_control",
    "pybullet.damping",
    "pybullet.rest_drift",
)
STAGE_RULE = {
    "load": "pybullet.load",
    "joints": "pybullet.joint_info",
    "passive": "pybullet.passive_limits",
    "position": "pybullet.position_control",
    "fk": "yourdfpy.fk_agreement",
}
STAGE_ORDER = ("start", "load", "joints", "passive", "position", "fk", "done")
# explicit damping scales a motion's velocity by (1 - rate) each step: unstable beyond 2
DAMPING_RATE_LIMIT = 2.0
# PyBullet's one unavoidable warning for a fixed-base URDF whose root (or a link welded to it)
# carries no <inertial>: harmless, because the base never moves.
BENIGN_NO_INERTIAL = "No inertial data for link"
# PyBullet notes that a joint without <axis> takes URDF's default (1, 0, 0): what the spec says
BENIGN = ("no axis element for Joint",)
PYBULLET_LIMIT_SLACK = {"revolute": 0.1, "prismatic": 0.01}  # rad, m
PB_TYPES = {0: "revolute", 1: "prismatic", 2: "spherical", 3: "planar", 4: "fixed"}


def crashed_stage(data: dict) -> str | None:
    if not data.get("_crash"):
        return None
    done = [s for s in STAGE_ORDER if s in data]
    nxt = STAGE_ORDER[STAGE_ORDER.index(done[-1]) + 1] if done else "load"
    return "load" if nxt == "start" else nxt


def judge(info: ModelInfo, data: dict, cfg: CheckConfig) -> list[CheckResult]:
    tol = cfg.tolerances
    out: list[CheckResult] = []
    stage = crashed_stage(data)
    hint = ""
    if stage in ("load", "start"):
        hint = " while loading the URDF (PyBullet segfaults on duplicate joint names and on several root links; see static.*)"
    crash_msg = f"{data.get('_crash')}{hint}" if stage else ""

    def crashed_here(rule: str) -> bool:
        if stage and STAGE_RULE.get(stage) == rule:
            out.append(
                CheckResult(
                    rule,
                    FAIL,
                    crash_msg,
                    subject=info.path.name,
                    details={"stage": stage, "output_tail": data.get("_stdout", "")[-1500:]},
                )
            )
            return True
        return False

    def missing(rule: str) -> bool:
        if stage and STAGE_ORDER.index(stage) <= STAGE_ORDER.index(
            {v: k for k, v in STAGE_RULE.items()}[rule]
        ):
            out.append(
                CheckResult(
                    rule, SKIP, f"not run: {data.get('_crash')} at an earlier stage ({stage})"
                )
            )
            return True
        return False

    # load
    state_error = data.get("load", {}).get("state_error")
    if state_error and not stage:
        nj = data["load"].get("joints", 0)
        why = data["joints"]["skipped"]
        out.append(
            CheckResult(
                "pybullet.load",
                WARN,
                f"{why}; its joint, dynamic and FK checks are skipped (MuJoCo's rules and "
                "yourdfpy cover them)",
                subject=info.path.name,
                details={"joints": nj, "state_error": state_error},
            )
        )
        out += [CheckResult(r, SKIP, why) for r in RULES[1:]]
        return out
    if not crashed_here("pybullet.load"):
        text = data.get("load", {}).get("output", "")
        static_links = {lk.name for lk in info.links} - info.moving_links()
        # a moving link without <inertial> is a house rule (static.inertial says so); PyBullet's
        # note that it assumes 1 kg for it follows the same severity
        no_inertial = {lk.name for lk in info.links if lk.mass is None}
        warnings, benign = _warnings(text, static_links)
        assumed = [
            w
            for w in warnings
            if BENIGN_NO_INERTIAL in w and w.rsplit("(", 1)[-1].rstrip(")") in no_inertial
        ]
        warnings = [w for w in warnings if w not in assumed]
        if assumed and not warnings:
            out.append(
                CheckResult(
                    "pybullet.load",
                    cfg.opinion,
                    f"PyBullet assumes mass 1 kg for {len(assumed)} moving link(s) without "
                    f"<inertial>: {assumed[0][:160]}",
                    subject=info.path.name,
                    details={"warnings": assumed, "ignored": benign},
                )
            )
        elif warnings:
            out.append(
                CheckResult(
                    "pybullet.load",
                    FAIL,
                    f"PyBullet printed {len(warnings)} warning(s) loading the "
                    f"URDF: {warnings[0][:200]}",
                    subject=info.path.name,
                    details={"warnings": warnings, "ignored": benign},
                )
            )
        else:
            extra = (
                f" ({len(benign)} benign no-inertial warnings on static links ignored)"
                if benign
                else ""
            )
            out.append(
                CheckResult(
                    "pybullet.load",
                    PASS,
                    f"loaded with URDF_USE_INERTIA_FROM_FILE, no warnings{extra}",
                    details={"ignored": benign},
                )
            )
    if missing("pybullet.joint_info") or crashed_here("pybullet.joint_info"):
        pass
    else:
        out += _judge_joints(info, data["joints"], tol)
        out += _judge_damping(data["joints"], cfg.opinion)
    if not (missing("pybullet.passive_limits") or crashed_here("pybullet.passive_limits")):
        out += _judge_passive(info, data, tol)
        if not cfg.skipped("pybullet.rest_drift"):
            out += _judge_drift(data, tol, cfg.opinion)
    if not (missing("pybullet.position_control") or crashed_here("pybullet.position_control")):
        out += _judge_position(info, data, tol)
    if stage == "fk":
        out.append(
            CheckResult(
                "pybullet.fk",
                FAIL,
                f"{crash_msg} while computing forward kinematics",
                subject=info.path.name,
                details={"stage": stage},
            )
        )
    return out


def _warnings(text: str, static_links: set[str]) -> tuple[list[str], list[str]]:
    """Split PyBullet's b3Warning/b3Error messages into real ones and benign ones.

    PyBullet prints "No inertial data for link, ..." and then the link's name as a second
    message from the same source line; that pair is benign for static links of a fixed base.
    """
    parts = re.split(r"(b3(?:Warning|Error)\[[^\]]*\]:)", text)
    msgs: list[tuple[str, str]] = []
    lead = parts[0].strip()
    real: list[str] = [lead] if lead and re.search(r"warn|error|fail", lead, re.IGNORECASE) else []
    for k in range(1, len(parts) - 1, 2):
        msgs.append((parts[k], parts[k + 1].strip()))
    benign: list[str] = []
    i = 0
    while i < len(msgs):
        head, body = msgs[i]
        if BENIGN_NO_INERTIAL in body:
            link = (
                msgs[i + 1][1].splitlines()[0].strip()
                if i + 1 < len(msgs) and msgs[i + 1][0] == head
                else ""
            )
            (benign if link in static_links else real).append(f"{body.splitlines()[0]} ({link})")
            i += 2
            continue
        if any(b in body for b in BENIGN):
            benign.append(body.splitlines()[0][:200])
            # the joint's name follows as a second message from the same source line
            i += 2 if i + 1 < len(msgs) and msgs[i + 1][0] == head else 1
            continue
        real.append(f"{head} {body}".replace("\n", " ")[:300])
        i += 1
    return real, benign


def _judge_joints(info: ModelInfo, jd: dict, tol) -> list[CheckResult]:
    name = "pybullet.joint_info"
    bad = []
    by_name = {j["name"]: j for j in jd["joints"]}
    want = {
        "revolute": "revolute",
        "continuous": "revolute",
        "prismatic": "prismatic",
        "fixed": "fixed",
    }
    for j in info.joints:
        pj = by_name.get(j.name)
        if pj is None:
            bad.append(
                CheckResult(name, FAIL, f"joint {j.name!r} is missing in PyBullet", subject=j.name)
            )
            continue
        got = PB_TYPES.get(pj["type"], str(pj["type"]))
        if want.get(j.type) and got != want[j.type]:
            bad.append(
                CheckResult(
                    name,
                    FAIL,
                    f"joint {j.name!r}: PyBullet type {got}, file {j.type}",
                    subject=j.name,
                )
            )
            continue
        if j.type in ("revolute", "prismatic") and j.limited:
            if abs(pj["lower"] - j.lower) > 1e-9 or abs(pj["upper"] - j.upper) > 1e-9:
                bad.append(
                    CheckResult(
                        name,
                        FAIL,
                        f"joint {j.name!r}: PyBullet limits [{pj['lower']:g}, {pj['upper']:g}], "
                        f"file [{j.lower:g}, {j.upper:g}]",
                        subject=j.name,
                    )
                )
            if j.effort is not None and abs(pj["max_force"] - j.effort) > 1e-9 * max(1, j.effort):
                bad.append(
                    CheckResult(
                        name,
                        FAIL,
                        f"joint {j.name!r}: PyBullet max force {pj['max_force']:g}, file effort "
                        f"{j.effort:g}",
                        subject=j.name,
                    )
                )
            if j.velocity is not None and abs(pj["max_velocity"] - j.velocity) > 1e-9 * max(
                1, j.velocity
            ):
                bad.append(
                    CheckResult(
                        name,
                        FAIL,
                        f"joint {j.name!r}: PyBullet max velocity {pj['max_velocity']:g}, file "
                        f"{j.velocity:g}",
                        subject=j.name,
                    )
                )
        for attr, key in (("damping", "damping"), ("friction", "friction")):
            in_file = getattr(j, attr)
            if (
                j.movable
                and in_file is not None
                and math.isfinite(in_file)
                and abs(pj[key] - in_file) > 1e-9 * max(1.0, abs(in_file))
            ):
                bad.append(
                    CheckResult(
                        name,
                        FAIL,
                        f"joint {j.name!r}: PyBullet {key} {pj[key]:g}, file {attr} {in_file:g}",
                        subject=j.name,
                    )
                )
        if j.movable:
            a = np.asarray(j.axis, float)
            n = np.linalg.norm(a)
            if np.all(np.isfinite(a)) and n > 0:
                # getJointInfo gives the axis in the child's inertial frame, which PyBullet turns to
                # the principal axes of a non-diagonal inertia: rotate it back into the link frame
                R = quat_to_matrix(quat_xyzw_to_wxyz(pj.get("inertial_orn", [0.0, 0.0, 0.0, 1.0])))
                pb_axis = R @ np.asarray(pj["axis"], float)
                ang = math.degrees(
                    math.acos(
                        float(
                            np.clip(
                                np.dot(a / n, pb_axis) / max(np.linalg.norm(pb_axis), 1e-12), -1, 1
                            )
                        )
                    )
                )
                if ang > 1e-3:
                    bad.append(
                        CheckResult(
                            name,
                            FAIL,
                            f"joint {j.name!r}: PyBullet axis {pb_axis.round(6).tolist()} is {ang:.3g} deg "
                            f"from the file's {a.tolist()}",
                            subject=j.name,
                        )
                    )
        lk = info.link(j.child)
        if lk is not None and lk.mass is not None and lk.inertia is not None and lk.mass > 0:
            if abs(pj["mass"] - lk.mass) > tol.match_rel * lk.mass:
                bad.append(
                    CheckResult(
                        name,
                        FAIL,
                        f"link {lk.name!r}: PyBullet mass {pj['mass']:.6g}, file {lk.mass:.6g} "
                        "(inertia from file not honoured?)",
                        subject=lk.name,
                    )
                )
            ev = np.sort(np.linalg.eigvalsh(lk.inertia))
            got_i = np.sort(np.asarray(pj["inertia_diagonal"], float))
            if np.all(ev > 0) and np.max(np.abs(ev - got_i)) > tol.match_rel * ev.max() + 1e-12:
                bad.append(
                    CheckResult(
                        name,
                        FAIL,
                        f"link {lk.name!r}: PyBullet principal inertia {got_i.tolist()}, file "
                        f"{ev.tolist()}",
                        subject=lk.name,
                    )
                )
    n_joints = len(info.joints)
    return bad or [
        CheckResult(
            name,
            PASS,
            f"{n_joints} joints: types, limits, effort, velocity, damping, friction, axes, "
            "masses and inertias match",
        )
    ]


def _judge_passive(info: ModelInfo, data: dict, tol) -> list[CheckResult]:
    name = "pybullet.passive_limits"
    if data["passive"].get("skipped"):
        return [CheckResult(name, SKIP, data["passive"]["skipped"])]
    seen = data["passive"]["range_seen"]
    by_index = {str(j["index"]): j for j in data["joints"]["joints"]}
    bad, n = [], 0
    for idx, (lo, hi) in seen.items():
        pj = by_index[idx]
        fj = info.joint(pj["name"])
        if fj is None or not fj.limited:
            continue
        assert fj.lower is not None and fj.upper is not None  # limited
        n += 1
        rng = fj.upper - fj.lower
        # PyBullet's limits are soft too: a leg falling onto one passes it for a moment
        floor = PYBULLET_LIMIT_SLACK["revolute" if fj.type == "revolute" else "prismatic"]
        t = max(tol.pybullet_limit * rng, tol.reach_abs, floor)
        if lo < fj.lower - t or hi > fj.upper + t:
            bad.append(
                CheckResult(
                    name,
                    FAIL,
                    f"joint {fj.name!r}: with motors off and gravity on it moved over "
                    f"[{lo:.4g}, {hi:.4g}], outside its limits [{fj.lower:g}, {fj.upper:g}] (tol {t:.3g})",
                    subject=fj.name,
                    details={"seen": [lo, hi]},
                )
            )
    return bad or [
        CheckResult(
            name,
            PASS,
            f"{n} limited joints stay within their limits with motors off and gravity on",
        )
    ]


def _judge_drift(data: dict, tol, status: str) -> list[CheckResult]:
    """Each joint left at rest with gravity on and its URDF friction as PyBullet's joint
    friction (a velocity motor, target 0, force = friction) moves less than ``rest_drift`` (m)
    or ``rest_drift_angle`` (rad) in 2 s: a house rule, as in ``mujoco.rest_drift``."""
    name = "pybullet.rest_drift"
    passive = data["passive"]
    if passive.get("skipped"):
        return [CheckResult(name, SKIP, passive["skipped"])]
    drift = passive.get("drift", {})
    if not drift:
        return [CheckResult(name, SKIP, "no revolute/prismatic joint to judge")]
    by_index = {str(j["index"]): j for j in data["joints"]["joints"]}
    bad = []
    for idx, w in drift.items():
        pj = by_index[idx]
        hinge = PB_TYPES.get(pj["type"]) == "revolute"
        limit = tol.rest_drift_angle if hinge else tol.rest_drift
        if w <= limit:
            continue
        amount = f"{math.degrees(w):.2f} deg" if hinge else f"{w * 1000:.1f} mm"
        allowed = f"{math.degrees(limit):.2f} deg" if hinge else f"{limit * 1000:.1f} mm"
        bad.append(
            CheckResult(
                name,
                status,
                f"joint {pj['name']!r} left at rest moves {amount} in 2 s under gravity "
                f"(> {allowed}) with its URDF friction {pj['friction']:.3g} as joint friction: "
                "give it the friction that holds its part",
                subject=pj["name"],
                details={"drift": w, "friction": pj["friction"]},
            )
        )
    return bad or [
        CheckResult(
            name,
            PASS,
            f"{len(drift)} joints stay at rest under gravity for 2 s with their URDF friction "
            f"(largest drift {max(drift.values()):.2g})",
        )
    ]


def _judge_damping(jd: dict, status: str) -> list[CheckResult]:
    """Joint damping PyBullet's explicit integration cannot take at its default step: a house
    rule (`status`), since it shows only with the motors off (torque control) at 1/240 s, and
    community models carry it (kuka_iiwa's joint 7 flips and grows 1.34x per step unpowered)."""
    name = "pybullet.damping"
    modes = jd.get("damping") or {}
    dt = jd.get("dt", 1.0 / 240.0)
    if "max_rate" not in modes:
        return [CheckResult(name, SKIP, "PyBullet's mass matrix of the model is singular")]
    bad = [
        CheckResult(
            name,
            status,
            f"joint {r['name']!r} (damping {r['damping']:.4g}) leads a motion that PyBullet's "
            f"explicit damping makes unstable: each {dt:.4g} s step scales its velocity by "
            f"{1 - r['rate']:.3g} (stable while damping x dt / inertia < "
            f"{DAMPING_RATE_LIMIT:g}); scale the damping by less than "
            f"{DAMPING_RATE_LIMIT / r['rate']:.2g} or step PyBullet faster than "
            f"1/{math.ceil(r['rate'] / DAMPING_RATE_LIMIT / dt)} s",
            subject=r["name"],
            details=r,
        )
        for r in sorted(modes["unstable"], key=lambda r: -r["rate"])
    ]
    return bad or [
        CheckResult(
            name,
            PASS,
            f"joint damping stable under PyBullet's explicit {dt:.4g} s step (largest "
            f"damping x dt / inertia {modes['max_rate']:.3g} < {DAMPING_RATE_LIMIT:g})",
            details=modes,
        )
    ]


def _judge_position(info: ModelInfo, data: dict, tol) -> list[CheckResult]:
    name = "pybullet.position_control"
    if data["position"].get("skipped"):
        return [CheckResult(name, SKIP, data["position"]["skipped"])]
    bad, names = [], set()
    for r in data["position"]["reach"]:
        fj = info.joint(r["name"])
        if fj is None or not fj.limited:
            continue
        assert fj.lower is not None and fj.upper is not None  # limited
        names.add(fj.name)
        t = max(tol.pybullet_reach * (fj.upper - fj.lower), tol.reach_abs)
        if abs(r["final"] - r["target"]) > t:
            bad.append(
                CheckResult(
                    name,
                    FAIL,
                    f"joint {fj.name!r}: position control to its {r['side']} limit "
                    f"{r['target']:g} ended at {r['final']:.4g} (tol {t:.3g}); blocked, or effort too low",
                    subject=fj.name,
                    details=r,
                )
            )
    if not names:
        return [CheckResult(name, SKIP, "no limited joints")]
    return bad or [
        CheckResult(name, PASS, f"position control reaches both limits of {len(names)} joints")
    ]
