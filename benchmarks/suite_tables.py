"""The benchmark suite's tables: pure functions from result records to markdown (unit-tested on
fabricated records), in the layout of the StructureGS paper's per-scene results (rows: metrics;
columns: objects and the mean), with the paper's numbers beside ours where it reports a
comparable object (``paper_figures``)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

from benchmarks.paper_figures import COUNTERPART, PAPER

SETTINGS = {"dense": 100, "sparse": 10}
"""training views per state, as in the paper (PARIS full views / sparse views)"""
PIPELINE_STAGES = ("fit", "articulate", "mesh", "export", "check", "eval", "report")

METRIC_ROWS: tuple[tuple[str, str], ...] = (
    ("axis_error_deg", "Ang Err (deg)"),
    ("pivot_error", "Pos Err (m, revolute)"),
    ("geodesic_error_deg", "Geo Dist (deg, revolute)"),
    ("translation_error", "Trans Err (m, prismatic)"),
    ("cd_static", "CD-s (x1000)"),
    ("cd_movable", "CD-m (x1000)"),
    ("cd_whole", "CD-w (x1000)"),
    ("psnr", "PSNR (dB) ↑"),
    ("ssim", "SSIM ↑"),
    ("type_accuracy", "joint type correct ↑"),
)
"""(key in eval.json's summary, row label). Lower is better unless marked ↑."""


def fmt_value(v: float | None) -> str:
    """Paper-style number: 3 decimals below 10, 2 below 100, 1 above; '-' when missing."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    v = float(v)
    a = abs(v)
    if a >= 100:
        return f"{v:.1f}"
    if a >= 10:
        return f"{v:.2f}"
    return f"{v:.3f}"


def _mean(values: Iterable[float | None]) -> float | None:
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return sum(vals) / len(vals) if vals else None


def _cell(ours: float | None, paper: float | None) -> str:
    """'ours (paper)', or 'ours' where the paper has no number for this cell."""
    return fmt_value(ours) + ("" if paper is None else f" ({fmt_value(paper)})")


MOTION_TYPE = {
    "pivot_error": "revolute",
    "geodesic_error_deg": "revolute",
    "translation_error": "prismatic",
}
"""metrics scored only for matched parts of this ground-truth type with the right predicted type"""


def _wrong_type(r: dict, key: str) -> bool:
    """True where a metric is missing because a part of the type it needs was predicted with
    another joint type (the paper's 'F')."""
    need = MOTION_TYPE.get(key)
    return bool(need) and any(
        p.get("gt_type") == need and not p.get("type_correct") for p in r.get("parts") or []
    )


def _status(r: dict) -> str:
    if r.get("status") == "ok":
        return "ok" + (f", check {r['check']}" if r.get("check") else "")
    return f"FAILED at {r.get('failed_stage') or '?'}"


def _short(name: str) -> str:
    return name.replace("builtin:", "") if name.startswith("builtin:") else name


def metric_table(
    results: Sequence[dict],
    setting: str,
    paper: dict[str, dict[str, dict]] = PAPER,
    counterparts: dict[str, tuple[str, str]] = COUNTERPART,
) -> str:
    """Markdown table of one setting: rows = metrics, columns = objects (in the order given) and
    the mean over objects that have the metric. Cells are ``ours (paper)`` where the paper has a
    number for the object's counterpart scene in this setting; the mean column shows the paper's Table 2
    mean (10 PARIS scenes). Failed objects show '-' and their failed stage in the status row; a
    motion metric missing because the predicted joint type was wrong shows 'F' (as the paper)."""
    rows = [r for r in results if r.get("setting") == setting]
    ppr = paper.get(setting, {})
    heads, pcols = [], []
    for r in rows:
        cp = counterparts.get(r["object"])
        scene = cp[0] if cp and cp[0] in ppr else None
        pcols.append(ppr.get(scene) if scene else None)
        heads.append(_short(r["object"]) + (f" (paper: {scene})" if scene else ""))
    pmean = ppr.get("PARIS mean")
    heads.append("mean" + (" (paper: PARIS mean)" if pmean else ""))
    lines = ["| metric | " + " | ".join(heads) + " |", "| --- |" + " --- |" * len(heads)]
    lines.append(
        "| status | "
        + " | ".join(_status(r) for r in rows)
        + f" | {sum(r.get('status') == 'ok' for r in rows)}/{len(rows)} ok |"
    )
    for key, label in METRIC_ROWS:
        cells = []
        for r, p in zip(rows, pcols):
            m = (r.get("metrics") or {}) if r.get("status") == "ok" else {}
            cell = _cell(m.get(key), (p or {}).get(key))
            if m.get(key) is None and r.get("status") == "ok" and _wrong_type(r, key):
                cell = "F" + cell[1:]  # '-' -> 'F': the joint type was wrong
            cells.append(cell)
        ours_mean = _mean(
            (r.get("metrics") or {}).get(key) for r in rows if r.get("status") == "ok"
        )
        cells.append(_cell(ours_mean, (pmean or {}).get(key)))
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def timing_table(results: Sequence[dict], setting: str) -> str:
    """Markdown table of wall seconds per stage (rows) and object (columns), with a total row and
    the mean over objects that ran the stage. Stages that did not run (failure) are '-'."""
    rows = [r for r in results if r.get("setting") == setting]
    stages = ["render", *PIPELINE_STAGES]
    extra = sorted({k for r in rows for k in (r.get("timings") or {})} - set(stages))
    stages += extra
    heads = [_short(r["object"]) for r in rows] + ["mean"]
    lines = ["| stage (s) | " + " | ".join(heads) + " |", "| --- |" + " --- |" * len(heads)]
    for st in stages:
        vals = [(r.get("timings") or {}).get(st) for r in rows]
        lines.append(
            f"| {st} | " + " | ".join(_fmt_s(v) for v in vals) + f" | {_fmt_s(_mean(vals))} |"
        )
    totals = [sum((r.get("timings") or {}).values()) if r.get("timings") else None for r in rows]
    lines.append(
        "| **total** | " + " | ".join(_fmt_s(v) for v in totals) + f" | {_fmt_s(_mean(totals))} |"
    )
    return "\n".join(lines)


def _fmt_s(v: float | None) -> str:
    return "-" if v is None else f"{float(v):.1f}"


def build_markdown(
    results: Sequence[dict],
    meta: dict | None = None,
    paper: dict[str, dict[str, dict]] = PAPER,
    counterparts: dict[str, tuple[str, str]] = COUNTERPART,
) -> str:
    """The whole benchmark page: machine/config header, then per setting the metric table, the
    failures (stage and message) and the timing table, then the notes on the paper columns."""
    meta = meta or {}
    out = ["# structuregs benchmark", ""]
    if meta:
        out += [f"- {k}: {v}" for k, v in meta.items()] + [""]
    order = [s for s in SETTINGS if any(r.get("setting") == s for r in results)]
    order += sorted({r.get("setting") for r in results} - set(order))
    for setting in order:
        rs = [r for r in results if r.get("setting") == setting]
        views = next((r.get("train_views") for r in rs if r.get("train_views")), None)
        out += [
            f"## {setting}" + (f" ({views} training views per state)" if views else ""),
            "",
            metric_table(results, setting, paper, counterparts),
            "",
        ]
        failed = [r for r in rs if r.get("status") != "ok"]
        if failed:
            out += ["Failures:", ""]
            out += [
                f"- {r['object']}: stage `{r.get('failed_stage') or '?'}`: {r.get('error')}"
                for r in failed
            ]
            out.append("")
        out += ["Wall time per stage:", "", timing_table(results, setting), ""]
    used = sorted({r["object"] for r in results if r["object"] in counterparts})
    if used:
        out += [
            (
                "Paper columns (in parentheses): the StructureGS paper's own numbers ('Ours') for a "
                "comparable scene, not for the same object: ours are renders of different "
                "PartNet-Mobility instances (or procedural objects) at our resolution, so the "
                "comparison is indicative only. Per-scene values are from the supplementary "
                "per-scene table (PARIS synthetic scenes) and Table 3 (DTA-Multi, dense only, "
                "averaged over its two parts); the mean column's paper values are Table 2's means "
                "over the 10 PARIS scenes. The paper reports PSNR/SSIM only as means."
            ),
            "",
        ]
        out += [f"- {o} ~ {counterparts[o][0]}: {counterparts[o][1]}" for o in used]
        out.append("")
    return "\n".join(out)
