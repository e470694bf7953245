"""Time `structuregs render` on the PARIS protocol: 2 states x 100 views at 800x800.

    python benchmarks/render_speed.py                          # sapien_storage_40147, 2 x 100 @ 800
    python benchmarks/render_speed.py --views 10 --size 256    # quicker
    python benchmarks/render_speed.py --asset builtin:drawer --depth

Prints one table row: asset load/convert time (cold cache: includes the URDF to MJCF
conversion), render wall-clock and CPU time (all threads of this process, incl. Mesa's llvmpipe)
and wall time per view. Timings on shared CPU machines are contended; report the machine and the
load average with the number (the CPU time is the less contention-sensitive figure).
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parents[1]
DEFAULT_ASSET = REPO.parent / "shared" / "assets" / "partnet" / "sapien_storage_40147"


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--asset", default=str(DEFAULT_ASSET))
    ap.add_argument("--views", type=int, default=100, help="views per state")
    ap.add_argument("--size", type=int, default=800, help="image width = height")
    ap.add_argument("--depth", action="store_true", help="also render depth")
    args = ap.parse_args()

    import mujoco

    from structuregs.capture.assets import load_asset
    from structuregs.capture.render import RenderConfig, render_capture

    tmp = Path(tempfile.mkdtemp(prefix="render_speed-"))
    os.environ["STRUCTUREGS_CACHE"] = str(tmp / "cache")  # cold cache: conversion is timed
    try:
        t0 = time.perf_counter()
        load_asset(args.asset, args.size, args.size)
        t_load = time.perf_counter() - t0
        cfg = RenderConfig(
            views=args.views, width=args.size, height=args.size, depth=args.depth, progress=False
        )
        t0, c0 = time.perf_counter(), time.process_time()
        render_capture(args.asset, tmp / "capture", cfg)
        t_render, c_render = time.perf_counter() - t0, time.process_time() - c0
        n = 2 * args.views
        size_mb = sum(f.stat().st_size for f in (tmp / "capture").rglob("*") if f.is_file()) / 1e6
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(
        f"machine: {platform.machine()} {os.cpu_count()} cpus, MUJOCO_GL={os.environ['MUJOCO_GL']}, "
        f"mujoco {mujoco.__version__}, load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}"
    )
    print(
        "| asset | views | size | depth | load+convert (s) | render wall (s) | render CPU (s) | wall per view (ms) | output (MB) |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    print(
        f"| {Path(args.asset).name} | 2 x {args.views} | {args.size}x{args.size} | {args.depth} | "
        f"{t_load:.1f} | {t_render:.1f} | {c_render:.1f} | {1000 * t_render / n:.0f} | {size_mb:.0f} |"
    )


if __name__ == "__main__":
    main()
