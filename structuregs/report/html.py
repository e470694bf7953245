"""Self-contained HTML report of a pipeline run (every image inlined; opens offline).

Sections: input views next to rendered views per state; fitted boxes and joint axes drawn over
images; loss curves; the exported asset in MuJoCo swept between its joint limits; joints with
limits; sim-check results; metrics when ground truth is present.
"""

from __future__ import annotations

import html
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from structuregs.capture.types import Capture
from structuregs.model.types import FitResult
from structuregs.report.draw import (
    draw_overlay,
    gif_data_uri,
    loss_curves_svg,
    part_color,
    png_data_uri,
    read_loss_csv,
)
from structuregs.run_layout import CaptureLayout

_CSS = """
body{font-family:system-ui,sans-serif;margin:24px;max-width:1200px;color:#222}
h1{margin-bottom:4px} h2{border-bottom:1px solid #ddd;padding-bottom:4px;margin-top:32px}
table{border-collapse:collapse;margin:8px 0} td,th{border:1px solid #ccc;padding:4px 8px;
font-size:13px;text-align:left} th{background:#f4f4f4}
.pass{color:#137333;font-weight:600}.fail{color:#c5221f;font-weight:600}
.warn{color:#b06000;font-weight:600}.skip{color:#777}
.grid{display:flex;flex-wrap:wrap;gap:8px}.grid figure{margin:0;text-align:center;font-size:12px}
img{image-rendering:auto;border:1px solid #ddd}.muted{color:#777;font-size:13px}
details.joint{margin:4px 0} details.joint summary{cursor:pointer;font-size:13px}
details.joint td{max-width:900px;overflow-wrap:anywhere}
"""


@dataclass
class ReportInputs:
    title: str
    capture: Capture | None = None
    fit: FitResult | None = None
    joints: Sequence[dict] = ()
    losses_csv: Path | None = None
    asset_model: Path | None = None  # MJCF to sweep (scene.xml or model.xml)
    check: dict | None = None
    metrics: dict | None = None
    timings: dict = field(default_factory=dict)
    n_views: int = 4


def _esc(x: Any) -> str:
    return html.escape(str(x))


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)) and v and all(isinstance(t, (int, float)) for t in v):
        return "[" + ", ".join(f"{float(t):.4g}" for t in v) + "]"
    return _esc(v)


def _table(rows: Sequence[dict], columns: Sequence[str] | None = None) -> str:
    if not rows:
        return "<p class='muted'>(none)</p>"
    cols = list(columns or dict.fromkeys(k for r in rows for k in r))
    head = "".join(f"<th>{_esc(c)}</th>" for c in cols)
    body = []
    for r in rows:
        cells = []
        for c in cols:
            v = r.get(c, "")
            cls = f" class='{v}'" if c == "status" and v in ("pass", "fail", "warn", "skip") else ""
            cells.append(f"<td{cls}>{_fmt(v)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<div style='overflow-x:auto'><table><tr>{head}</tr>{''.join(body)}</table></div>"


def _pick_views(n_total: int, n: int) -> list[int]:
    if n_total <= n:
        return list(range(n_total))
    return [int(i) for i in np.linspace(0, n_total - 1, n).round()]


def _views_section(inp: ReportInputs) -> str:
    if inp.capture is None:
        return "<p class='muted'>No capture available.</p>"
    parts = []
    renders = {}
    if inp.fit is not None:
        try:
            from structuregs.report.fit_render import render_fit

            for s, state in enumerate(inp.capture.states):
                idx = _pick_views(len(state.views), inp.n_views)
                renders[s] = (
                    idx,
                    render_fit(inp.fit, [state.views[i].camera for i in idx], s, background=0.0),
                )
        except Exception as e:  # the report must still be written without renders
            parts.append(f"<p class='warn'>Could not render the fit: {_esc(e)}</p>")
    for s, state in enumerate(inp.capture.states):
        idx = renders.get(s, (_pick_views(len(state.views), inp.n_views), None))[0]
        figs = []
        for j, i in enumerate(idx):
            v = state.views[i]
            pair = (
                f"<figure><img src='{png_data_uri(v.rgb)}' width='200'>"
                f"<figcaption>input {_esc(v.name)}</figcaption></figure>"
            )
            if s in renders:
                pair += (
                    f"<figure><img src='{png_data_uri(renders[s][1][j])}' width='200'>"
                    f"<figcaption>rendered</figcaption></figure>"
                )
            figs.append(f"<div class='grid' style='gap:2px'>{pair}</div>")
        parts.append(
            f"<h3>State {s} ({_esc(state.name)})</h3><div class='grid'>{''.join(figs)}</div>"
        )
    return "".join(parts)


def _upscaled(rgb: np.ndarray, camera, target: int):
    """Nearest-upscale a small image (and its K) so overlays stay thin and labels fit."""
    from structuregs.capture.types import Camera

    f = max(1, int(target // max(rgb.shape[:2])))
    if f == 1:
        return rgb, camera
    K = camera.K.copy()
    K[:2] *= f
    return (
        np.repeat(np.repeat(rgb, f, axis=0), f, axis=1),
        Camera(K, camera.viewmat, camera.width * f, camera.height * f),
    )


def _overlay_section(inp: ReportInputs) -> str:
    if inp.capture is None or inp.fit is None:
        return "<p class='muted'>No fit available.</p>"
    axes = []
    for j in inp.joints:
        if j.get("type") == "revolute":
            axes.append((np.asarray(j["pivot"], float), np.asarray(j["axis"], float), j["name"]))
        elif j.get("type") == "prismatic":
            child = next((p for p in inp.fit.parts if p.name == j.get("child")), None)
            origin = child.box.center if child is not None else np.zeros(3)
            axes.append((origin, np.asarray(j["axis"], float), j["name"]))
    extent = max(float(np.max(p.box.half_extents)) for p in inp.fit.parts)
    figs = []
    for s, state in enumerate(inp.capture.states):
        boxes = []
        for p in inp.fit.parts:
            b = p.box
            if s == 1:
                from structuregs.model.types import OrientedBox

                b = OrientedBox(
                    p.motion.apply(b.center[None])[0], p.motion.R @ b.rotation, b.half_extents
                )
            boxes.append(b)
        for i in _pick_views(len(state.views), 2):
            v = state.views[i]
            rgb, cam = _upscaled(v.rgb, v.camera, 300)
            img = draw_overlay(rgb, cam, boxes, axes if s == 0 else (), axis_length=3.0 * extent)
            figs.append(
                f"<figure><img src='{png_data_uri(img)}' width='300'><figcaption>state {s}"
                f", view {_esc(v.name)}</figcaption></figure>"
            )
    legend = " ".join(
        f"<span style='color:rgb{part_color(p.id)}'>&#9632; {_esc(p.name)}</span>"
        for p in inp.fit.parts
    )
    return f"<p>{legend}</p><div class='grid'>{''.join(figs)}</div>"


def _sim_section(inp: ReportInputs) -> str:
    if inp.asset_model is None or not Path(inp.asset_model).is_file():
        return "<p class='muted'>No exported asset.</p>"
    try:
        from structuregs.report.sim_render import joint_sweep_frames

        frames = joint_sweep_frames(inp.asset_model, n_frames=8)
    except Exception as e:
        return f"<p class='fail'>MuJoCo could not render the asset: {_esc(e)}</p>"
    strip = "".join(f"<img src='{png_data_uri(f)}' width='160'>" for f in (frames[0], frames[-1]))
    return (
        f"<div class='grid'><figure><img src='{gif_data_uri(frames)}' width='320'>"
        f"<figcaption>lower &#8594; upper limit (MuJoCo)</figcaption></figure>"
        f"<figure>{strip}<figcaption>at lower and at upper limits</figcaption></figure></div>"
    )


def _check_section(check: dict | None) -> str:
    if not check:
        return "<p class='muted'>Sim checks were not run.</p>"
    rows = check.get("results") or check.get("checks") or []
    summary = {k: v for k, v in check.items() if not isinstance(v, (list, dict))}
    if isinstance(check.get("counts"), dict):
        summary.update(check["counts"])
    return _table([summary]) + _table(
        [{k: r.get(k, "") for k in ("model", "name", "status", "subject", "message")} for r in rows]
    )


def _metrics_section(metrics: dict | None) -> str:
    """Summary (scalar metrics), per-part table, warnings; config keys left out."""
    if not metrics:
        return "<p class='muted'>No ground truth: metrics were not computed.</p>"
    out = []
    summary = metrics.get("summary") if isinstance(metrics.get("summary"), dict) else None
    scalars = summary or {
        k: v for k, v in metrics.items() if isinstance(v, (int, float)) and not isinstance(v, bool)
    }
    if scalars:
        out.append(_table([{"metric": k, "value": v} for k, v in scalars.items()]))
    for key in ("parts", "joints", "per_part"):
        rows = metrics.get(key)
        if isinstance(rows, list) and rows and isinstance(rows[0], dict):
            out.append(f"<h3>{_esc(key.replace('_', ' '))}</h3>")
            out.append(
                _table(
                    [{k: v for k, v in r.items() if not isinstance(v, (dict, list))} for r in rows]
                )
            )
    warnings = metrics.get("warnings") or []
    if warnings:
        out.append("<ul>" + "".join(f"<li class='warn'>{_esc(w)}</li>" for w in warnings) + "</ul>")
    return "".join(out) or _table(
        [{"metric": k, "value": v} for k, v in metrics.items() if not isinstance(v, (dict, list))]
    )


def _sfm_section(inp: ReportInputs) -> str:
    """Photos posed by structure-from-motion: what registered, the frame, the masks' sheet."""
    import base64

    root = getattr(inp.capture, "root", None)
    rep = load_json_if(CaptureLayout(Path(root)).sfm_report) if root else None
    if not rep:
        return ""
    reg = ", ".join(f"{s} {a}/{b}" for s, (a, b) in rep.get("registered", {}).items())
    err = (rep.get("reprojection_error_px") or {}).get("mean")
    fr = rep.get("frame", {})
    masks = rep.get("masks", {})
    rows = [
        {
            "registered photos": reg,
            "reprojection error (px)": err,
            "matching": rep.get("matching"),
            "mixed-state tracks dropped": (rep.get("mixed_tracks") or {}).get("dropped"),
            "frame": fr.get("source"),
            "metric": fr.get("metric"),
            "scale": fr.get("scale"),
            "masks": masks.get("method"),
        }
    ]
    depth = rep.get("depth") or {}
    if depth.get("mask_coverage"):
        rows[0]["depth maps (share of mask pixels)"] = ", ".join(
            f"{s} {100 * c:.0f}%" for s, c in depth["mask_coverage"].items()
        ) + ("" if depth.get("used", True) else " (too sparse: not used)")
    parts = ["<h2>Capture from photos</h2>", _table(rows)]
    if not fr.get("metric"):
        parts.append(
            "<p class='fail'>No marker and no object height: the asset is in SfM units, "
            "not meters.</p>"
        )
    if not masks.get("reliable", True):
        bad = masks.get("unreliable_photos") or []
        parts.append(
            f"<p class='warn'>Masks look unreliable: {len(bad)} photos disagree with the "
            f"others' visual hull ({', '.join(bad[:8])}{' ...' if len(bad) > 8 else ''}). "
            "Check the sheet below; masks/&lt;state&gt;/NAME.png beside the photos win.</p>"
        )
    assert root is not None  # rep was read from it
    sheet = Path(root) / "sfm" / "masks.jpg"
    if sheet.is_file():
        uri = "data:image/jpeg;base64," + base64.b64encode(sheet.read_bytes()).decode()
        parts.append(
            f"<p class='muted'>Masks (background tinted blue; IoU with the visual hull; "
            f"red: unreliable)</p><img src='{uri}' style='max-width:100%'>"
        )
    return "\n".join(parts)


def _confidence_cells(conf: dict | None) -> dict:
    """Report columns of a joint's confidence (``structuregs.articulate.confidence``)."""
    if not conf:
        return {}
    return {
        "confidence": conf.get("score"),
        "doubt": "DOUBTFUL: " + "; ".join(conf.get("reasons", []))
        if conf.get("doubtful")
        else "no",
        "moved (mm)": round(1000 * float(conf.get("max_displacement_m", 0.0)), 1),
        "rotational share": conf.get("rotational_fraction"),
        "seen": conf.get("seen_fraction"),
    }


def _refinement_cells(ref: dict | None) -> dict:
    """Report columns of a joint's depth refinement (``structuregs.articulate.refine``)."""
    if not ref:
        return {}
    if not ref.get("used"):
        return {"depth refinement": f"not used: {ref.get('reason', '')}"}
    return {
        "depth refinement": (
            f"axis {ref['axis_change_deg']:.2f} deg, shift {1000 * ref['shift_m']:.1f} mm, "
            f"residual {1000 * ref['score_before']:.2f} -> {1000 * ref['score_after']:.2f} mm"
        )
    }


AT_A_GLANCE = ("name", "type", "axis", "pivot (m)", "range", "confidence")
"""The joint table's columns; the rest of a joint is in its details below the table."""


def _vec3(v: Any, digits: int = 3) -> str:
    try:
        return "[" + ", ".join(f"{float(t):.{digits}f}" for t in v) + "]"
    except (TypeError, ValueError):
        return _fmt(v)


def _range_cell(j: dict) -> str:
    lo, hi = j.get("lower"), j.get("upper")
    if lo is None or hi is None:
        return "-"
    if j.get("type") == "prismatic":
        return f"{1000 * float(lo):.4g} to {1000 * float(hi):.4g} mm"
    if j.get("type") in ("revolute", "continuous"):
        return f"{np.degrees(float(lo)):.1f} to {np.degrees(float(hi)):.1f} deg"
    return f"{float(lo):.4g} to {float(hi):.4g}"


def _glance_row(j: dict) -> dict:
    conf = j.get("confidence") or {}
    score = conf.get("score")
    shown = "-" if score is None else f"{float(score):.2f}"
    if conf.get("doubtful"):
        shown += " DOUBTFUL"
    return {
        "name": j.get("name"),
        "type": j.get("type"),
        "axis": _vec3(j.get("axis")) if j.get("axis") is not None else "-",
        "pivot (m)": "-"  # a prismatic joint has no pivot (its frame sits at the part)
        if j.get("type") == "prismatic" or j.get("pivot") is None
        else _vec3(j.get("pivot")),
        "range": _range_cell(j),
        "confidence": shown,
    }


def _joint_details(j: dict) -> dict:
    return {
        **{
            k: j.get(k)
            for k in (
                "name",
                "type",
                "parent",
                "child",
                "axis",
                "pivot",
                "amount",
                "lower",
                "upper",
                "screw_residual",
            )
            if k in j
        },
        **_confidence_cells(j.get("confidence")),
        **_refinement_cells(j.get("refinement")),
    }


def _joints_section(joints: Sequence[dict]) -> str:
    """Type, axis, pivot, range and confidence of each joint in one narrow table; every other
    field (parent and child, the raw limits, the motion's amount, confidence terms, the depth
    refinement) in a <details> per joint, opened on demand."""
    if not joints:
        return _table([])
    parts = [
        _table([_glance_row(j) for j in joints], AT_A_GLANCE),
        "<p class='muted'>Ranges relative to state 0 (q = 0); confidence 0-1 "
        "(DOUBTFUL: check the joint's details). Details per joint:</p>",
    ]
    for j in joints:
        rows = [{"field": k, "value": v} for k, v in _joint_details(j).items()]
        parts.append(
            f"<details class='joint'><summary>{_esc(j.get('name', '?'))}</summary>"
            f"{_table(rows, ('field', 'value'))}</details>"
        )
    return "\n".join(parts)


def build_report(inp: ReportInputs, out_html: Path | str) -> Path:
    """Write the report; returns its path. Sections that lack inputs say so instead of failing."""
    out_html = Path(out_html)
    losses = (
        "<p class='muted'>No loss curves.</p>"
        if inp.losses_csv is None or not Path(inp.losses_csv).is_file()
        else loss_curves_svg(read_loss_csv(inp.losses_csv))
    )
    timing_rows = [{"stage": k, "seconds": round(float(v), 2)} for k, v in inp.timings.items()]
    body = [
        f"<h1>{_esc(inp.title)}</h1><p class='muted'>structuregs report, "
        f"{time.strftime('%Y-%m-%d %H:%M:%S')}</p>",
        "<h2>Joints</h2>",
        _joints_section(inp.joints),
        _sfm_section(inp),
        "<h2>Input and rendered views</h2>",
        _views_section(inp),
        "<h2>Fitted boxes and joint axes</h2>",
        _overlay_section(inp),
        "<h2>Loss curves</h2>",
        losses,
        "<h2>Exported asset in MuJoCo</h2>",
        _sim_section(inp),
        "<h2>Sim checks</h2>",
        _check_section(inp.check),
        "<h2>Metrics</h2>",
        _metrics_section(inp.metrics),
        "<h2>Timings</h2>",
        _table(timing_rows),
    ]
    doc = (
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>"
        f"{_esc(inp.title)}</title><style>{_CSS}</style></head><body>"
        + "\n".join(body)
        + "</body></html>"
    )
    out_html.write_text(doc)
    return out_html


def load_json_if(path: Path) -> Any | None:
    return json.loads(path.read_text()) if path.is_file() else None
