"""CoACD cost and hull counts per link when converting the PartNet objects in ../shared/assets.

    python benchmarks/coacd.py --preset quick            # a few seconds per link
    python benchmarks/coacd.py --preset default --json coacd_default.json

Runs with a fresh, temporary CoACD cache (so the times are real) unless --cache DIR is given.
Prints one row per link: hulls, method (coacd / fallback) and seconds; and the wall time per
object. Timings depend heavily on the machine's load: say which machine and load gave them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from exporters.collision import PRESETS  # noqa: E402
from exporters.convert import ConvertConfig, convert  # noqa: E402

PARTNET = REPO.parent / "shared" / "assets" / "partnet"


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--preset", default="quick", choices=sorted(PRESETS))
    ap.add_argument("--max-hulls", type=int, default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--objects", default="", help="comma-separated folder names (default: all)")
    ap.add_argument("--cache", default=None, help="CoACD cache folder (default: a fresh temp dir)")
    ap.add_argument("--json", default=None, help="write the results here")
    args = ap.parse_args()

    names = [n for n in args.objects.split(",") if n] or sorted(
        p.name for p in PARTNET.iterdir() if (p / "mobility.urdf").is_file()
    )
    with tempfile.TemporaryDirectory(prefix="sgs-bench-") as tmp:
        changes = {"workers": args.workers, "cache_dir": args.cache or str(Path(tmp) / "cache")}
        if args.max_hulls:
            changes["max_convex_hull"] = args.max_hulls
        coll = dataclasses.replace(PRESETS[args.preset], **changes)
        results = {
            "preset": args.preset,
            "collision": dataclasses.asdict(coll),
            "machine": f"{platform.node()} {os.cpu_count()} cpus",
            "objects": {},
        }
        print(f"{'object':34s} {'link':10s} {'hulls':>5s} {'seconds':>8s}  method")
        for name in names:
            t0 = time.perf_counter()
            asset, _, report = convert(
                PARTNET / name / "mobility.urdf", Path(tmp) / name, ConvertConfig(collision=coll)
            )
            wall = time.perf_counter() - t0
            carved = asset.metadata["clearance"].carved if asset.metadata.get("clearance") else {}
            for r in report.links.values():
                extra = (
                    f" (carved for clearance: {carved[r.link][1]} hulls)"
                    if r.link in carved
                    else ""
                )
                print(
                    f"{name:34s} {r.link:10s} {r.hull_count:5d} {r.seconds:8.2f}  {r.method}{extra}"
                )
            print(
                f"{name:34s} {'(all)':10s} {sum(r.hull_count for r in report.links.values()):5d} "
                f"{report.seconds:8.2f}  CoACD wall; convert total {wall:.2f} s"
            )
            results["objects"][name] = {
                "coacd_wall_s": report.seconds,
                "convert_wall_s": wall,
                "links": {k: dataclasses.asdict(v) for k, v in report.links.items()},
                "carved": {k: list(v) for k, v in carved.items()},
            }
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
