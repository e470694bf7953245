"""Fit one capture and score its joints: the kinematics-only benchmark (fit + articulate + eval).

No mesh, export or sim-check stage, so it runs where open3d/CoACD are not installed (a bare GPU
machine). Prints the device, the fit's wall time and step rate, and the per-joint errors; writes
everything to ``--json``.

    python benchmarks/fit_joints.py CAPTURE --preset paper --device cuda --num-parts 3 \\
        --init init.json --out out/fit_paper --json out/fit_paper.json
    python benchmarks/fit_joints.py CAPTURE --preset quick --device cpu --steps 50     # smoke run

``--init`` takes an ``init.json`` from ``structuregs init`` (e.g. computed from a depth capture
of the same object, when the capture being fitted has no depth maps). ``--resume`` continues an
interrupted fit from its checkpoint (``OUT.partial/checkpoint.pt``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def device_name(device: str) -> str:
    import torch

    if device.startswith("cuda") or (device == "auto" and torch.cuda.is_available()):
        return torch.cuda.get_device_name(0)
    return f"CPU ({platform.processor() or platform.machine()}, {os.cpu_count()} cores, {torch.get_num_threads()} threads)"


def step_rates(losses_csv: Path, windows: int = 3) -> list[dict]:
    """Steps per second and the Gaussian count over ``windows`` equal stretches of the fit (start,
    middle, end), from the ``seconds`` column of losses.csv (absent in fits of older versions)."""
    import csv

    with open(losses_csv, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get("seconds")]
    if len(rows) < 2 * windows:
        return []
    out = []
    for w in range(windows):
        a = rows[w * (len(rows) - 1) // windows]
        b = rows[(w + 1) * (len(rows) - 1) // windows]
        steps, secs = int(b["step"]) - int(a["step"]), float(b["seconds"]) - float(a["seconds"])
        out.append(
            {
                "steps": [int(a["step"]), int(b["step"])],
                "steps_per_second": round(steps / max(secs, 1e-9), 2),
                "num_gaussians": [int(a["num_gaussians"]), int(b["num_gaussians"])],
            }
        )
    return out


def heldout_psnr(fit, capture_dir: str) -> dict:
    """PSNR (dB) of the fit rendered at every view of ``capture_dir`` against its masked images on
    black (the suite's protocol for held-out views), per state and over all views."""
    import numpy as np

    from structuregs.capture.io import read_capture
    from structuregs.eval.metrics import psnr
    from structuregs.report.fit_render import render_fit

    held = read_capture(capture_dir)
    values: list[list[float]] = []
    for s, st in enumerate(held.states):
        values.append([])
        for v in st.views:
            pred = render_fit(fit, [v.camera], s, background=0.0)[0]
            gt = (v.rgb.astype(np.float32) * v.mask[..., None]).astype(np.uint8)
            values[s].append(psnr(pred, gt))
    every = [x for vs in values for x in vs]
    return {
        "views": [len(vs) for vs in values],
        "psnr_per_state": [round(float(np.mean(vs)), 2) for vs in values],
        "psnr": round(float(np.mean(every)), 2),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("capture")
    ap.add_argument("--out", required=True, help="fit folder to write")
    ap.add_argument("--json", default=None, help="results file (default OUT.json)")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--num-parts", type=int, default=None)
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--image-size", type=int, default=None)
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument(
        "--max-gaussians",
        type=int,
        default=None,
        help="cap on the Gaussian count (default: the preset's; 0 = no cap)",
    )
    ap.add_argument("--init", default=None, help="init.json from `structuregs init`")
    ap.add_argument(
        "--motion-search-step",
        type=int,
        default=None,
        help="step of the coarse motion search (0 = off; default: the preset's, paper 0, quick 250)",
    )
    ap.add_argument(
        "--heldout",
        default=None,
        help="a capture of the same object and states from other cameras: PSNR of the fit there",
    )
    ap.add_argument(
        "--keep-measured-motions",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="hold the motions the init measured instead of refining them (default: the preset's)",
    )
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--progress", action="store_true")
    a = ap.parse_args(argv)

    from structuregs.articulate import estimate_joints
    from structuregs.capture.io import read_capture
    from structuregs.eval.evaluate import evaluate
    from structuregs.train.config import preset, with_steps
    from structuregs.train.trainer import fit_capture

    cfg = preset(a.preset)
    if a.steps is not None and a.steps != cfg.steps:
        cfg = with_steps(cfg, a.steps)
    kw = {"device": a.device, "num_parts": a.num_parts}
    if a.image_size is not None:
        kw["image_size"] = a.image_size
    if a.seed is not None:
        kw["seed"] = a.seed
    cfg = replace(cfg, **kw)
    if a.keep_measured_motions is not None:
        cfg = replace(cfg, keep_measured_motions=a.keep_measured_motions)
    if a.max_gaussians is not None:
        cfg = replace(cfg, densify=replace(cfg.densify, max_gaussians=a.max_gaussians))
    if a.motion_search_step is not None:
        cfg = replace(cfg, schedule=replace(cfg.schedule, motion_search_step=a.motion_search_step))
    boxes = motions = None
    if a.init:
        from structuregs.model.init_io import load_init

        f = load_init(a.init)
        boxes, motions = f.boxes, f.motions
        cfg = replace(cfg, reference_state=f.moving_state)
    t_read = time.time()
    cap = read_capture(a.capture)
    t_fit = time.time()
    fit = fit_capture(
        cap,
        cfg,
        a.out,
        boxes=boxes,
        motions=motions,
        resume=a.resume,
        overwrite=not a.resume,
        progress=a.progress,
    )
    fit_s = time.time() - t_fit
    info = json.loads((Path(a.out) / "train_info.json").read_text())
    joints = estimate_joints(fit)
    report = evaluate(joints, {}, cap.gt) if cap.gt is not None else None
    res = {
        "capture": str(Path(a.capture).resolve()),
        "preset": a.preset,
        "device": device_name(a.device),
        "views": [len(s.views) for s in cap.states],
        "image_size": [cap.states[0].views[0].camera.width, cap.states[0].views[0].camera.height],
        "train_image_size": cfg.image_size,
        "steps": info["steps"],
        "read_seconds": round(t_fit - t_read, 1),
        "fit_seconds": round(fit_s, 1),
        "train_loop_seconds": info["wall_seconds"],
        "steps_per_second": round(info["steps"] / max(info["wall_seconds"], 1e-9), 2),
        "num_gaussians": info["num_gaussians"],
        "max_gaussians": cfg.densify.max_gaussians,
        "rates": step_rates(Path(a.out) / "losses.csv"),
        "init": a.init,
        "motion_search_step": cfg.schedule.motion_search_step,
        "keep_measured_motions": cfg.keep_measured_motions,
        "motion_search": info.get("motion_search"),
        "joints": [
            {
                "child": j.child,
                "type": j.type,
                "axis": list(map(float, j.axis)),
                "pivot": list(map(float, j.pivot)),
                "amount": float(j.amount),
            }
            for j in joints
        ],
        "eval": report.to_dict() if report is not None else None,
        "heldout": heldout_psnr(fit, a.heldout) if a.heldout else None,
    }
    out_json = Path(a.json) if a.json else Path(str(a.out).rstrip("/") + ".json")
    out_json.write_text(json.dumps(res, indent=2) + "\n")
    print(f"device: {res['device']}")
    print(
        f"capture: {res['views']} views at {res['image_size']}, trained at {cfg.image_size or 'full size'}"
    )
    print(
        f"fit: {info['steps']} steps in {info['wall_seconds']:.1f} s loop ({res['steps_per_second']} steps/s), "
        f"{fit_s:.1f} s with data loading; gaussians {info['num_gaussians']}"
    )
    for r in res["rates"]:
        print(
            f"steps {r['steps'][0]}-{r['steps'][1]}: {r['steps_per_second']} steps/s, "
            f"gaussians {r['num_gaussians'][0]:,} -> {r['num_gaussians'][1]:,}"
        )
    if res["heldout"]:
        print(f"held-out PSNR: {res['heldout']['psnr']} dB over {res['heldout']['views']} views")
    if report is not None:
        print(report.table())
    print(f"wrote {out_json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
