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

The tables are built by ``suite_tables`` (pure functions of the result records), with the
paper's numbers from ``paper_figures``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import platform
import re
import sys
import time
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parents[1]
PARTNET = REPO.parent / "shared" / "assets" / "partnet"
sys.path.insert(0, str(REPO))

from benchmarks.suite_tables import PIPELINE_STAGES, SETTINGS, build_markdown  # noqa: E402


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
        if fr.filename.endswith(("pipeline.py", "pipeline_stages.py")) and fr.name in names:
            stage = names[fr.name]
    return stage


def run_one(obj: str, setting: str, args) -> dict:
    """Render + pipeline for one object and setting; never raises (except KeyboardInterrupt):
    a failure is recorded in the returned record."""
    from structuregs.capture.render import RenderConfig, render_capture
    from structuregs.pipeline.run import run_pipeline
    from structuregs.settings.resolve import from_options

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
