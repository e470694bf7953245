"""Fused kernels for the fixed-size parts of a training step (``train.fuse``).

On a GPU the paper step is bound by the host: every small tensor operation is a kernel launch
and an autograd node. The image loss (L1 + SSIM over the rendered images) and the structure
losses (coverage and margin over the structure images) run on tensors whose shapes never change
during a fit (the views per step and the image sizes are fixed), so ``torch.compile`` fuses each
into a few kernels, forward and backward, compiled once. What varies in size (the Gaussians,
which densification grows and prunes) stays eager.

A function that fails to compile (no compiler toolchain, an unsupported operation) falls back
to its eager form with one warning; under ``no_grad`` the eager form is used too (a second
compiled variant would buy nothing there).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import torch

log = logging.getLogger(__name__)


class Fused:
    """``fn`` through ``torch.compile`` (fixed shapes, one graph) when enabled, else ``fn``."""

    def __init__(self, fn: Callable[..., Any], enabled: bool) -> None:
        self.fn = fn
        self.enabled = enabled
        self._compiled: Callable[..., Any] | None = None
        self.failed: str | None = None

    def __call__(self, *args: Any) -> Any:
        if not self.enabled or self.failed is not None or not torch.is_grad_enabled():
            return self.fn(*args)
        if self._compiled is None:
            self._compiled = torch.compile(self.fn, dynamic=False, fullgraph=True)
        try:
            return self._compiled(*args)
        except Exception as exc:  # a toolchain or lowering problem: the eager form is exact
            self.failed = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            log.warning(
                "train.fuse: %s could not be compiled (%s); it runs unfused",
                getattr(self.fn, "__name__", "a loss"),
                self.failed,
            )
            return self.fn(*args)


def fuse_enabled(setting: str, device: torch.device) -> bool:
    """``train.fuse``: "auto" (on CUDA), "on" or "off"."""
    if setting not in ("auto", "on", "off"):
        raise ValueError(f'train.fuse must be "auto", "on" or "off", got {setting!r}')
    return setting == "on" or (setting == "auto" and device.type == "cuda")
