"""Static checks: what can be said from the files alone, before any simulator runs.

This module holds the rules on the kinematic tree (names, one tree, joint limits, effort and
velocity, axes) and the inertials, and ``run_static``, which runs every static rule in order:
the rules on numbers are in ``static_numbers``, those on mesh files in ``static_meshes``. Each
rule returns its results; a rule with nothing to report returns one ``pass``.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from sim_checks.config import CheckConfig
from sim_checks.model_info import LIMITED, ModelInfo
from sim_checks.report import FAIL, PASS, WARN, CheckResult
from sim_checks.rules import rule_results, timed_rules
from sim_checks.static_meshes import check_mesh_geometry, check_mesh_paths
from sim_checks.static_numbers import check_finite_numbers, check_number_syntax

# MuJoCo rejects inertias that break the triangle inequality with zero tolerance; we only allow
# for the rounding of our own eigen-decomposition.
TRIANGLE_EPS = 1e-12


def check_unique_names(info: ModelInfo, cfg: CheckConfig) -> list[CheckResult]:
    bad = []
    for kind, names in (
        ("link", [lk.name for lk in info.links]),
        ("joint", [j.name for j in info.joints]),
    ):
        for name, n in Counter(names).items():
            if n > 1:
                bad.append(
                    CheckResult(
                        "static.unique_names",
                        FAIL,
                        f"{kind} name {name!r} is used {n} times; names must be unique "
                        "(PyBullet segfaults on duplicate joint names)",
                        subject=name,
                        details={"kind": kind, "count": n},
                    )
                )
        for name in names:
            if not name:
                bad.append(
                    CheckResult(
                        "static.unique_names",
                        FAIL,
                        f"a {kind} has no name; URDF requires one",
                        subject=kind,
                    )
                )
                break
    if info.format == "mjcf":
        # MJCF allows unnamed bodies and joints; they are labelled body#<id> / joint#<id> here
        unnamed = [lk.name for lk in info.links if not lk.named] + [
            j.name for j in info.joints if not j.named and j.type != "fixed"
        ]
        if unnamed:
            bad.append(
                CheckResult(
                    "static.unique_names",
                    cfg.opinion,
                    f"{len(unnamed)} bodies/joints have no name ({', '.join(unnamed[:6])}"
                    f"{', ...' if len(unnamed) > 6 else ''}); legal in MJCF, but a controller "
                    "or a report can only refer to them by index",
                    subject=unnamed[0],
                    details={"unnamed": unnamed},
                )
            )
    return rule_results("static.unique_names", bad, "link and joint names are unique")


def check_tree(info: ModelInfo) -> list[CheckResult]:
    """One root, every joint connects existing links, each link has at most one parent, no cycle."""
    bad = []
    name = "static.tree"
    links = {lk.name for lk in info.links}
    for j in info.joints:
        for end in ("parent", "child"):
            ln = getattr(j, end)
            if ln not in links and not (info.format == "mjcf" and ln == "world"):
                bad.append(
                    CheckResult(
                        name,
                        FAIL,
                        f"joint {j.name!r}: {end} link {ln!r} does not exist",
                        subject=j.name,
                    )
                )
    # an MJCF body may carry several joints (a 3-DoF hip, a planar root): only URDF is a tree
    parents = Counter(j.child for j in info.joints) if info.format == "urdf" else Counter()
    for ln, n in parents.items():
        if n > 1:
            bad.append(
                CheckResult(
                    name,
                    FAIL,
                    f"link {ln!r} is the child of {n} joints; a link has one parent",
                    subject=ln,
                )
            )
    if info.format == "urdf":
        roots = info.roots()
        if len(roots) != 1:
            bad.append(
                CheckResult(
                    name,
                    FAIL,
                    f"the model has {len(roots)} root links {roots}; a URDF must be one tree "
                    "(connect the extra roots with a joint; PyBullet segfaults on several roots)",
                    subject=",".join(roots),
                    details={"roots": roots},
                )
            )
        by_child = {j.child: j.parent for j in info.joints}
        for lk in info.links:
            seen, cur = set(), lk.name
            while cur in by_child:
                if cur in seen:
                    bad.append(
                        CheckResult(
                            name, FAIL, f"link {lk.name!r} is on a kinematic cycle", subject=lk.name
                        )
                    )
                    break
                seen.add(cur)
                cur = by_child[cur]
    n_j = len([j for j in info.joints if not j.name.endswith("__weld")])
    return rule_results(name, bad, f"one kinematic tree ({len(info.links)} links, {n_j} joints)")


def check_joint_limits(info: ModelInfo, cfg: CheckConfig) -> list[CheckResult]:
    name = "static.joint_limits"
    bad = []
    if info.format == "mjcf":
        # unlimited hinges and slides are legal MJCF (a robot's root, a wheel)
        free = [
            j.name for j in info.joints if j.type in ("continuous", "prismatic") and not j.has_limit
        ]
        if free:
            bad.append(
                CheckResult(
                    name,
                    cfg.opinion,
                    f"{len(free)} hinge/slide joints are unlimited ({', '.join(free[:6])}"
                    f"{', ...' if len(free) > 6 else ''}); legal in MJCF, but no range is "
                    "checked for them",
                    subject=free[0],
                    details={"unlimited": free},
                )
            )
    for j in info.joints:
        if j.type not in LIMITED:
            continue
        if not j.has_limit:
            if info.format == "mjcf":
                continue
            bad.append(
                CheckResult(
                    name,
                    FAIL,
                    f"{j.type} joint {j.name!r} has no <limit>; add lower/upper (MuJoCo silently "
                    "makes it unlimited)",
                    subject=j.name,
                )
            )
            continue
        lo, hi = j.lower, j.upper
        if lo is None or hi is None or not (math.isfinite(lo) and math.isfinite(hi)):
            bad.append(
                CheckResult(
                    name,
                    FAIL,
                    f"joint {j.name!r}: limits [{lo}, {hi}] are not finite",
                    subject=j.name,
                )
            )
        elif lo > hi:
            bad.append(
                CheckResult(
                    name,
                    FAIL,
                    f"joint {j.name!r}: lower {lo:g} > upper {hi:g}; swap them (MuJoCo silently makes "
                    "an inverted limit unlimited)",
                    subject=j.name,
                    details={"lower": lo, "upper": hi},
                )
            )
        elif lo == hi:
            bad.append(
                CheckResult(
                    name,
                    FAIL,
                    f"joint {j.name!r}: lower == upper == {lo:g}, the joint cannot move; make it fixed "
                    "or give it a range",
                    subject=j.name,
                    details={"lower": lo, "upper": hi},
                )
            )
    return rule_results(name, bad, "every revolute/prismatic joint has finite lower < upper")


def check_effort_velocity(info: ModelInfo, cfg: CheckConfig) -> list[CheckResult]:
    name = "static.effort_velocity"
    if info.format != "urdf":
        return [
            CheckResult(name, PASS, "MJCF has no joint effort/velocity limits (not applicable)")
        ]
    bad = []
    for j in info.joints:
        if j.type not in LIMITED and j.type != "continuous":
            continue
        if j.type == "continuous" and not j.has_limit:
            continue
        for attr in ("effort", "velocity"):
            v = getattr(j, attr)
            if v is None or not math.isfinite(v) or v <= 0:
                what = f"<limit> has no {attr}" if v is None else f"{attr}={v:g}"
                bad.append(
                    CheckResult(
                        name,
                        cfg.opinion,
                        f"joint {j.name!r}: {what}; write {attr} > 0 (yourdfpy requires it, PyBullet motors use "
                        f"it as their {'force' if attr == 'effort' else 'speed'} limit)",
                        subject=j.name,
                        details={attr: v},
                    )
                )
    return rule_results(name, bad, "every movable joint has effort > 0 and velocity > 0")


def check_axes(info: ModelInfo, tol: float) -> list[CheckResult]:
    name = "static.joint_axes"
    bad = []
    for j in info.joints:
        if not j.movable:
            continue
        a = np.asarray(j.axis, dtype=float)
        n = float(np.linalg.norm(a)) if np.all(np.isfinite(a)) else float("nan")
        if not np.all(np.isfinite(a)):
            bad.append(
                CheckResult(
                    name, FAIL, f"joint {j.name!r}: axis {a.tolist()} is not finite", subject=j.name
                )
            )
        elif n < 1e-9:
            bad.append(
                CheckResult(
                    name,
                    FAIL,
                    f"joint {j.name!r}: axis is zero; give a unit direction",
                    subject=j.name,
                )
            )
        elif abs(n - 1.0) > tol:
            # MJCF normalises axes by design; URDF readers differ (yourdfpy does not normalise)
            status = WARN if info.format == "mjcf" else FAIL
            bad.append(
                CheckResult(
                    name,
                    status,
                    f"joint {j.name!r}: axis {a.tolist()} has norm {n:.6g}, not 1; write the unit vector",
                    subject=j.name,
                    details={"norm": n},
                )
            )
    return rule_results(name, bad, "every movable joint axis is a finite unit vector")


def inertia_problem(mass: float | None, inertia: np.ndarray | None) -> str | None:
    """Why (mass, inertia) is not physical, or None. inertia: [3, 3] about the COM."""
    if mass is None:
        return "has no <inertial>; add mass and inertia (PyBullet would assume 1 kg, MuJoCo infers it from geoms)"
    if not math.isfinite(mass) or mass <= 0:
        return f"mass {mass} must be > 0"
    if inertia is None:
        return "has no <inertia>"
    I = np.asarray(inertia, dtype=float)
    if not np.all(np.isfinite(I)):
        return "inertia is not finite"
    ev = np.sort(np.linalg.eigvalsh(0.5 * (I + I.T)))
    if ev[0] <= 0:
        return f"inertia is not positive definite (principal moments {ev.tolist()})"
    a, b, c = ev
    if a + b < c * (1 - TRIANGLE_EPS):
        return (
            f"principal moments {[float(f'{x:.6g}') for x in ev]} violate the triangle inequality "
            f"({a:.6g} + {b:.6g} < {c:.6g}); no rigid body has this inertia (MuJoCo rejects it)"
        )
    return None


def check_inertial(info: ModelInfo, cfg: CheckConfig) -> list[CheckResult]:
    """Every moving link: mass > 0, positive-definite inertia meeting the triangle inequality.

    URDF values are re-read from the file (not from a simulator that might have fixed them).
    A massless link welded by fixed joints to a massive moving link is allowed.
    """
    name = "static.inertial"
    if info.format != "urdf":
        return [
            CheckResult(
                name, PASS, "MJCF inertias are checked on the compiled model (mujoco.model_matches)"
            )
        ]
    moving = info.moving_links()
    by_child = {j.child: j for j in info.joints}
    bad = []
    for lk in info.links:
        declared = lk.mass is not None
        if lk.name not in moving and not declared:
            continue
        j = by_child.get(lk.name)
        welded_child = j is not None and j.type == "fixed"
        # a frame link on a fixed joint (a tool point, a flange) may say mass 0: it adds
        # nothing to the link it is welded to (its inertia goes with its zero mass)
        frame = lk.mass == 0
        if welded_child and (not declared or frame):
            continue
        why = inertia_problem(lk.mass, lk.inertia)
        if why:
            # no <inertial> at all is a choice (the simulator supplies one), not a broken value
            status = FAIL if lk.name in moving else WARN
            if not declared:
                status = cfg.opinion if lk.name in moving else WARN
            bad.append(
                CheckResult(
                    name,
                    status,
                    f"link {lk.name!r} {why}" + ("" if lk.name in moving else " (static link)"),
                    subject=lk.name,
                    details={
                        "mass": lk.mass,
                        "inertia": None if lk.inertia is None else lk.inertia.tolist(),
                    },
                )
            )
    return rule_results(
        name, bad, f"{len(moving)} moving links have mass > 0 and a physical inertia"
    )


def run_static(info: ModelInfo, cfg: CheckConfig) -> list[CheckResult]:
    rules = [
        ("static.finite_numbers", lambda: check_finite_numbers(info)),
        ("static.number_syntax", lambda: check_number_syntax(info)),
        ("static.unique_names", lambda: check_unique_names(info, cfg)),
        ("static.tree", lambda: check_tree(info)),
        ("static.joint_limits", lambda: check_joint_limits(info, cfg)),
        ("static.effort_velocity", lambda: check_effort_velocity(info, cfg)),
        ("static.joint_axes", lambda: check_axes(info, cfg.tolerances.axis_unit)),
        ("static.inertial", lambda: check_inertial(info, cfg)),
        ("static.mesh_paths", lambda: check_mesh_paths(info, cfg)),
        ("static.mesh_geometry", lambda: check_mesh_geometry(info)),
    ]
    return timed_rules(rules, cfg)
