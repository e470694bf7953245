"""yourdfpy checks (validation, mesh references) and the three-way forward-kinematics comparison."""

from __future__ import annotations

import logging
import math
import re
import warnings
from pathlib import Path

import numpy as np

from sim_checks.config import CheckConfig
from sim_checks.model_info import ModelInfo
from sim_checks.report import FAIL, PASS, SKIP, WARN, CheckResult

RULES = ("yourdfpy.validate", "yourdfpy.mesh_refs", "yourdfpy.fk_agreement")


def fk_samples(info: ModelInfo, n: int, seed: int) -> list[dict[str, float]]:
    """n seeded random configurations inside the limits (continuous joints in [-pi, pi])."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        s = {}
        for j in info.movable_joints:
            if j.limited:
                assert j.lower is not None and j.upper is not None  # limited
                s[j.name] = float(rng.uniform(j.lower, j.upper))
            elif j.type == "continuous":
                s[j.name] = float(rng.uniform(-math.pi, math.pi))
        # a <mimic> joint follows its master (yourdfpy applies this; MuJoCo and PyBullet are
        # handed the same values explicitly)
        for j in info.movable_joints:
            if j.mimic and j.mimic[0] in s:
                master, mult, off = j.mimic
                s[j.name] = mult * s[master] + off
        out.append(s)
    return out


class _Collect(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.records: list[str] = []

    def emit(self, record):
        self.records.append(record.getMessage())


def load_yourdfpy(info: ModelInfo):
    """yourdfpy's URDF, read with the same lenient prelude and mesh resolution as the rules."""
    import io

    import yourdfpy

    from sim_checks.model_info import model_bytes, resolve_mesh

    path = info.path

    def resolve(fname: str) -> str:
        p = resolve_mesh(path.parent, fname, info.package_paths)
        return str(p) if p is not None else fname

    source = io.BytesIO(model_bytes(path)[0]) if info.xml_notes else str(path)
    log = logging.getLogger("yourdfpy")
    h = _Collect()
    log.addHandler(h)
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")  # a zero/NaN axis makes trimesh divide by zero
            urdf = yourdfpy.URDF.load(
                source,
                mesh_dir=str(path.parent),
                filename_handler=resolve,
                build_scene_graph=True,
                load_meshes=False,
                build_collision_scene_graph=False,
                load_collision_meshes=False,
            )
    finally:
        log.removeHandler(h)
    return urdf, h.records


# yourdfpy's validation demands effort and velocity on every <limit>; PyBullet and MuJoCo do
# not, so (like static.effort_velocity) that alone is a house rule
_LIMIT_ATTRS = re.compile(r"<limit> of joint is missing attribute '(effort|velocity)'")


def check_validate(urdf, load_log: list[str], cfg: CheckConfig) -> list[CheckResult]:
    name = "yourdfpy.validate"
    ok = urdf.validate()
    errs = [str(e) for e in getattr(urdf, "_errors", [])]
    if not ok and errs and all(_LIMIT_ATTRS.search(e) for e in errs):
        return [
            CheckResult(
                name,
                cfg.opinion,
                f"yourdfpy wants effort/velocity on every <limit>: {errs[0]}",
                details={"errors": errs},
            )
        ]
    if not ok:
        return [
            CheckResult(
                name,
                FAIL,
                f"yourdfpy rejects the URDF: {errs[0] if errs else 'invalid'}",
                details={"errors": errs},
            )
        ]
    if load_log:
        return [
            CheckResult(
                name,
                WARN,
                f"yourdfpy logged while loading: {load_log[0][:200]}",
                details={"log": load_log},
            )
        ]
    return [CheckResult(name, PASS, "yourdfpy validates the URDF")]


def check_mesh_refs(urdf, info: ModelInfo) -> list[CheckResult]:
    name = "yourdfpy.mesh_refs"
    bad = []
    n = 0
    for link in urdf.robot.links:
        for role, items in (("visual", link.visuals), ("collision", link.collisions)):
            for it in items:
                mesh = it.geometry.mesh if it.geometry is not None else None
                if mesh is None:
                    continue
                n += 1
                resolved = urdf._filename_handler(fname=mesh.filename)
                if not Path(resolved).is_file():
                    bad.append(
                        CheckResult(
                            name,
                            FAIL,
                            f"link {link.name!r} {role} mesh {mesh.filename!r} does not resolve "
                            f"(yourdfpy looked for {resolved})",
                            subject=mesh.filename,
                            details={"link": link.name, "resolved": str(resolved)},
                        )
                    )
    return bad or [CheckResult(name, PASS, f"{n} mesh references resolve")]


def yourdfpy_frames(
    urdf, samples: list[dict[str, float]], links: list[str]
) -> list[dict[str, np.ndarray]]:
    """Link frames relative to yourdfpy's base link, from yourdfpy's own joint transforms
    (``_forward_kinematics_joint``, mimic joints included) composed down the tree: a scene
    graph query per link is far slower on long chains."""
    root = urdf.base_link
    actuated = list(urdf.actuated_joint_names)
    children: dict[str, list] = {}
    for j in urdf.robot.joints:
        children.setdefault(j.parent, []).append(j)
    out = []
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")  # a zero/NaN axis makes trimesh divide by zero
        for s in samples:
            urdf.update_cfg(np.array([s.get(jn, 0.0) for jn in actuated], dtype=float))
            frames = {root: np.eye(4)}
            todo = [root]
            while todo:
                parent = todo.pop()
                for j in children.get(parent, []):
                    if j.child in frames:
                        continue
                    q = s.get(j.name) if j.mimic is None else None
                    matrix, _ = urdf._forward_kinematics_joint(j, q=q)
                    frames[j.child] = frames[parent] @ np.asarray(matrix, float)
                    todo.append(j.child)
            out.append({ln: frames[ln] for ln in links if ln in frames})
    return out


def compare_frames(
    named: dict[str, list[dict[str, np.ndarray]] | None], samples, tol: float
) -> list[CheckResult]:
    """Worst position / rotation disagreement between every pair of libraries."""
    name = "yourdfpy.fk_agreement"
    avail = {k: v for k, v in named.items() if v is not None}
    if len(avail) < 2:
        missing = sorted(set(named) - set(avail))
        return [
            CheckResult(name, SKIP, f"fewer than two libraries produced FK (missing {missing})")
        ]
    keys = sorted(avail)
    # PyBullet keeps poses in float32: its rounding grows with the distance from the root,
    # so the tolerance does too (tol at the root, 2 tol one meter out)
    worst = (0.0, "", "", -1, "", 0.0)
    for a_i, a in enumerate(keys):
        for b in keys[a_i + 1 :]:
            for k, (fa, fb) in enumerate(zip(avail[a], avail[b])):
                for ln in fa:
                    if ln not in fb:
                        continue
                    Ta, Tb = fa[ln], fb[ln]
                    dp = float(np.linalg.norm(Ta[:3, 3] - Tb[:3, 3]))
                    R = Ta[:3, :3].T @ Tb[:3, :3]
                    # atan2 form: acos((tr - 1) / 2) loses half the digits near zero angle
                    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
                    dr = math.atan2(float(np.linalg.norm(w)) / 2, (float(np.trace(R)) - 1) / 2)
                    err = max(dp, dr)
                    allowed = tol * (1.0 + float(np.linalg.norm(Ta[:3, 3])))
                    if not math.isfinite(err):
                        err = math.inf
                    if err / allowed > worst[0]:
                        worst = (err / allowed, a, b, k, ln, err)
    _, a, b, k, ln, err = worst
    det = {
        "libraries": keys,
        "samples": len(samples),
        "max_error": err,
        "worst": {"pair": [a, b], "sample": k, "link": ln, "q": samples[k] if k >= 0 else {}},
    }
    if worst[0] > 1.0:
        return [
            CheckResult(
                name,
                FAIL,
                f"link {ln!r}: {a} and {b} disagree by {err:.3g} (> {tol:g} x (1 + distance "
                f"from the root in m)) at joint values "
                f"{ {j: round(v, 4) for j, v in list(samples[k].items())[:8]} }",
                subject=ln,
                details=det,
            )
        ]
    return [
        CheckResult(
            name,
            PASS,
            f"{'/'.join(keys)} agree to {err:.2g} (<= {tol:g}) over {len(samples)} random poses",
            details=det,
        )
    ]


def run_yourdfpy(info: ModelInfo, cfg: CheckConfig):
    """Returns (results, loaded URDF or None)."""
    from sim_checks.rules import timed_rules

    if info.format != "urdf":
        return [
            CheckResult(r, SKIP, "yourdfpy checks need a URDF")
            for r in RULES[:2]
            if not cfg.skipped(r)
        ], None
    try:
        urdf, log = load_yourdfpy(info)
    except Exception as e:  # noqa: BLE001
        # a PyBullet extension yourdfpy does not know (<capsule>) is yourdfpy's limit, not the
        # file's: the simulators still load it
        unknown_tag = "Unknown tag" in str(e)
        res = [
            CheckResult(
                "yourdfpy.validate",
                WARN if unknown_tag else FAIL,
                f"yourdfpy cannot load it: {type(e).__name__}: {e}"
                + ("; not a URDF element, but PyBullet reads it" if unknown_tag else ""),
            )
        ]
        res += [
            CheckResult("yourdfpy.mesh_refs", SKIP, "skipped: yourdfpy could not load the URDF")
        ]
        return [r for r in res if not cfg.skipped(r.name)], None
    rules = [
        ("yourdfpy.validate", lambda: check_validate(urdf, log, cfg)),
        ("yourdfpy.mesh_refs", lambda: check_mesh_refs(urdf, info)),
    ]
    return timed_rules(rules, cfg), urdf
