"""How long a full `structuregs check` takes on the 2-joint fixture asset (URDF + MJCF), and
how it scales on generated serial chains.

    python benchmarks/check_speed.py [--repeats 3] [--duration 3.0]
    python benchmarks/check_speed.py --chain 50,100,300

With --chain, each size is one URDF chain (sim_checks.fixture_asset.chain_urdf_text), checked
once by a fresh `structuregs check` process; the table has the seconds per rule group and the
exit code (acceptance bound: 300 links under 60 s on 2 cores).

Prints one row per rule group and model file (median seconds over the repeats) and the total
wall time of run_checks, plus the machine's core count and load average, because timings on a
shared machine are contended. Target: the full check under 20 s on 2 cores.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from benchmarks.check_cli import timed_check  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--duration", type=float, default=3.0, help="stability seconds (the CLI default)"
    )
    ap.add_argument("--chain", default=None, help="comma-separated chain sizes (links)")
    args = ap.parse_args()
    if args.chain:
        chains([int(n) for n in args.chain.split(",")], args.duration)
        return

    from sim_checks import CheckConfig, run_checks
    from sim_checks.fixture_asset import write_good_asset

    with tempfile.TemporaryDirectory() as tmp:
        asset = write_good_asset(Path(tmp) / "asset")
        per: dict[tuple[str, str], list[float]] = defaultdict(list)
        walls, codes = [], set()
        for k in range(args.repeats):
            t0 = time.perf_counter()
            rep = run_checks(asset, CheckConfig(duration=args.duration, seed=k))
            walls.append(time.perf_counter() - t0)
            codes.add(rep.exit_code)
            sums: dict[tuple[str, str], float] = defaultdict(float)
            for r in rep.results:
                sums[(r.model, r.group)] += r.seconds
            for key, v in sums.items():
                per[key].append(v)
        # what CI pays: a fresh process (imports of mujoco, pybullet, trimesh, yourdfpy included)
        cold = []
        for _ in range(args.repeats):
            proc, wall = timed_check(asset, "--duration", str(args.duration))
            cold.append(wall)
            codes.add(proc.returncode)
    load = os.getloadavg()
    print(
        f"machine: {os.cpu_count()} cores, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} "
        f"(contended timings if load > cores)"
    )
    print(
        f"asset: sim_checks.fixture_asset (2 joints), stability {args.duration:g} s, {args.repeats} repeats, "
        f"exit codes {sorted(codes)}"
    )
    print(f"{'model':<22} {'group':<10} {'median s':>9} {'max s':>7}")
    for (model, group), vals in sorted(per.items()):
        print(f"{model:<22} {group:<10} {statistics.median(vals):9.3f} {max(vals):7.3f}")
    print(
        f"{'total':<22} {'run_checks':<10} {statistics.median(walls):9.3f} {max(walls):7.3f}   (in-process)"
    )
    print(
        f"{'total':<22} {'CLI cold':<10} {statistics.median(cold):9.3f} {max(cold):7.3f}   "
        f"(fresh `structuregs check` process; target < 20 s)"
    )


def chains(sizes: list[int], duration: float) -> None:
    import json

    from sim_checks.fixture_asset import chain_urdf_text

    groups = ("static", "mujoco", "pybullet", "yourdfpy")
    print(f"{'links':>6} {'exit':>4} " + " ".join(f"{g:>9}" for g in groups) + f" {'wall s':>8}")
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            urdf = Path(tmp) / f"chain_{n}.urdf"
            urdf.write_text(chain_urdf_text(n))
            out = Path(tmp) / f"chain_{n}.json"
            proc, wall = timed_check(urdf, "--duration", str(duration), "--json", str(out))
            per: dict[str, float] = defaultdict(float)
            for r in json.loads(out.read_text())["results"]:
                per[r["name"].split(".")[0]] += r["seconds"]
            print(
                f"{n:>6} {proc.returncode:>4} "
                + " ".join(f"{per[g]:9.2f}" for g in groups)
                + f" {wall:8.1f}"
            )
    load = os.getloadavg()
    print(
        f"({os.cpu_count()} cores, load average {load[0]:.2f}; PyBullet's dynamic stages are "
        "skipped beyond 100 joints)"
    )


if __name__ == "__main__":
    main()
