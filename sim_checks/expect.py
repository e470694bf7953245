"""Expected joint limits: the spec CI pins an asset to.

Format (agreed with the exporters; written beside every exported asset as
``expected_limits.json``; YAML with the same keys is accepted too)::

    {"version": 1,
     "joints": {"<name>": {"type": "revolute" | "prismatic", "lower": float, "upper": float,
                           "axis": [x, y, z]}},          # axis optional, in the joint frame
     "tolerance": {"limit": 1e-4, "axis_deg": 0.1}}      # optional; these are the defaults

Radians for revolute limits, meters for prismatic ones. Every movable (revolute/prismatic)
joint of the asset must be in the spec and every spec joint in the asset.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from sim_checks.model_info import ModelInfo, read_model
from sim_checks.report import FAIL, PASS, CheckResult
from structuregs.errors import AssetError
from structuregs.safety import load_yaml, regular_file

SPEC_VERSION = 1
DEFAULT_TOLERANCE = {"limit": 1e-4, "axis_deg": 0.1}
JOINT_TYPES = ("revolute", "prismatic")
SPEC_FILENAME = "expected_limits.json"


def load_spec(path: Path | str) -> dict[str, Any]:
    """Read and validate a spec (JSON, or YAML by .yaml/.yml suffix); AssetError if malformed."""
    p = regular_file(path, "expected-limits spec", AssetError)
    text = p.read_text()
    try:
        if p.suffix.lower() in (".yaml", ".yml"):
            data = load_yaml(text, f"expected-limits spec {p}", AssetError)
        else:
            data = json.loads(text)
    except AssetError:
        raise
    except Exception as e:  # noqa: BLE001
        raise AssetError(f"expected-limits spec {p} does not parse: {e}") from None
    return validate_spec(data, str(p))


def validate_spec(data: Any, where: str = "spec") -> dict[str, Any]:
    if not isinstance(data, dict):
        raise AssetError(f"{where}: a spec is a mapping with keys version, joints, tolerance")
    if data.get("version", SPEC_VERSION) != SPEC_VERSION:
        raise AssetError(
            f"{where}: version {data.get('version')!r} is not supported (expected {SPEC_VERSION})"
        )
    joints = data.get("joints")
    if not isinstance(joints, dict):
        raise AssetError(f"{where}: 'joints' must map joint names to {{type, lower, upper, axis?}}")
    for name, j in joints.items():
        if not isinstance(j, dict):
            raise AssetError(f"{where}: joint {name!r} must be a mapping")
        if j.get("type") not in JOINT_TYPES:
            raise AssetError(
                f"{where}: joint {name!r} type {j.get('type')!r}; valid: {', '.join(JOINT_TYPES)}"
            )
        for k in ("lower", "upper"):
            if not isinstance(j.get(k), (int, float)) or not math.isfinite(j[k]):
                raise AssetError(f"{where}: joint {name!r} needs a finite number '{k}'")
        if "axis" in j and (not isinstance(j["axis"], (list, tuple)) or len(j["axis"]) != 3):
            raise AssetError(f"{where}: joint {name!r} axis must be [x, y, z]")
    tol = data.get("tolerance", {}) or {}
    bad = sorted(set(tol) - set(DEFAULT_TOLERANCE))
    if bad:
        raise AssetError(
            f"{where}: unknown tolerance keys {bad}; valid: {', '.join(DEFAULT_TOLERANCE)}"
        )
    return {"version": SPEC_VERSION, "joints": joints, "tolerance": {**DEFAULT_TOLERANCE, **tol}}


def spec_from_info(info: ModelInfo, tolerance: dict[str, float] | None = None) -> dict[str, Any]:
    joints = {}
    for j in info.joints:
        if j.type not in JOINT_TYPES or j.lower is None or j.upper is None:
            continue
        a = np.asarray(j.axis, float)
        n = np.linalg.norm(a)
        entry = {"type": j.type, "lower": float(j.lower), "upper": float(j.upper)}
        if np.all(np.isfinite(a)) and n > 0 and (j.has_axis or info.format == "urdf"):
            entry["axis"] = [round(float(x), 12) + 0.0 for x in a / n]
        joints[j.name] = entry
    return {
        "version": SPEC_VERSION,
        "joints": dict(sorted(joints.items())),
        "tolerance": {**DEFAULT_TOLERANCE, **(tolerance or {})},
    }


def spec_from_model(path: Path | str, tolerance: dict[str, float] | None = None) -> dict[str, Any]:
    """The spec an asset satisfies today (pin it, then CI fails when the asset drifts)."""
    return spec_from_info(read_model(Path(path)), tolerance)


def write_spec(spec: dict[str, Any], path: Path | str) -> Path:
    """Deterministic JSON (or YAML for .yaml/.yml)."""
    p = Path(path)
    spec = validate_spec(spec, str(p))
    if p.suffix.lower() in (".yaml", ".yml"):
        import yaml

        p.write_text(yaml.safe_dump(spec, sort_keys=True))
    else:
        p.write_text(json.dumps(spec, indent=2, sort_keys=True) + "\n")
    return p


def check_expect(info: ModelInfo, spec: dict[str, Any]) -> list[CheckResult]:
    name = "expect.limits"
    tol = spec["tolerance"]
    bad: list[CheckResult] = []
    for jn, want in spec["joints"].items():
        j = info.joint(jn)
        if j is None:
            bad.append(
                CheckResult(
                    name, FAIL, f"joint {jn!r} is in the spec but not in the asset", subject=jn
                )
            )
            continue
        if j.type != want["type"]:
            bad.append(
                CheckResult(
                    name,
                    FAIL,
                    f"joint {jn!r}: asset type {j.type}, spec {want['type']}",
                    subject=jn,
                )
            )
            continue
        for k in ("lower", "upper"):
            got = getattr(j, k)
            if got is None or not math.isfinite(got) or abs(got - want[k]) > tol["limit"]:
                bad.append(
                    CheckResult(
                        name,
                        FAIL,
                        f"joint {jn!r}: {k} limit {got if got is None else f'{got:.6g}'} differs from the spec's "
                        f"{want[k]:.6g} (tolerance {tol['limit']:g})",
                        subject=jn,
                        details={
                            "limit": k,
                            "asset": got,
                            "spec": want[k],
                            "tolerance": tol["limit"],
                        },
                    )
                )
        if "axis" in want and (j.has_axis or info.format == "urdf"):
            a, b = np.asarray(j.axis, float), np.asarray(want["axis"], float)
            na, nb = np.linalg.norm(a), np.linalg.norm(b)
            ang = (
                math.degrees(math.acos(float(np.clip(np.dot(a, b) / (na * nb), -1, 1))))
                if na > 0 and nb > 0 and np.all(np.isfinite(a))
                else math.inf
            )
            if not ang <= tol["axis_deg"]:
                bad.append(
                    CheckResult(
                        name,
                        FAIL,
                        f"joint {jn!r}: axis {a.tolist()} is {ang:.3g} deg from the spec's "
                        f"{b.tolist()} (tolerance {tol['axis_deg']:g} deg)",
                        subject=jn,
                        details={"asset": a.tolist(), "spec": b.tolist(), "angle_deg": ang},
                    )
                )
    for j in info.joints:
        if j.type in JOINT_TYPES and j.name not in spec["joints"]:
            bad.append(
                CheckResult(
                    name,
                    FAIL,
                    f"{j.type} joint {j.name!r} is in the asset but not in the spec",
                    subject=j.name,
                )
            )
    return bad or [
        CheckResult(name, PASS, f"{len(spec['joints'])} joints match the expected limits")
    ]
