"""Benchmark suite: render every shared PartNet object and every built-in object in two states,
run the whole pipeline on each, and print a table in the layout of the StructureGS paper's
per-scene results (rows: metrics; columns: objects and the mean), with the paper's StructureGS
numbers beside ours where the paper reports a comparable object, plus wall time per stage.

    python benchmarks/suite.py                                   # all objects, dense + sparse, 128 px
    python benchmarks/suite.py --objects builtin:drawer --settings sparse --size 64 --steps 100
    python benchmarks/suite.py --preset paper --device cuda --size 800 --settings dense --md gpu.md
    python benchmarks/suite.py --reuse                           # re-tabulate, skip done work

Settings: dense = 100 training views per state, sparse = 10 (the paper's protocol). With
``--holdout-every K`` (default 8) extra views are rendered so that the number of *training* views
after holding out every K-th view is still 100 / 10; the held-out views give PSNR/SSIM.

Layout under ``--out`` (default out/benchmark)::

    <setting>/<object>/capture/      structuregs render output (+ render.json: options, seconds)
    <setting>/<object>/run/          structuregs run output (fit/, asset/, eval.json, report.html ...)
    <setting>/<object>/result.json   what the table is built from (status, metrics, timings)
    <setting>/<object>/error.txt     traceback, when a stage failed
    results.json                     all result.json records
    benchmark.md                     the tables (or --md PATH)

The table functions (``metric_table``, ``timing_table``, ``build_markdown``) are pure: they take
the result records and return markdown, so they are unit-tested on fabricated records.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import platform
import re
import sys
import time
import traceback
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parents[1]
PARTNET = REPO.parent / "shared" / "assets" / "partnet"
SETTINGS = {"dense": 100, "sparse": 10}
"""training views per state, as in the paper (PARIS full views / sparse views)"""
PIPELINE_STAGES = ("fit", "articulate", "mesh", "export", "check", "eval", "report")

# ---------------------------------------------------------------------------------------------
# The paper's numbers (StructureGS, "Ours" rows)
#
# Per-scene results: supplementary table "Quantitative per-scene results on the PARIS dataset"
# (synthetic scenes); DTA-Multi: Table 3 (per part; averaged over the two parts here, revolute-only
# metrics over the revolute parts). PARIS means: Table 2. Units as in the paper: degrees, meters,
# Chamfer (PARIS convention: squared distances, both directions summed) x 1000. PSNR/SSIM are only
# reported as means. The prismatic "Geo Dist" of Blade and Storage is a translation error (m).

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


def _scene(ang, pos, geo, trans, cds, cdm, cdw) -> dict:
    return {
        "axis_error_deg": ang,
        "pivot_error": pos,
        "geodesic_error_deg": geo,
        "translation_error": trans,
        "cd_static": cds,
        "cd_movable": cdm,
        "cd_whole": cdw,
    }


PAPER: dict[str, dict[str, dict]] = {
    "dense": {
        "PARIS Foldchair": _scene(0.019, 0.000, 0.027, None, 0.358, 1.083, 0.227),
        "PARIS Fridge": _scene(0.055, 0.000, 0.068, None, 0.880, 0.562, 0.847),
        "PARIS Laptop": _scene(0.083, 0.000, 0.055, None, 0.374, 0.173, 0.281),
        "PARIS Oven": _scene(0.019, 0.000, 0.027, None, 1.503, 0.309, 1.368),
        "PARIS Scissor": _scene(0.092, 0.000, 0.062, None, 0.279, 0.249, 0.248),
        "PARIS Stapler": _scene(0.128, 0.003, 0.163, None, 5.360, 1.123, 0.881),
        "PARIS USB": _scene(0.059, 0.001, 0.068, None, 0.860, 0.663, 0.745),
        "PARIS Washer": _scene(0.096, 0.000, 0.055, None, 4.083, 7.639, 2.985),
        "PARIS Blade": _scene(0.292, None, None, 0.001, 0.311, 1.083, 0.175),
        "PARIS Storage": _scene(0.034, None, None, 0.000, 1.576, 1.113, 1.441),
        # DTA-Multi (Table 3), means over the two movable parts
        "DTA Fridge": _scene(
            (0.445 + 0.119) / 2,
            (0.003 + 0.002) / 2,
            (1.301 + 0.217) / 2,
            None,
            5.888,
            (0.736 + 1.078) / 2,
            4.699,
        ),
        "DTA Storage": _scene(
            (2.165 + 0.542) / 2, 0.017, 0.292, None, 3.336, (0.553 + 4.184) / 2, 3.238
        ),
        # Table 2: means over the 10 PARIS synthetic scenes (8 revolute, 2 prismatic)
        "PARIS mean": {
            **_scene(0.088, 0.001, 0.066, 0.001, 1.558, 1.400, 0.919),
            "psnr": 43.39,
            "ssim": 0.995,
        },
    },
    "sparse": {
        "PARIS Foldchair": _scene(0.935, 0.001, 1.207, None, 3.483, 5.244, 1.560),
        "PARIS Fridge": _scene(1.061, 0.024, 4.121, None, 1.256, 0.890, 1.166),
        "PARIS Laptop": _scene(0.280, 0.001, 0.267, None, 0.297, 0.151, 0.251),
        "PARIS Oven": _scene(0.506, 0.011, 3.531, None, 1.749, 0.508, 1.596),
        "PARIS Scissor": _scene(0.117, 0.000, 0.088, None, 0.326, 0.288, 0.302),
        "PARIS Stapler": _scene(0.911, 0.004, 0.626, None, 3.708, 1.071, 0.714),
        "PARIS USB": _scene(0.099, 0.001, 0.088, None, 0.749, 3.263, 1.011),
        "PARIS Washer": _scene(0.466, 0.014, 1.046, None, 5.046, 3.909, 3.935),
        "PARIS Blade": _scene(0.852, None, None, 0.080, 0.348, 0.967, 0.204),
        "PARIS Storage": _scene(1.786, None, None, 0.004, 2.606, 3.522, 2.462),
        "PARIS mean": {
            **_scene(0.701, 0.007, 1.305, 0.042, 1.957, 1.982, 1.320),
            "psnr": 33.264,
            "ssim": 0.969,
        },
    },
}

COUNTERPART: dict[str, tuple[str, str]] = {
    # our object -> (paper scene, how comparable). None of these is the same object instance:
    # ours are our own renders of other PartNet-Mobility instances (or procedural objects), so
    # a side-by-side is indicative only.
    "gensim2_stapler_press_103099": ("PARIS Stapler", "same category (stapler, 1 revolute)"),
    "gensim2_drawer_20453": ("PARIS Storage", "same category (storage, 1 prismatic drawer)"),
    "sapien_storage_40147": ("DTA Storage", "same category and joints (door + drawer)"),
    "gapartnet_storage_45780": ("DTA Fridge", "same joints only (2 revolute doors)"),
    "gensim2_microwave_7304": ("PARIS Oven", "same joints only (1 revolute door on a box)"),
    "builtin:laptop": ("PARIS Laptop", "same category (procedural laptop)"),
    "builtin:drawer": ("PARIS Storage", "same joints (procedural cabinet, 1 prismatic drawer)"),
    "builtin:two_door": ("DTA Fridge", "same joints only (procedural, 2 revolute doors)"),
}


# ---------------------------------------------------------------------------------------------
# Pure table building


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


# ---------------------------------------------------------------------------------------------
# Running


def all_objects() -> list[str]:
    from structuregs.capture.builtins import list_builtins

    partnet = (
        sorted(p.name for p in PARTNET.iterdir() if (p / "mobility.urdf").is_file())
        if PARTNET.is_dir()
        else []
    )
    return partnet + [f"builtin:{n}" for n in list_builtins()]


def asset_spec(obj: str) -> str:
    if obj.startswith("builtin:"):
        return obj
    p = Path(obj)
    if not p.exists():
        p = PARTNET / obj
    if p.is_dir():
        p = p / "mobility.urdf"
    if not p.is_file():
        raise SystemExit(
            f"unknown object {obj!r}: not builtin:NAME, a PartNet folder name in "
            f"{PARTNET} or a URDF/MJCF path; choose from {all_objects()}"
        )
    return str(p)


def slug(obj: str) -> str:
    return re.sub(
        r"[^A-Za-z0-9_.-]+", "_", Path(obj).stem if obj.endswith((".urdf", ".xml")) else obj
    )


def views_to_render(train_views: int, holdout_every: int) -> int:
    """Smallest view count whose training split (every k-th view held out, the pipeline's
    ``split_holdout`` rule i % k == k // 2) keeps at least ``train_views`` views."""
    if holdout_every <= 0:
        return train_views
    n = train_views
    while n - sum(1 for i in range(n) if i % holdout_every == holdout_every // 2) < train_views:
        n += 1
    return n


class _StageLog(io.TextIOBase):
    """Tee of stdout that records the pipeline's '[structuregs] stage X ...' lines, so the stage
    that raised and the timings of the stages that finished are known even on failure."""

    _start = re.compile(r"\[structuregs\] stage (\w+) \.\.\.")
    _done = re.compile(r"\[structuregs\] stage (\w+) done in ([0-9.]+) s")

    def __init__(self, inner):
        self.inner, self.current, self.done, self._buf = inner, None, {}, ""

    def write(self, s: str) -> int:
        self.inner.write(s)
        self._buf += s
        *lines, self._buf = self._buf.split("\n")
        for line in lines:
            if m := self._done.search(line):
                self.done[m.group(1)] = float(m.group(2))
                self.current = None
            elif m := self._start.search(line):
                self.current = m.group(1)
        return len(s)

    def flush(self) -> None:
        self.inner.flush()


def _failed_stage_from_tb(exc: BaseException) -> str | None:
    names = {f"{s}_stage": s for s in PIPELINE_STAGES} | {"nvs_stage": "eval"}
    stage = None
    for fr in traceback.extract_tb(exc.__traceback__):
        if fr.filename.endswith("pipeline.py") and fr.name in names:
            stage = names[fr.name]
    return stage


def run_one(obj: str, setting: str, args) -> dict:
    """Render + pipeline for one object and setting; never raises (except KeyboardInterrupt):
    a failure is recorded in the returned record."""
    from structuregs.capture.render import RenderConfig, render_capture
    from structuregs.pipeline import from_options, run_pipeline

    train_views = SETTINGS[setting]
    n_views = views_to_render(train_views, args.holdout_every)
    root = Path(args.out) / setting / slug(obj)
    cap_dir, run_dir = root / "capture", root / "run"
    rec: dict[str, Any] = {
        "object": obj,
        "setting": setting,
        "train_views": train_views,
        "rendered_views": n_views,
        "size": args.size,
        "status": "error",
        "failed_stage": None,
        "error": None,
        "metrics": None,
        "check": None,
        "timings": {},
        "out": str(run_dir),
    }
    prev = _read_json(root / "result.json") if args.reuse else None
    if prev and prev.get("config_key") != _config_key(args):
        prev = None  # fitted with other options: nothing to reuse beyond the capture
    root.mkdir(parents=True, exist_ok=True)
    (root / "error.txt").unlink(missing_ok=True)
    rcfg = RenderConfig(
        views=n_views,
        width=args.size,
        height=args.size,
        seed=args.seed,
        progress=args.progress,
        depth=args.depth,
    )
    render_key = {"asset": asset_spec(obj), "views": n_views, "size": args.size, "seed": args.seed}
    if args.depth:
        render_key["depth"] = True
    log = _StageLog(sys.stdout)
    try:
        # ---- render
        rjson = _read_json(cap_dir / "render.json")
        if (
            args.reuse
            and rjson
            and rjson.get("key") == render_key
            and (cap_dir / "gt.json").is_file()
        ):
            rec["timings"]["render"] = rjson.get("seconds")
        else:
            rec["failed_stage"] = "render"
            t = time.perf_counter()
            render_capture(render_key["asset"], cap_dir, rcfg, overwrite=True)
            secs = time.perf_counter() - t
            (cap_dir / "render.json").write_text(json.dumps({"key": render_key, "seconds": secs}))
            rec["timings"]["render"] = secs
            prev = None  # a new capture invalidates any earlier fit
            rec["failed_stage"] = None
        # ---- pipeline
        num_parts = None
        if args.num_parts == "gt":
            num_parts = len(json.loads((cap_dir / "gt.json").read_text())["parts"])
        elif args.num_parts != "auto":
            num_parts = int(args.num_parts)
        rec["num_parts"] = num_parts
        pcfg = from_options(
            preset=args.preset,
            steps=args.steps,
            seed=args.seed,
            num_parts=num_parts,
            device=args.device,
            holdout_every=args.holdout_every,
            check_duration=args.check_duration,
            progress=args.progress,
        )
        done = _read_json(run_dir / "pipeline.json")
        if prev and prev.get("status") == "ok" and done:
            summary = done  # the whole run finished before with the same options
            # pipeline.json of a run resumed from 'articulate' lacks the fit time: keep the record's
            rec["timings"] = {**(prev.get("timings") or {}), **rec["timings"]}
        else:
            from_stage = "fit"
            if (
                prev
                and (run_dir / "fit" / "parts.json").is_file()
                and "fit" in prev.get("timings", {})
            ):
                from_stage = "articulate"  # keep the fit, rerun the stages after it
                rec["timings"]["fit"] = prev["timings"]["fit"]
            old_stdout, sys.stdout = sys.stdout, log
            try:
                summary = run_pipeline(
                    cap_dir, run_dir, pcfg, from_stage=from_stage, name=slug(obj)
                )
            finally:
                sys.stdout = old_stdout
        rec["timings"].update(summary.get("timings", {}))
        rec["check"] = summary.get("check")
        ev = _read_json(run_dir / "eval.json")
        rec["metrics"] = (ev or {}).get("summary")
        rec["eval_warnings"] = (ev or {}).get("warnings", [])
        rec["parts"] = [
            {k: pm.get(k) for k in ("pred_part", "gt_part", "pred_type", "gt_type", "type_correct")}
            for pm in (ev or {}).get("parts", [])
        ]
        rec["status"] = "ok"
    except KeyboardInterrupt:
        raise
    except BaseException as e:  # noqa: BLE001  (record any failure, go on with the next object)
        if rec["failed_stage"] is None:
            rec["failed_stage"] = log.current or _failed_stage_from_tb(e) or "?"
        rec["timings"].update(log.done)
        msg = str(e).strip().splitlines()
        rec["error"] = f"{type(e).__name__}: {msg[0][:300] if msg else ''}"
        (root / "error.txt").write_text("".join(traceback.format_exception(e)))
        print(
            f"[suite] {obj} ({setting}) FAILED at {rec['failed_stage']}: {rec['error']}", flush=True
        )
    rec["config_key"] = _config_key(args)
    (root / "result.json").write_text(json.dumps(rec, indent=2, sort_keys=True))
    return rec


def _config_key(args) -> str:
    """What a reused fit must have been made with."""
    return (
        f"{args.preset}|{args.steps}|{args.seed}|{args.holdout_every}|{args.device}"
        f"|{args.num_parts}|{int(args.depth)}"
    )


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def machine_info(args) -> dict:
    info = {
        "machine": f"{platform.node()} ({platform.machine()}, {os.cpu_count()} CPUs)",
        "python": platform.python_version(),
    }
    with contextlib.suppress(OSError):
        info["load average at start"] = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    try:
        import torch

        dev = "cuda" if (args.device != "cpu" and torch.cuda.is_available()) else "cpu"
        info["torch"] = torch.__version__
        info["device"] = torch.cuda.get_device_name(0) if dev == "cuda" else "CPU"
    except Exception as e:  # noqa: BLE001  (the header is informative only)
        info["torch"] = f"unavailable ({e})"
    info["settings"] = (
        f"preset {args.preset}, steps {args.steps or 'preset default'}, "
        f"{args.size}x{args.size} px, holdout every {args.holdout_every}, "
        f"seed {args.seed}, depth {'yes' if args.depth else 'no'}, "
        f"num_parts {args.num_parts}"
    )
    info["date"] = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    return info


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--objects",
        default="all",
        help="comma-separated: PartNet folder names under ../shared/assets/partnet, "
        "builtin:NAME, or URDF/MJCF paths (default: all shared + built-ins)",
    )
    ap.add_argument("--settings", default="dense,sparse", help="comma-separated: dense, sparse")
    ap.add_argument("--size", type=int, default=128, help="image width = height in pixels")
    ap.add_argument("--preset", default="quick", choices=("quick", "fine", "paper"))
    ap.add_argument("--steps", type=int, default=None, help="override the preset's steps")
    ap.add_argument(
        "--holdout-every",
        type=int,
        default=8,
        help="hold out every k-th view for PSNR/SSIM (0: none, no PSNR/SSIM)",
    )
    ap.add_argument("--device", default="auto", help="auto, cpu or cuda")
    ap.add_argument(
        "--depth",
        action="store_true",
        help="render depth maps too (the initialization then uses hull + depth points)",
    )
    ap.add_argument(
        "--num-parts",
        default="auto",
        help="'auto' (from the initialization's clusters), 'gt' (the ground truth's part "
        "count, as PARIS-style benchmarks assume) or a number",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--check-duration",
        type=float,
        default=2.0,
        help="seconds of the MuJoCo stability run in the sim check",
    )
    ap.add_argument("--out", default=str(REPO / "out" / "benchmark"), help="output folder")
    ap.add_argument("--md", default=None, help="markdown file to write (default OUT/benchmark.md)")
    ap.add_argument(
        "--reuse",
        action="store_true",
        help="skip rendering when the capture exists with the same options, and "
        "fitting (or the whole run) when it finished before with the same config",
    )
    ap.add_argument("--progress", action="store_true", help="show render/training progress bars")
    args = ap.parse_args(argv)

    objects = (
        all_objects()
        if args.objects == "all"
        else [o.strip() for o in args.objects.split(",") if o.strip()]
    )
    for o in objects:
        asset_spec(o)  # fail fast on a typo
    settings = [s.strip() for s in args.settings.split(",") if s.strip()]
    bad = [s for s in settings if s not in SETTINGS]
    if bad:
        raise SystemExit(f"unknown setting(s) {bad}; choose from {list(SETTINGS)}")
    meta = machine_info(args)
    results = []
    for setting in settings:
        for obj in objects:
            print(f"[suite] {setting}: {obj}", flush=True)
            results.append(run_one(obj, setting, args))
    out = Path(args.out)
    (out / "results.json").write_text(
        json.dumps({"meta": meta, "results": results}, indent=2, sort_keys=True)
    )
    md = build_markdown(results, meta)
    md_path = Path(args.md) if args.md else out / "benchmark.md"
    md_path.parent.mkdir(parents=True, exist_ok=True)
    md_path.write_text(md)
    print()
    print(md)
    print(f"[suite] wrote {md_path} and {out / 'results.json'}")
    return 0 if all(r["status"] == "ok" for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
