"""PyBullet checks, measured in a subprocess (``_pybullet_worker``) and judged in
``pybullet_judge``.

A crash (segfault) or hang of PyBullet becomes a failed ``pybullet.load`` (or whichever stage
was running), never a crash of the checker.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from sim_checks.config import CheckConfig
from sim_checks.model_info import ModelInfo
from sim_checks.pybullet_judge import RULES, judge
from sim_checks.report import FAIL, SKIP, CheckResult
from structuregs.geometry import quat_to_matrix, quat_xyzw_to_wxyz


def loadable_urdf(info: ModelInfo, folder: Path) -> Path:
    """The URDF to hand a loader: the file itself, or, when it needs the lenient prelude or has
    mesh URIs/absolute paths, a repaired copy in `folder` with every mesh path made absolute
    (resolved as the static rules resolve them)."""
    from lxml import etree

    from sim_checks.model_info import is_uri, parse_xml, resolve_mesh

    needs = bool(info.xml_notes) or any(
        is_uri(mr.filename) for lk in info.links for mr in lk.meshes
    )
    if not needs:
        return info.path
    root = parse_xml(info.path).getroot()
    for m in root.iter("mesh"):
        p = resolve_mesh(info.path.parent, m.get("filename", ""), info.package_paths)
        if p is not None:
            m.set("filename", str(p))
    out = folder / info.path.name
    out.write_bytes(etree.tostring(root, xml_declaration=True, encoding="utf-8"))
    return out


def run_worker(info: ModelInfo, fk_samples: list[dict[str, float]], cfg: CheckConfig) -> dict:
    """Run the worker; returns {stage: data} plus '_crash' / '_stdout' keys."""
    tol = cfg.tolerances
    with tempfile.TemporaryDirectory(prefix="sim_checks_pb_") as tmp:
        req = Path(tmp) / "request.json"
        out = Path(tmp) / "out.jsonl"
        req.write_text(
            json.dumps(
                {
                    "urdf": str(loadable_urdf(info, Path(tmp)).resolve()),
                    "fk_samples": fk_samples,
                    "passive_seconds": min(2.0, max(0.5, cfg.duration)),
                    "reach_frac": tol.pybullet_reach,
                    "reach_abs": tol.reach_abs,
                    "drift_limits": [tol.rest_drift_angle, tol.rest_drift],
                }
            )
        )
        out.touch()
        crash = None
        try:
            proc = subprocess.run(
                [sys.executable, "-m", "sim_checks._pybullet_worker", str(req), str(out)],
                capture_output=True,
                text=True,
                timeout=cfg.pybullet_timeout,
                check=False,  # a crash is a result, judged below
            )
            rc = proc.returncode
            text = (proc.stdout or "") + (proc.stderr or "")
            if rc < 0:
                try:
                    sig = signal.Signals(-rc).name
                except ValueError:
                    sig = f"signal {-rc}"
                crash = f"PyBullet crashed ({sig})"
            elif rc != 0:
                tail = text.strip().splitlines()[-1:] or [""]
                crash = f"PyBullet worker exited with code {rc}: {tail[0][:300]}"
        except subprocess.TimeoutExpired as e:
            crash = f"PyBullet did not finish within {cfg.pybullet_timeout:g} s (killed)"
            text = (
                (e.stdout or b"").decode("utf-8", "replace")
                if isinstance(e.stdout, bytes)
                else (e.stdout or "")
            )
        data: dict = {}
        for line in out.read_text().splitlines():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            data[rec.pop("stage")] = rec
        data["_crash"] = crash
        data["_stdout"] = text[-4000:]
        return data


def fk_from_worker(data: dict) -> list[dict[str, np.ndarray]] | None:
    fk = data.get("fk")
    if not fk or "frames" not in fk:
        return None
    out = []
    for f in fk["frames"]:
        d = {}
        for ln, (pos, q) in f.items():
            T = np.eye(4)
            T[:3, :3] = quat_to_matrix(quat_xyzw_to_wxyz(q))
            T[:3, 3] = pos
            d[ln] = T
        out.append(d)
    return out


def run_pybullet(info: ModelInfo, cfg: CheckConfig, fk_samples: list[dict[str, float]]):
    """Returns (results, worker data)."""
    import time

    if info.format != "urdf":
        return [
            CheckResult(r, SKIP, "PyBullet checks need a URDF") for r in RULES if not cfg.skipped(r)
        ], {}
    t0 = time.perf_counter()
    data = run_worker(info, fk_samples, cfg)
    try:
        res = judge(info, data, cfg)
    except Exception as e:  # never let a judging bug hide the other groups  # noqa: BLE001
        res = [
            CheckResult(
                "pybullet.load",
                FAIL,
                f"the PyBullet results could not be judged: {type(e).__name__}: {e}",
            )
        ]
    res = [r for r in res if not cfg.skipped(r.name)]
    if res:
        res[0].seconds = time.perf_counter() - t0
    return res, data
