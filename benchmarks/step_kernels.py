"""The per-Gaussian and per-pixel pieces of a training step, each in the forms that were tried.

Forward + backward time of each form, on the device given, printed as one markdown table:

- ``world``: the part transforms onto N Gaussians (means and full covariances), as
  ``A[part_ids]`` with batched 3x3 ``@`` (the old form), ``index_select`` with ``@``,
  ``index_select`` with elementwise products and a one-hot matrix product with elementwise
  products (:func:`structuregs.model.parts.gaussians_world` uses the second on the CPU, the
  third on CUDA);
- ``ssim``: the photometric loss's SSIM at H x W for both states, as the separable grouped
  convolution (:func:`structuregs.losses.photometric.ssim_map`) and as two matrix products with
  banded Gaussian matrices (slower on an H100 and on the CPU: not used).

    python benchmarks/step_kernels.py --device cuda --ns 100000 600000 2000000 --sizes 800
    python benchmarks/step_kernels.py --device cpu --ns 6000 --sizes 80 160
"""

from __future__ import annotations

import argparse
import sys
import time
from functools import partial
from pathlib import Path

import torch
import torch.nn.functional as F

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from structuregs.losses.photometric import ssim_map  # noqa: E402
from structuregs.model.parts import gaussians_world  # noqa: E402
from structuregs.model.rotations import quat_to_rotmat  # noqa: E402


def world_indexing_bmm(A, b, pid, mu, quats, log_scales):
    """The old form: advanced indexing, whose backward is a sort-based serial accumulation."""
    Ag = A[pid]
    means = (Ag @ mu.unsqueeze(-1)).squeeze(-1) + b[pid]
    L = Ag @ (quat_to_rotmat(quats) * log_scales.exp().unsqueeze(-2))
    return means, L @ L.transpose(-1, -2)


def world_onehot(A, b, pid, mu, quats, log_scales):
    K = A.shape[0]
    onehot = F.one_hot(pid, K).to(A.dtype)  # [N, K]
    Ag = (onehot @ A.reshape(K, 9)).reshape(-1, 3, 3)
    means = (Ag * mu.unsqueeze(-2)).sum(-1) + onehot @ b
    M = quat_to_rotmat(quats) * log_scales.exp().unsqueeze(-2)
    L = (Ag.unsqueeze(-1) * M.unsqueeze(-3)).sum(-2)
    return means, (L.unsqueeze(-2) * L.unsqueeze(-3)).sum(-1)


WORLD_FORMS = {
    "A[pid] + bmm (old)": world_indexing_bmm,
    "index_select + bmm (CPU)": partial(gaussians_world, elementwise=False),
    "index_select + elementwise (CUDA)": partial(gaussians_world, elementwise=True),
    "one-hot matmul + elementwise": world_onehot,
}


def ssim_banded_matmul(pred, gt, window_size=11, sigma=1.5):
    """SSIM with each 1D pass of the Gaussian window as a product with a banded matrix
    (G_H @ m @ G_W^T, zero padding): the same values as the grouped convolutions, on GEMM units."""
    from structuregs.losses.photometric import SSIM_C1, SSIM_C2, _gaussian_kernel_1d

    def band(n, like):
        g = _gaussian_kernel_1d(window_size, sigma, like)
        idx = torch.arange(n, device=like.device)
        d = idx[None, :] - idx[:, None] + window_size // 2
        inside = (d >= 0) & (d < window_size)
        return torch.where(inside, g[d.clamp(0, window_size - 1)], torch.zeros_like(g[0]))

    D = pred.shape[-1]
    x, y = pred.permute(0, 3, 1, 2), gt.permute(0, 3, 1, 2)
    m = torch.cat([x, y, x * x, y * y, x * y], dim=1)
    f = torch.matmul(torch.matmul(band(m.shape[-2], m), m), band(m.shape[-1], m).T)
    mu_x, mu_y, e_xx, e_yy, e_xy = f.split(D, dim=1)
    num = (2 * mu_x * mu_y + SSIM_C1) * (2 * (e_xy - mu_x * mu_y) + SSIM_C2)
    den = (mu_x**2 + mu_y**2 + SSIM_C1) * (e_xx - mu_x**2 + e_yy - mu_y**2 + SSIM_C2)
    return (num / den).permute(0, 2, 3, 1)


SSIM_FORMS = {"grouped conv (used)": ssim_map, "banded matmul": ssim_banded_matmul}


def timed(fn, sync, repeats: int) -> float:
    """Milliseconds per call of ``fn`` (forward + backward), median of ``repeats`` after a warm-up."""
    fn()
    sync()
    times = []
    for _ in range(repeats):
        sync()
        t = time.perf_counter()
        fn()
        sync()
        times.append(time.perf_counter() - t)
    times.sort()
    return 1000 * times[len(times) // 2]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--ns", type=int, nargs="+", default=[100_000, 600_000])
    ap.add_argument("--parts", type=int, default=3)
    ap.add_argument("--sizes", type=int, nargs="+", default=[800])
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--threads", type=int, default=1, help="torch threads on the CPU")
    a = ap.parse_args(argv)
    dev = torch.device(a.device)
    if dev.type == "cpu":
        torch.set_num_threads(a.threads)
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)
    name = torch.cuda.get_device_name(0) if dev.type == "cuda" else "CPU"
    print(f"device: {name}, torch {torch.__version__}, threads {torch.get_num_threads()}\n")
    g = torch.Generator(device="cpu").manual_seed(0)

    print("| world (fwd+bwd) | " + " | ".join(f"N = {n:,}" for n in a.ns) + " |")
    print("| --- |" + " --- |" * len(a.ns))
    rows: dict[str, list[str]] = {k: [] for k in WORLD_FORMS}
    for n in a.ns:
        K = a.parts
        leaf = [
            torch.randn(K, 3, 3, generator=g),
            torch.randn(K, 3, generator=g),
            None,
            torch.randn(n, 3, generator=g),
            torch.randn(n, 4, generator=g),
            torch.randn(n, 3, generator=g) * 0.1 - 3,
        ]
        pid = torch.randint(0, K, (n,), generator=g).to(dev)
        args = [None if t is None else t.to(dev).requires_grad_() for t in leaf]
        args[2] = pid
        ref = None
        for k, form in WORLD_FORMS.items():

            def step(form=form, args=args):
                m, c = form(*args)
                (m.square().sum() + c.square().sum()).backward()
                return m, c

            ms = timed(step, sync, a.repeats)
            m, c = form(*args)
            if ref is None:
                ref = (m.detach(), c.detach())
            err = max(
                float((m - ref[0]).abs().max().detach()), float((c - ref[1]).abs().max().detach())
            )
            rows[k].append(f"{ms:.2f} ms" + ("" if err < 1e-3 else f" (differs by {err:.1e})"))
    for k, r in rows.items():
        print(f"| {k} | " + " | ".join(r) + " |")

    print("\n| SSIM of 2 images (fwd+bwd) | " + " | ".join(f"{s} px" for s in a.sizes) + " |")
    print("| --- |" + " --- |" * len(a.sizes))
    srows: dict[str, list[str]] = {k: [] for k in SSIM_FORMS}
    for s in a.sizes:
        pred = torch.rand(2, s, s, 3, generator=g).to(dev).requires_grad_()
        gt = torch.rand(2, s, s, 3, generator=g).to(dev)
        ref_s = None
        for k, form in SSIM_FORMS.items():

            def sstep(form=form, pred=pred, gt=gt):
                (1 - form(pred, gt).mean()).backward()

            ms = timed(sstep, sync, a.repeats)
            v = form(pred, gt).detach()
            ref_s = v if ref_s is None else ref_s
            err = float((v - ref_s).abs().max())
            srows[k].append(f"{ms:.2f} ms" + ("" if err < 1e-4 else f" (differs by {err:.1e})"))
    for k, r in srows.items():
        print(f"| {k} | " + " | ".join(r) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
