"""Where a training step's time goes: wall time per step and a torch.profiler breakdown.

Builds the trainer the way ``structuregs fit`` does (capture, preset, init boxes), puts it at
``--start-step`` of the schedule (so the photometric loss, SH degree and densification are in the
state they have there) with ``--gaussians-per-part`` Gaussians, and measures ``--steps`` steps:

- wall milliseconds per step (CUDA synchronized), with and without densification;
- the trainer's own sections (``sgs/render_rgb``, ``sgs/structure``, ``sgs/backward``, ...) and
  the kernels or operators that take the most device (or CPU) time.

    python benchmarks/profile_step.py .gpu_assets/40147_dense --init .gpu_assets/init_40147_depth.json \\
        --preset paper --device cuda --gaussians-per-part 35000 --start-step 1600
    python benchmarks/profile_step.py CAPTURE --preset quick --device cpu --steps 5     # smoke run
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def build_trainer(a):
    from structuregs.capture.io import read_capture
    from structuregs.train.config import preset
    from structuregs.train.trainer import initial_boxes, new_trainer, resolve_device

    cfg = replace(
        preset(a.preset),
        device=a.device,
        num_parts=a.num_parts,
        gaussians_per_part=a.gaussians_per_part,
    )
    if a.structure_downscale is not None:
        cfg = replace(cfg, structure_downscale=a.structure_downscale)
    cap = read_capture(a.capture)
    if a.init:
        from structuregs.model.init_io import load_init

        f = load_init(a.init)
        boxes, motions, ref = f.boxes, f.motions, f.moving_state
    else:
        boxes, ref, motions, _ = initial_boxes(cap, cfg)
    device = resolve_device(cfg.device)
    tr = new_trainer(cap, cfg, boxes, motions, ref if ref in (0, 1) else 0, device)
    tr.search_parts = []  # no motion search: its one-off cost is not a step's
    tr.release_parts = []
    tr.step = a.start_step
    return tr, device


def run_steps(tr, n: int, sync) -> float:
    sync()
    t = time.perf_counter()
    for _ in range(n):
        tr.train_step()
    sync()
    return (time.perf_counter() - t) / max(n, 1)


def add_trainer_args(
    ap: argparse.ArgumentParser,
    preset="paper",
    device="auto",
    num_parts=3,
    gaussians_per_part=10_000,
    start_step=1600,
) -> None:
    """The options of :func:`build_trainer` (shared with torch_threads.py)."""
    ap.add_argument("capture")
    ap.add_argument("--init", default=None)
    ap.add_argument("--preset", default=preset)
    ap.add_argument("--device", default=device)
    ap.add_argument("--num-parts", type=int, default=num_parts)
    ap.add_argument("--gaussians-per-part", type=int, default=gaussians_per_part)
    ap.add_argument("--structure-downscale", type=int, default=None)
    ap.add_argument("--start-step", type=int, default=start_step)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_trainer_args(ap)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument(
        "--gsplat-rasterization",
        action="store_true",
        help="render through gsplat.rasterization itself instead of this package's sequence of "
        "its kernels (the reference the parity tests compare with)",
    )
    ap.add_argument(
        "--ssim-blur",
        choices=("trainer", "conv", "shifts"),
        default="trainer",
        help="SSIM's blur in the image loss: the trainer's choice, grouped convolutions or "
        "shifted slices (structuregs.losses.photometric.ssim_map)",
    )
    a = ap.parse_args(argv)

    import torch
    from torch.profiler import ProfilerActivity, profile

    tr, device = build_trainer(a)
    if a.ssim_blur != "trainer":
        from functools import partial

        from structuregs.losses.photometric import image_loss

        loss = tr.fused_image_loss
        loss.fn = partial(image_loss, blur=a.ssim_blur)
    if a.gsplat_rasterization:
        import gsplat

        import structuregs.render.gsplat_backend as gb

        gb._rasterize = gsplat.rasterization
    cuda = device.type == "cuda"
    sync = torch.cuda.synchronize if cuda else (lambda: None)
    name = torch.cuda.get_device_name(0) if cuda else f"CPU, {torch.get_num_threads()} threads"
    start = tr.step
    d0 = tr.data[0]
    print(
        f"device: {name}; preset {a.preset}; {tr.model.num_gaussians} Gaussians; step {start}; "
        f"{'gsplat.rasterization' if a.gsplat_rasterization else 'gsplat kernels'}; "
        f"SSIM blur {a.ssim_blur}; "
        f"train {d0.width}x{d0.height}, structure {d0.struct_width}x{d0.struct_height}"
    )
    run_steps(tr, a.warmup, sync)
    rows = []
    for densify in (True, False):
        tr.step = start + a.warmup
        tr.strategy = replace(tr.strategy, enabled=densify)
        ms = 1000 * run_steps(tr, a.steps, sync)
        rows.append((densify, ms, tr.model.num_gaussians))
    tr.strategy = replace(tr.strategy, enabled=True)
    print(
        "\n| densification | ms / step | steps / s | Gaussians after |\n| --- | --- | --- | --- |"
    )
    for densify, ms, n in rows:
        print(f"| {'on' if densify else 'off'} | {ms:.1f} | {1000 / ms:.1f} | {n} |")

    if cuda:  # where the host waits for the device within one step (each wait drains the queue)
        import collections
        import warnings

        waits: collections.Counter = collections.Counter()
        torch.cuda.set_sync_debug_mode("warn")
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            tr.train_step()
            torch.cuda.set_sync_debug_mode("default")
        for w in caught:
            waits[f"{'/'.join(w.filename.split('/')[-2:])}:{w.lineno}"] += 1
        print(f"\nhost waits for the device in one step: {sum(waits.values())}")
        for where, n in waits.most_common():
            print(f"- {where}: {n}")

    acts = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if cuda else [])
    tr.step = start + a.warmup
    with profile(activities=acts) as prof:
        run_steps(tr, a.steps, sync)
    ev = prof.key_averages()
    if cuda:
        launches = sum(
            e.count
            for e in ev
            if e.key
            in ("cudaLaunchKernel", "cuLaunchKernel", "cudaLaunchKernelExC", "cuLaunchKernelEx")
        )
        print(f"\nkernel launches per step: {launches / a.steps:.0f}")

    def dev_time(e) -> float:
        return float(
            getattr(e, "device_time_total", None) or getattr(e, "cuda_time_total", 0.0) or 0.0
        )

    sections = [e for e in ev if e.key.startswith("sgs/")]
    print(
        f"\nsections over {a.steps} steps (ms per step):\n| section | CPU | device |\n| --- | --- | --- |"
    )
    for e in sorted(sections, key=lambda e: -(dev_time(e) if cuda else e.cpu_time_total)):
        print(
            f"| {e.key} | {e.cpu_time_total / 1000 / a.steps:.2f} | {dev_time(e) / 1000 / a.steps:.2f} |"
        )

    def table(sort_keys) -> None:  # the key's name differs between torch versions
        for key in sort_keys:
            try:
                print(ev.table(sort_by=key, row_limit=a.top, max_name_column_width=60))
                return
            except (AttributeError, KeyError, ValueError):
                continue

    if cuda:
        table(["self_device_time_total", "self_cuda_time_total"])
    table(["self_cpu_time_total"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
