"""Fit step time on the CPU with 1 and 2 torch threads, alternating, on the same trainer.

Builds the trainer as ``structuregs fit`` does (see profile_step.py), puts it at ``--start-step``
(photometric loss on) and times ``--steps`` steps per round, switching the thread count every
round so that a change of machine load hits every setting alike. Prints the median per setting.

    python benchmarks/torch_threads.py CAPTURE --preset quick --rounds 6 --steps 20
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from profile_step import add_trainer_args, build_trainer  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_trainer_args(
        ap, preset="quick", device="cpu", num_parts=2, gaussians_per_part=1000, start_step=400
    )
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--steps", type=int, default=20)
    a = ap.parse_args(argv)

    import torch

    tr, _ = build_trainer(a)
    start = tr.step
    for _ in range(3):  # warm up allocator and caches
        tr.train_step()
    times: dict[int, list[float]] = {n: [] for n in a.threads}
    for r in range(a.rounds):
        for n in a.threads if r % 2 == 0 else a.threads[::-1]:
            torch.set_num_threads(n)
            tr.step = start
            t = time.perf_counter()
            for _ in range(a.steps):
                tr.train_step()
            times[n].append(1000 * (time.perf_counter() - t) / a.steps)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"torch {torch.__version__}, {os.cpu_count()} cores, load {load:.1f}; preset {a.preset}, "
        f"{tr.model.num_gaussians} Gaussians, step {start}, {a.rounds} rounds x {a.steps} steps"
    )
    print("\n| torch threads | median ms / step | min | max |\n| --- | --- | --- | --- |")
    for n, ts in times.items():
        print(f"| {n} | {statistics.median(ts):.1f} | {min(ts):.1f} | {max(ts):.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
