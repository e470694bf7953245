"""Batch throughput: assets checked per minute and captures reconstructed per hour, local pool
against Ray, and the time per object with 1, 2, 4 tasks at once.

    python benchmarks/batch.py check [--assets 16] [--jobs 1,2,4] [--duration 3.0] [--ray]
    python benchmarks/batch.py run [--objects drawer,laptop,two_door] [--steps 300] [--views 12]
        [--size 64] [--jobs 1,2] [--ray]
    python benchmarks/batch.py parts --run OUT [--workers 1,2]

``check`` checks a folder of copies of the 2-joint fixture asset (half of them with a widened
hinge that fails its expected limits); ``run`` renders the built-in objects small and runs the
quick preset on them. Each configuration starts from an empty output folder. Prints a Markdown
table with the machine's cores and the load average before and after, because timings on a
shared machine are contended. Ray rows use one local Ray instance with as many CPUs as the
largest --jobs (its start-up time is reported apart from the batch's wall time); Ray keeps its
worker processes between batches, so after the first Ray row they start warm, while the local
pool starts fresh workers for every batch. ``parts`` times
the per-part stages inside one run (TSDF fusion of every part, CoACD of every link, cold cache)
on the fit of a `structuregs run` folder, one part at a time against side by side.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path


def _corpus(root: Path, n: int) -> Path:
    from sim_checks.fixture_asset import edit_xml, find, write_good_asset

    template = write_good_asset(root / "template")
    assets = root / "assets"
    for i in range(n):
        dst = assets / f"asset_{i:03d}"
        shutil.copytree(template, dst)
        if i % 2:
            edit_xml(
                dst / "model.urdf",
                lambda r: find(r, "joint[@name='hinge']/limit").set("lower", "-2.0"),
            )
    return assets


def _captures(root: Path, objects: list[str], views: int, size: int) -> Path:
    from structuregs.capture.render import RenderConfig, render_capture

    caps = root / "captures"
    for name in objects:
        render_capture(
            f"builtin:{name}",
            caps / name,
            RenderConfig(views=views, width=size, height=size, seed=0, progress=False),
            overwrite=True,
        )
    return caps


def _one(kind: str, source: Path, out: Path, engine: str, jobs: int, options: dict) -> dict:
    from structuregs.batch import comparable, run_batch

    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    outcome = run_batch(
        kind, source, out, engine=engine, jobs=jobs, options=options, progress=False
    )
    wall = time.perf_counter() - t0
    per_task = [r["seconds"].get("total", 0.0) for r in outcome.rows]
    return {
        "engine": engine,
        "jobs": jobs,
        "tasks": len(outcome.rows),
        "wall": wall,
        "per_object": statistics.mean(per_task),
        "errors": outcome.totals["error"],
        "load": (load0, os.getloadavg()[0]),
        "rows": comparable(outcome.rows),
    }


def _parts(run: Path, workers: list[int]) -> None:
    from dataclasses import replace

    from exporters.collision import decompose_links
    from structuregs.capture.io import read_capture
    from structuregs.mesh import extract_part_meshes
    from structuregs.model.io import load_fit
    from structuregs.pipeline.stages import collision_config, mesh_config
    from structuregs.settings.resolve import from_options

    fit = load_fit(run / "fit")
    capture = read_capture(fit.capture_path)
    cfg = from_options(preset="quick", device="cpu")
    cams0 = [v.camera for v in capture.start.views]
    cams1 = [v.camera for v in capture.end.views]
    print(f"{len(fit.parts)} parts; load average {os.getloadavg()[0]:.1f}")
    print("| stage | workers | wall | load average |")
    print("| --- | --- | --- | --- |")
    meshes = None
    for w in workers:
        t0 = time.perf_counter()
        meshes = extract_part_meshes(fit, cams0, cams1, mesh_config(cfg), workers=w)
        print(
            f"| TSDF, {len(meshes)} parts | {w} | {time.perf_counter() - t0:.1f} s | "
            f"{os.getloadavg()[0]:.1f} |"
        )
    for w in workers:
        ccfg = replace(collision_config(cfg), workers=w, use_cache=False)
        t0 = time.perf_counter()
        decompose_links(meshes, ccfg)
        print(
            f"| CoACD, {len(meshes)} links | {w} | {time.perf_counter() - t0:.1f} s | "
            f"{os.getloadavg()[0]:.1f} |"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kind", choices=("check", "run", "parts"))
    ap.add_argument("--run", type=Path, help="parts: a `structuregs run` output folder")
    ap.add_argument("--workers", default="1,2", help="parts: comma-separated worker counts")
    ap.add_argument("--assets", type=int, default=16)
    ap.add_argument("--duration", type=float, default=3.0, help="check: stability seconds")
    ap.add_argument("--objects", default="drawer,laptop,two_door")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--views", type=int, default=12)
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--jobs", default=None, help="comma-separated task counts")
    ap.add_argument("--ray", action="store_true", help="also run each --jobs on a local Ray")
    args = ap.parse_args()
    if args.kind == "parts":
        _parts(args.run, [int(w) for w in args.workers.split(",")])
        return
    jobs = [int(j) for j in (args.jobs or ("1,2,4" if args.kind == "check" else "1,2")).split(",")]
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    with tempfile.TemporaryDirectory(prefix="sgs-batch-bench-") as tmp:
        root = Path(tmp)
        if args.kind == "check":
            source, options = _corpus(root, args.assets), {"duration": args.duration}
        else:
            source = _captures(root, args.objects.split(","), args.views, args.size)
            options = {"steps": args.steps, "device": "cpu"}
        ray_start = None
        if args.ray:
            import ray

            t0 = time.perf_counter()
            ray.init(num_cpus=max(jobs), include_dashboard=False, log_to_driver=False)
            ray_start = time.perf_counter() - t0
        results = []
        try:  # engines alternate, so that a change in the machine's load hits both alike
            for j in jobs:
                results.append(_one(args.kind, source, root / f"local{j}", "local", j, options))
                if args.ray:
                    results.append(_one(args.kind, source, root / f"ray{j}", "ray", j, options))
        finally:
            if args.ray:
                ray.shutdown()

    unit, scale = ("assets/min", 60.0) if args.kind == "check" else ("captures/h", 3600.0)
    print(
        f"cores: {os.cpu_count()}, affinity {len(os.sched_getaffinity(0))}; "
        f"{results[0]['tasks']} tasks; options {options}"
        + (f"; Ray start-up {ray_start:.1f} s" if ray_start is not None else "")
    )
    print(
        f"| engine | tasks at once | wall | {unit} | mean time per object | task errors "
        "| load average (start -> end) |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in results:
        print(
            f"| {r['engine']} | {r['jobs']} | {r['wall']:.1f} s | "
            f"{r['tasks'] * scale / r['wall']:.1f} | {r['per_object']:.1f} s | {r['errors']} | "
            f"{r['load'][0]:.1f} -> {r['load'][1]:.1f} |"
        )
    same = all(r["rows"] == results[0]["rows"] for r in results)
    print(f"same result rows in every configuration: {same}")


if __name__ == "__main__":
    main()
