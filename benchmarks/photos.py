"""Photos in, asset out, measured: the room test bed through `structuregs run PHOTOS`, beside the
same object fitted from the true cameras and masks.

For each object: render phone-like photos (``render --scene room --marker``), run the whole
pipeline on the photo folder (SfM cameras, automatic masks) and on the rendered capture (true
cameras, true masks), and print one table: per-stage times, registered photos, camera errors
against the truth, mask IoU against the true masks, and the joint errors of both runs.

    python benchmarks/photos.py --objects builtin:drawer --views 30 --md out/photos.md
    python benchmarks/photos.py --objects ../shared/assets/partnet/sapien_storage_40147 --num-parts 3
    python benchmarks/photos.py --objects builtin:kitchen_unit --scene wall --effects phone \
        --num-parts 3
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))


def camera_errors(got, true) -> dict:
    """Rotation (deg) and centre (m) errors of SfM cameras against the true ones, photos matched
    by state and name, in the capture's own frame (no alignment)."""
    g = {f"{s.name}/{v.name}": v.camera for s in got.states for v in s.views}
    t = {f"{s.name}/{v.name}": v.camera for s in true.states for v in s.views}
    keys = sorted(set(g) & set(t))
    rot = [
        np.degrees(
            np.arccos(
                np.clip((np.trace(g[k].viewmat[:3, :3] @ t[k].viewmat[:3, :3].T) - 1) / 2, -1, 1)
            )
        )
        for k in keys
    ]
    cen = [np.linalg.norm(g[k].center - t[k].center) for k in keys]
    return {"rotation_deg": float(np.median(rot)), "centre_m": float(np.median(cen))}


def mask_ious(got, true) -> list[float]:
    from structuregs.sfm.masks import iou

    t = {f"{s.name}/{v.name}": v.mask for s in true.states for v in s.views}
    return [iou(v.mask, t[f"{s.name}/{v.name}"]) for s in got.states for v in s.views]


def run_one(obj: str, a, root: Path) -> dict:
    from helpers.joint_eval import joint_errors
    from structuregs.capture.io import read_capture
    from structuregs.capture.render import RenderConfig, render_capture
    from structuregs.model.io import load_fit
    from structuregs.pipeline.run import run_pipeline
    from structuregs.settings.resolve import from_options

    name = Path(obj).name.replace("builtin:", "")
    bed = root / name / "bed"
    t = time.perf_counter()
    if not bed.is_dir():
        render_capture(
            obj,
            bed,
            RenderConfig(
                views=a.views,
                width=a.width,
                height=a.height,
                scene=a.scene,
                marker=a.marker,
                effects=a.effects,
                seed=a.seed,
                progress=False,
            ),
        )
    t_render = time.perf_counter() - t
    truth = read_capture(bed)
    rec = {"object": name, "render_s": t_render}
    for label, src, extra in (
        ("photos", bed / "photos", {"marker": a.marker}),
        ("true cameras", bed, {}),
    ):
        out = root / name / label.replace(" ", "_")
        cfg = from_options(preset=a.preset, num_parts=a.num_parts, seed=a.seed, **extra)
        t = time.perf_counter()
        summary = run_pipeline(src, out, cfg, name=name)
        wall = time.perf_counter() - t
        rows = joint_errors(load_fit(out / "fit", with_gaussians=False), truth.gt)
        r = {
            "wall_s": wall,
            "timings": summary["timings"],
            "check": summary["check"],
            "joints": rows,
        }
        if label == "photos":
            cap = read_capture(out / "capture")
            sfm = json.loads((out / "capture" / "sfm.json").read_text())
            r.update(
                registered=sfm["registered"],
                sfm_timings=sfm["timings"],
                reprojection_px=sfm["reprojection_error_px"]["mean"],
                cameras=camera_errors(cap, truth),
                masks=mask_ious(cap, truth),
                scale=sfm["frame"]["scale"],
            )
        rec[label] = r
    return rec


def table(recs: list[dict]) -> str:
    lines = [
        "| object | run | registered | camera rot / centre | mask IoU mean / min | joint | type | "
        "axis (deg) | pivot (mm) | amount err | wall (s) | check |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for rec in recs:
        for label in ("photos", "true cameras"):
            r = rec[label]
            reg = (
                ", ".join(f"{a}/{b}" for a, b in r["registered"].values())
                if "registered" in r
                else "-"
            )
            cam = (
                f"{r['cameras']['rotation_deg']:.3f} deg / {1000 * r['cameras']['centre_m']:.1f} mm"
                if "cameras" in r
                else "truth"
            )
            msk = (
                f"{np.mean(r['masks']):.3f} / {np.min(r['masks']):.3f}" if "masks" in r else "truth"
            )
            for j in r["joints"]:
                piv = f"{1000 * j['pivot_err_m']:.1f}" if "pivot_err_m" in j else "-"
                lines.append(
                    f"| {rec['object']} | {label} | {reg} | {cam} | {msk} | {j['joint']} | "
                    f"{j.get('type')} ({'ok' if j.get('type_ok') else 'WRONG'}) | "
                    f"{j.get('axis_err_deg', float('nan')):.2f} | {piv} | "
                    f"{100 * j.get('amount_rel_err', float('nan')):.1f} % | {r['wall_s']:.0f} | "
                    f"{r['check']} |"
                )
    lines += [
        "",
        "| object | features | matching | mapping | frame | masks | sfm total | fit | "
        "articulate | mesh | export | check | run total |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for rec in recs:
        r = rec["photos"]
        s, p = r["sfm_timings"], r["timings"]
        cells = [
            s.get(k, 0) for k in ("features", "matching", "mapping", "frame", "masks", "total")
        ]
        cells += [p.get(k, 0) for k in ("fit", "articulate", "mesh", "export", "check")]
        lines.append(
            f"| {rec['object']} | "
            + " | ".join(f"{c:.0f}" for c in cells)
            + f" | {r['wall_s']:.0f} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--objects", default="builtin:drawer")
    ap.add_argument("--views", type=int, default=30)
    ap.add_argument("--width", type=int, default=480)
    ap.add_argument("--height", type=int, default=360)
    ap.add_argument("--marker", default="DICT_4X4_50:0:0.2")
    ap.add_argument("--scene", default="room", help="room, or wall (built-in furniture)")
    ap.add_argument("--effects", default="", help="the phone's effects, e.g. phone")
    ap.add_argument("--num-parts", type=int, default=None)
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="out/photos_benchmark")
    ap.add_argument("--md", default=None)
    a = ap.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    root = Path(a.out)
    recs = [run_one(o.strip(), a, root) for o in a.objects.split(",") if o.strip()]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    head = (
        f"{time.strftime('%Y-%m-%d')}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores, load {load:.1f}; {a.views} photos per state at "
        f"{a.width}x{a.height}, preset {a.preset}, scene {a.scene}, effects {a.effects or 'none'}"
    )
    text = head + "\n\n" + table(recs)
    print(text)
    (root / "results.json").write_text(json.dumps(recs, indent=2, default=float))
    if a.md:
        Path(a.md).parent.mkdir(parents=True, exist_ok=True)
        Path(a.md).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
