"""The batch's summary page, ``index.html`` in the output folder: one row per object with its
thumbnail, joints, check verdict, key numbers and links to its reports (links are relative, so
the folder can be moved or served as it is)."""

from __future__ import annotations

from html import escape
from pathlib import Path
from typing import Any

from structuregs.batch.results import (
    RESULTS_CSV,
    RESULTS_JSON,
    atomic_write_text,
    sorted_rows,
    totals,
)

SUMMARY_HTML = "index.html"
_COLORS = {"pass": "#1a7f37", "fail": "#cf222e", "not_loaded": "#9a6700", "error": "#cf222e"}
_LINKS = (
    ("html", "report"),
    ("report", "check JSON"),
    ("junit", "JUnit"),
    ("urdf", "URDF"),
    ("mjcf", "MJCF"),
)
_STYLE = """body{font-family:system-ui,sans-serif;margin:1.5em;color:#1f2328}
table{border-collapse:collapse}td,th{border-bottom:1px solid #d0d7de;padding:6px 10px;
text-align:left;vertical-align:top}th{background:#f6f8fa}img{width:160px;height:120px;
object-fit:contain;background:#f6f8fa}.verdict{font-weight:600}.small{font-size:0.85em;
color:#59636e}pre{white-space:pre-wrap;max-width:60em;font-size:0.8em}"""


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _row_html(r: dict[str, Any]) -> str:
    outputs = r.get("outputs", {})
    thumb = (
        f'<img src="{escape(outputs["thumbnail"])}" alt="{escape(r["id"])}">'
        if "thumbnail" in outputs
        else '<span class="small">no picture</span>'
    )
    state = r["verdict"] if r["status"] == "ok" and r.get("verdict") else r["status"]
    verdict = (
        f'<span class="verdict" style="color:{_COLORS.get(state, "#1f2328")}">'
        f"{escape(state.replace('_', ' '))}</span>"
    )
    counts = r.get("counts") or {}
    if counts:
        verdict += (
            f'<div class="small">{counts.get("pass", 0)} passed, {counts.get("fail", 0)} '
            f"failed, {counts.get('warn', 0)} warnings</div>"
        )
    joints = (
        "<br>".join(f"{escape(j['name'])}: {escape(j['type'])}" for j in r.get("joints", []))
        or '<span class="small">none</span>'
    )
    notes = []
    if r.get("error"):
        notes.append(f"<div>{escape(r['error'])}</div>")
    notes += [f'<div class="small">{escape(f)}</div>' for f in r.get("failures", [])[:5]]
    notes += [
        f'<div class="small">{escape(k)}: {escape(_fmt(v))}</div>'
        for k, v in sorted(r.get("metrics", {}).items())
    ]
    if r.get("log_tail"):
        notes.append(f"<details><summary>log</summary><pre>{escape(r['log_tail'])}</pre></details>")
    links = " ".join(
        f'<a href="{escape(outputs[k])}">{label}</a>' for k, label in _LINKS if k in outputs
    )
    secs = r.get("seconds", {}).get("total")
    time_cell = f"{secs:.1f} s" if isinstance(secs, (int, float)) else ""
    return (
        f'<tr><td>{thumb}</td><td><b>{escape(r["id"])}</b><div class="small">'
        f"{escape(r['input'])}</div></td><td>{joints}</td><td>{verdict}</td>"
        f"<td>{''.join(notes)}</td><td>{links}</td><td>{time_cell}</td></tr>"
    )


def summary_html(rows: list[dict[str, Any]], batch: dict[str, Any]) -> str:
    rows = sorted_rows(rows)
    t = totals(rows)
    title = f"structuregs batch {batch.get('kind', '')}: {t['tasks']} objects"
    head = (
        f"{t['pass']} passed, {t['fail']} failed, {t['not_loaded']} not loadable, "
        f"{t['error']} task errors; engine {escape(str(batch.get('engine', '')))}, "
        f"{batch.get('ran', 0)} ran, {batch.get('reused', 0)} already complete"
        + ("" if batch.get("complete", True) else " (batch not finished)")
    )
    body = "\n".join(_row_html(r) for r in rows)
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{escape(title)}</title><style>{_STYLE}</style></head>
<body><h1>{escape(title)}</h1><p>{head}</p>
<p class="small">source: {escape(str(batch.get("source", "")))} &middot;
<a href="{RESULTS_JSON}">{RESULTS_JSON}</a> &middot; <a href="{RESULTS_CSV}">{RESULTS_CSV}</a></p>
<table><tr><th></th><th>object</th><th>joints</th><th>check</th><th>details</th><th>reports</th>
<th>time</th></tr>
{body}
</table></body></html>
"""


def write_summary(out: Path | str, rows: list[dict[str, Any]], batch: dict[str, Any]) -> Path:
    path = Path(out) / SUMMARY_HTML
    atomic_write_text(path, summary_html(rows, batch))
    return path
