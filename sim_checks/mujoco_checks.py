"""MuJoCo checks: compile cleanly, match the file, no deep penetration at rest or at the limits,
limits reachable and respected, and a seeded random-actuation run that stays stable.

URDF is compiled with ``<mujoco><compiler discardvisual="false" fusestatic="false"/></mujoco>``
injected when absent (MuJoCo's URDF import otherwise drops visuals and fuses static links, so
bodies would no longer be the file's links). MuJoCo hides divergence by resetting the state
(NaN autoreset), so stability is judged from ``data.warning`` as well as the state.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sim_checks.config import CheckConfig, Tolerances
from sim_checks.model_info import ModelInfo
from sim_checks.mujoco_model import (
    capture_warnings,
)
from sim_checks.report import FAIL, PASS, SKIP, WARN, CheckResult

if TYPE_CHECKING:
    import mujoco


@dataclass
class MjLoaded:
    model: mujoco.MjModel | None
    warnings: list[str] = field(default_factory=list)
    error: str | None = None
    injected: bool = False
    python_warnings: list[str] = field(default_factory=list)
    visual_error: str | None = None  # why the URDF's visuals were left out, if they were


def urdf_for_mujoco(info: ModelInfo, drop_visuals: bool = False) -> tuple[str, bool, str | None]:
    """URDF text with the compiler flags MuJoCo needs; returns (xml, injected, meshdir).

    Mesh URIs (``package://``) and absolute paths become the files they resolve to, and visual
    meshes MuJoCo cannot read (.dae, .ply) are left out (they do not affect physics)."""
    from lxml import etree

    from sim_checks.model_info import parse_xml, resolve_mesh
    from sim_checks.static_meshes import MESH_EXTENSIONS

    root = parse_xml(info.path).getroot()
    for m in root.iter("mesh"):
        fn = m.get("filename", "")
        p = resolve_mesh(info.path.parent, fn, info.package_paths)
        geom = m.getparent().getparent() if m.getparent() is not None else None
        if (
            p is not None
            and (drop_visuals or p.suffix.lower() not in MESH_EXTENSIONS)
            and geom is not None
            and geom.tag == "visual"
        ):
            geom.getparent().remove(geom)
            continue
        if p is not None and fn != str(p) and ("://" in fn or Path(fn).is_absolute()):
            m.set("filename", str(p))
    mj = root.find("mujoco")
    injected = False
    if mj is None:
        mj = etree.SubElement(root, "mujoco")
        injected = True
    comp = mj.find("compiler")
    if comp is None:
        comp = etree.SubElement(mj, "compiler")
        injected = True
    for k in ("discardvisual", "fusestatic"):
        if comp.get(k) is None:
            comp.set(k, "false")
            injected = True
    meshdir = comp.get("meshdir")
    return etree.tostring(root, encoding="unicode"), injected, meshdir


def compile_spec(info: ModelInfo, drop_visuals: bool = False):
    """MjSpec of the model, ready to compile (URDF: flags injected, meshes resolved)."""
    import mujoco

    if info.format == "urdf":
        xml, injected, meshdir = urdf_for_mujoco(info, drop_visuals)
        spec = mujoco.MjSpec.from_string(xml)
        # loading from a string: resolve meshes against the URDF's folder explicitly
        spec.meshdir = str((info.path.parent / (meshdir or "")).resolve())
        return spec, injected
    return mujoco.MjSpec.from_file(str(info.path)), False


# A Python warning printed while MuJoCo loads (a DeprecationWarning from a binding) is not a
# MuJoCo warning about the model: it is kept in the details, never failed.
_PY_WARNING = re.compile(r"^\S+:\d+: \w*Warning: |^\s+warnings\.warn\(")


def load(info: ModelInfo, probe_timeout: float = 120.0) -> MjLoaded:
    """Parse and compile, capturing warnings of both steps (the URDF reader warns at parse).

    The compile (and a first forward step) runs once in a child process first: MuJoCo aborts
    or segfaults on some malformed inputs, which must become a failed ``mujoco.compile``."""
    import warnings

    from sim_checks._capture import captured_fds

    crash = probe_compile(info, probe_timeout)
    if crash:
        return MjLoaded(model=None, error=crash)
    msgs: list[str] = []
    printed: list[str] = []
    try:
        with (
            captured_fds() as printed,
            capture_warnings() as msgs,
            warnings.catch_warnings(record=True) as py_warnings,
        ):
            warnings.simplefilter("always")
            try:
                spec, injected = compile_spec(info)
                model = spec.compile()
                visual_error = None
            except Exception as e:
                if info.format != "urdf":
                    raise
                # MuJoCo drops URDF visuals by default; a visual mesh it cannot use (flat,
                # broken normals) is no defect of the physics: compile without visuals
                visual_error = str(e).strip()
                spec, injected = compile_spec(info, drop_visuals=True)
                model = spec.compile()
        loaded = MjLoaded(model=model, warnings=_dedup(msgs, printed), injected=injected)
        loaded.visual_error = visual_error
    except Exception as e:  # noqa: BLE001
        loaded = MjLoaded(model=None, error=str(e).strip(), warnings=_dedup(msgs, printed))
        py_warnings = []
    loaded.python_warnings = [str(w.message) for w in py_warnings]
    return loaded


def probe_compile(info: ModelInfo, timeout: float) -> str | None:
    """Compile and take one forward step in a child process; why it died, or None."""
    import signal
    import subprocess
    import sys

    code = (
        "import sys, mujoco\n"
        "from sim_checks.model_info import read_model\n"
        "from sim_checks.mujoco_checks import compile_spec\n"
        "from pathlib import Path\n"
        "pp = tuple(tuple(a.split('=', 1)) for a in sys.argv[2:])\n"
        "info = read_model(Path(sys.argv[1]), pp)\n"
        "try:\n"
        "    m = compile_spec(info)[0].compile()\n"
        "except Exception:\n"
        "    sys.exit(0)\n"  # a compile error is reported by the in-process compile
        "d = mujoco.MjData(m)\n"
        "mujoco.mj_forward(m, d)\n"
        "mujoco.mj_step(m, d)\n"
    )
    args = [f"{n}={d}" for n, d in info.package_paths]
    try:
        proc = subprocess.run(
            [sys.executable, "-c", code, str(info.path), *args],
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return f"MuJoCo did not compile it within {timeout:g} s (killed)"
    if proc.returncode < 0:
        try:
            sig = signal.Signals(-proc.returncode).name
        except ValueError:
            sig = f"signal {-proc.returncode}"
        return f"MuJoCo crashed ({sig}) compiling or stepping it; nothing else was run in MuJoCo"
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or [""]
        return f"MuJoCo's compile process failed (exit {proc.returncode}): {tail[0][:300]}"
    return None


def _dedup(msgs: list[str], printed: list[str]) -> list[str]:
    lines = [ln for text in printed for ln in text.splitlines() if ln.strip()]
    lines = [ln.strip() for ln in lines if not _PY_WARNING.match(ln)]
    return list(dict.fromkeys(m.removeprefix("WARNING: ") for m in msgs + lines))


# ---------------------------------------------------------------------------------------------
# small helpers on a compiled model


# ---------------------------------------------------------------------------------------------
# rules (contacts: mujoco_contacts.py; limits: mujoco_reach.py; stability: mujoco_stability.py)


def check_compile(info: ModelInfo, loaded: MjLoaded) -> list[CheckResult]:
    name = "mujoco.compile"
    if loaded.model is None:
        return [
            CheckResult(
                name,
                FAIL,
                f"{info.path.name} does not compile in MuJoCo: {loaded.error}",
                subject=info.path.name,
                details={"error": loaded.error},
            )
        ]
    m = loaded.model
    note = " (compiler discardvisual/fusestatic=false injected)" if loaded.injected else ""
    py = {"python_warnings": loaded.python_warnings} if loaded.python_warnings else {}
    if loaded.warnings:
        return [
            CheckResult(
                name,
                FAIL,
                f"compiled with {len(loaded.warnings)} warning(s): {loaded.warnings[0]}",
                subject=info.path.name,
                details={"warnings": loaded.warnings},
            )
        ]
    if loaded.visual_error:
        return [
            CheckResult(
                name,
                WARN,
                f"compiled without the URDF's visuals (MuJoCo's default): with them it fails: "
                f"{loaded.visual_error}",
                subject=info.path.name,
                details={"visual_error": loaded.visual_error, **py},
            )
        ]
    return [
        CheckResult(
            name,
            PASS,
            f"compiled: {m.nbody} bodies, {m.njnt} joints, {m.ngeom} geoms{note}",
            details={"nbody": m.nbody, "njnt": m.njnt, "ngeom": m.ngeom, **py},
        )
    ]


def check_model_matches(info: ModelInfo, m, tol: Tolerances) -> list[CheckResult]:
    """The compiled model says what the file says: joint types, limited, ranges, axes, masses."""
    import mujoco

    name = "mujoco.model_matches"
    bad: list[CheckResult] = []
    want_type = {
        "revolute": mujoco.mjtJoint.mjJNT_HINGE,
        "continuous": mujoco.mjtJoint.mjJNT_HINGE,
        "prismatic": mujoco.mjtJoint.mjJNT_SLIDE,
        "floating": mujoco.mjtJoint.mjJNT_FREE,
        "ball": mujoco.mjtJoint.mjJNT_BALL,
    }
    for j in info.joints:
        if j.type == "fixed" or j.type not in want_type:
            continue
        jid = (
            j.index
            if j.index is not None
            else mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j.name)
        )
        if jid >= m.njnt:
            jid = -1
        if jid < 0:
            bad.append(
                CheckResult(
                    name,
                    FAIL,
                    f"joint {j.name!r} is missing from the compiled model",
                    subject=j.name,
                )
            )
            continue
        if int(m.jnt_type[jid]) != int(want_type[j.type]):
            bad.append(
                CheckResult(
                    name,
                    FAIL,
                    f"joint {j.name!r}: file says {j.type}, MuJoCo compiled "
                    f"{mujoco.mjtJoint(m.jnt_type[jid]).name}",
                    subject=j.name,
                )
            )
            continue
        if j.type in ("revolute", "prismatic"):
            if j.has_limit and not m.jnt_limited[jid]:
                bad.append(
                    CheckResult(
                        name,
                        FAIL,
                        f"joint {j.name!r}: the file limits it to [{j.lower:g}, {j.upper:g}] but MuJoCo compiled it "
                        "UNLIMITED (an inverted, equal or non-finite limit is silently dropped)",
                        subject=j.name,
                        details={"lower": j.lower, "upper": j.upper},
                    )
                )
                continue
            if j.limited and m.jnt_limited[jid]:
                assert j.lower is not None and j.upper is not None  # limited
                r = m.jnt_range[jid]
                if abs(r[0] - j.lower) > 1e-9 * max(1, abs(j.lower)) or abs(
                    r[1] - j.upper
                ) > 1e-9 * max(1, abs(j.upper)):
                    bad.append(
                        CheckResult(
                            name,
                            FAIL,
                            f"joint {j.name!r}: range [{r[0]:g}, {r[1]:g}] compiled, "
                            f"[{j.lower:g}, {j.upper:g}] in the file",
                            subject=j.name,
                        )
                    )
        dof = m.jnt_dofadr[jid]
        for attr, arr, label in (
            ("damping", m.dof_damping, "damping"),
            ("friction", m.dof_frictionloss, "frictionloss"),
        ):
            want = getattr(j, attr)
            if (
                want is not None
                and math.isfinite(want)
                and abs(float(arr[dof]) - want) > 1e-9 * max(1.0, abs(want))
            ):
                bad.append(
                    CheckResult(
                        name,
                        FAIL,
                        f"joint {j.name!r}: compiled {label} {float(arr[dof]):g}, file {attr} "
                        f"{want:g}",
                        subject=j.name,
                    )
                )
        a = np.asarray(j.axis, float)
        n = np.linalg.norm(a)
        comparable = j.has_axis or info.format == "urdf"  # URDF default axis is (1, 0, 0)
        if (
            comparable
            and j.type in ("revolute", "continuous", "prismatic")
            and np.all(np.isfinite(a))
            and n > 0
        ):
            ang = math.degrees(math.acos(float(np.clip(np.dot(a / n, m.jnt_axis[jid]), -1, 1))))
            if ang > 1e-4:
                bad.append(
                    CheckResult(
                        name,
                        FAIL,
                        f"joint {j.name!r}: compiled axis {m.jnt_axis[jid].tolist()} is "
                        f"{ang:.3g} deg from the file's {a.tolist()}",
                        subject=j.name,
                    )
                )
    # masses and inertias
    moving = info.moving_links()
    for lk in info.links:
        bid = (
            lk.index
            if lk.index is not None
            else mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, lk.name)
        )
        if bid >= m.nbody:
            bid = -1
        if bid < 0:
            if info.format == "urdf":
                bad.append(
                    CheckResult(
                        name,
                        FAIL,
                        f"link {lk.name!r} has no body in the compiled model",
                        subject=lk.name,
                    )
                )
            continue
        if info.format == "urdf" and lk.mass is not None and lk.mass > 0 and lk.inertia is not None:
            bm = float(m.body_mass[bid])
            if abs(bm - lk.mass) > tol.match_rel * max(lk.mass, 1e-12):
                bad.append(
                    CheckResult(
                        name,
                        FAIL,
                        f"link {lk.name!r}: compiled mass {bm:.6g} kg, file {lk.mass:.6g} kg",
                        subject=lk.name,
                    )
                )
            ev = np.sort(np.linalg.eigvalsh(lk.inertia))
            mi = np.sort(np.asarray(m.body_inertia[bid], float))
            if (
                np.all(ev > 0)
                and np.max(np.abs(ev - mi)) > tol.match_rel * max(ev.max(), 1e-12) + 1e-12
            ):
                bad.append(
                    CheckResult(
                        name,
                        FAIL,
                        f"link {lk.name!r}: compiled principal inertia {mi.tolist()}, "
                        f"file {ev.tolist()}",
                        subject=lk.name,
                    )
                )
        if info.format == "mjcf" and lk.name in moving:
            # a massless frame body (joints, sites or children, no geoms of its own) is how MJCF
            # builds multi-DoF joints and mounts: what counts is the mass it moves. A body
            # without a joint of its own (a camera or wrist frame, a finger pad) is welded to
            # its moving parent, which carries its mass: MuJoCo asks mass only of bodies with
            # degrees of freedom, and so does this rule
            bm, sub = float(m.body_mass[bid]), float(m.body_subtreemass[bid])
            if not int(m.body_dofnum[bid]):
                continue
            if not sub > 0:
                bad.append(
                    CheckResult(
                        name,
                        FAIL,
                        f"moving body {lk.name!r} and everything it carries have mass {sub:g}",
                        subject=lk.name,
                    )
                )
            elif not bm > 0 and lk.n_collision:
                bad.append(
                    CheckResult(
                        name,
                        WARN,
                        f"moving body {lk.name!r} has collision geoms but mass {bm:g} (its "
                        f"children carry {sub:g} kg); give its geoms a density or mass",
                        subject=lk.name,
                    )
                )
    n_j = len([j for j in info.joints if j.type != "fixed"])
    return bad or [
        CheckResult(
            name, PASS, f"{n_j} joints (type, limited, range, axis) and masses match the file"
        )
    ]


def _quiet(rule, *args) -> list[CheckResult]:
    """Run a simulating rule with MuJoCo's step warnings captured into the results' details
    (they would otherwise be printed; data.warning carries the verdict)."""
    with capture_warnings() as msgs:
        res = rule(*args)
    if msgs:
        for r in res:
            r.details.setdefault("mujoco_messages", list(dict.fromkeys(msgs))[:5])
    return res


def run_mujoco(info: ModelInfo, cfg: CheckConfig) -> tuple[list[CheckResult], object | None]:
    from sim_checks.mujoco_contacts import check_limit_penetration, check_rest_penetration
    from sim_checks.mujoco_drift import check_rest_drift
    from sim_checks.mujoco_reach import check_reachability
    from sim_checks.mujoco_stability import check_stability
    from sim_checks.rules import timed_rules

    loaded = load(info, cfg.pybullet_timeout)
    urdf = info.format == "urdf"
    results = timed_rules([("mujoco.compile", lambda: check_compile(info, loaded))], cfg)
    m = loaded.model
    rules = [
        ("mujoco.model_matches", lambda: check_model_matches(info, m, cfg.tolerances)),
        ("mujoco.rest_penetration", lambda: check_rest_penetration(m, cfg, urdf)),
        ("mujoco.limit_penetration", lambda: check_limit_penetration(m, cfg, urdf)),
        ("mujoco.reachability", lambda: _quiet(check_reachability, m, cfg, urdf)),
        ("mujoco.stability", lambda: _quiet(check_stability, m, cfg)),
        ("mujoco.rest_drift", lambda: _quiet(check_rest_drift, m, cfg, urdf)),
    ]
    if m is None:
        results += [
            CheckResult(n, SKIP, "skipped: the model did not compile in MuJoCo")
            for n, _ in rules
            if not cfg.skipped(n)
        ]
        return results, None
    results += timed_rules(rules, cfg)
    return results, m
