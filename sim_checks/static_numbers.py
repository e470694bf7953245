"""Static checks of the numbers a model file holds, read from the XML itself: every number finite
and every numeric URDF attribute the right count of plain numbers."""

from __future__ import annotations

import math

from sim_checks.model_info import ModelInfo, mjcf_files, parse_xml
from sim_checks.report import FAIL, CheckResult
from sim_checks.rules import rule_results


def check_finite_numbers(info: ModelInfo) -> list[CheckResult]:
    """Every numeric token of every attribute is finite (NaN/inf break every simulator)."""
    files = [info.path] if info.format == "urdf" else mjcf_files(info.path)
    bad = []
    for f in files:
        for el in parse_xml(f).getroot().iter():
            if not isinstance(el.tag, str):
                continue
            for attr, val in el.attrib.items():
                for tok in val.split():
                    try:
                        x = float(tok)
                    except ValueError:
                        continue
                    if not math.isfinite(x):
                        owner = (
                            el.get("name")
                            or (el.getparent().get("name") if el.getparent() is not None else "")
                            or ""
                        )
                        subj = owner or el.tag
                        bad.append(
                            CheckResult(
                                "static.finite_numbers",
                                FAIL,
                                f"<{el.tag}> {attr}={val!r} in {f.name} (near {subj!r}) is not finite; "
                                "write a finite number",
                                subject=subj,
                                details={
                                    "file": f.name,
                                    "tag": el.tag,
                                    "attribute": attr,
                                    "value": val,
                                },
                            )
                        )
                        break
    return rule_results("static.finite_numbers", bad, "all numbers are finite")


# URDF attributes that hold numbers, with how many (None: one or more)
URDF_NUMERIC = {
    "xyz": 3,
    "rpy": 3,
    "scale": 3,
    "size": 3,
    "value": 1,
    "radius": 1,
    "length": 1,
    "ixx": 1,
    "ixy": 1,
    "ixz": 1,
    "iyy": 1,
    "iyz": 1,
    "izz": 1,
    "lower": 1,
    "upper": 1,
    "effort": 1,
    "velocity": 1,
    "damping": 1,
    "friction": 1,
    "multiplier": 1,
    "offset": 1,
}
URDF_NUMERIC_TAGS = {
    "origin",
    "axis",
    "mesh",
    "box",
    "mass",
    "sphere",
    "cylinder",
    "capsule",
    "inertia",
    "limit",
    "dynamics",
    "mimic",
    "safety_controller",
}


def check_number_syntax(info: ModelInfo) -> list[CheckResult]:
    """Numeric attributes parse as the right count of numbers (an unexpanded xacro ``$(...)``,
    ``0.07,``, a 4-number mesh scale): MuJoCo refuses such a file, PyBullet reads a 0."""
    name = "static.number_syntax"
    bad: dict[tuple[str, str, str], CheckResult] = {}
    if info.format == "urdf":
        for el in parse_xml(info.path).getroot().iter(*URDF_NUMERIC_TAGS):
            for attr, val in el.attrib.items():
                want = URDF_NUMERIC.get(attr)
                if want is None or (el.tag == "mimic" and attr == "joint"):
                    continue
                try:
                    ok = len([float(t) for t in val.split()]) == want
                except ValueError:
                    ok = False
                if ok:
                    continue
                owner = el
                while owner is not None and owner.tag not in ("link", "joint"):
                    owner = owner.getparent()
                subj = owner.get("name", "") if owner is not None else el.tag
                hint = " (an unexpanded xacro expression: run xacro first)" if "$(" in val else ""
                key = (subj, el.tag, attr)
                bad.setdefault(
                    key,
                    CheckResult(
                        name,
                        FAIL,
                        f"{owner.tag if owner is not None else ''} {subj!r}: <{el.tag} {attr}={val!r}> "
                        f"is not {want} number{'s' if want > 1 else ''}{hint}; write plain numbers",
                        subject=subj,
                        details={"tag": el.tag, "attribute": attr, "value": val},
                    ),
                )
    return rule_results(name, list(bad.values()), "every numeric attribute parses")
