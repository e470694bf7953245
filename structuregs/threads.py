"""How many CPU threads torch uses: one rule, applied by the CLI entry point and the pipeline.

torch's default (one intra-op thread per core) is slow on a small, shared machine: with two
threads on two busy cores a fit step took longer than with one, because each thread spins
waiting for the other while the other core is taken (BENCHMARKS.md, "Torch threads"). So the
default is one thread. ``$STRUCTUREGS_THREADS`` overrides it; a batch task given a share of the
machine (``$STRUCTUREGS_CORES``) uses that share. CUDA work is unaffected.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import os
import sys

from structuregs.errors import StructureGSError

THREADS_ENV = "STRUCTUREGS_THREADS"
DEFAULT_TORCH_THREADS = 1


def torch_threads_wanted(threads: int | None = None) -> int:
    """The thread count to use: ``threads`` if given, else ``$STRUCTUREGS_THREADS``, else the
    batch share ``$STRUCTUREGS_CORES``, else :data:`DEFAULT_TORCH_THREADS`."""
    if threads is None:
        value = os.environ.get(THREADS_ENV, "").strip()
        if value:
            try:
                threads = int(value)
            except ValueError:
                threads = 0
            if threads <= 0:
                raise StructureGSError(
                    f"{THREADS_ENV}={value!r} is not a positive whole number of threads; "
                    f"set it to 1 (the default), 2, ... or unset it"
                )
        else:
            from structuregs.batch.cores import CORES_ENV, cores_given

            threads = cores_given() if os.environ.get(CORES_ENV) else DEFAULT_TORCH_THREADS
    if isinstance(threads, bool) or int(threads) != threads or threads <= 0:
        raise StructureGSError(f"torch threads must be a positive whole number, got {threads!r}")
    return int(threads)


def set_torch_threads(threads: int | None = None) -> int:
    """Set torch's intra-op thread count by :func:`torch_threads_wanted`; returns it."""
    import torch

    n = torch_threads_wanted(threads)
    if torch.get_num_threads() != n:
        torch.set_num_threads(n)
    return n


def set_torch_threads_on_import(threads: int | None = None) -> int:
    """Like :func:`set_torch_threads`, but without importing torch: if torch is not loaded yet,
    the count is set right after its first import (so that ``structuregs --help`` and commands
    without torch do not pay for loading it). Returns the count."""
    n = torch_threads_wanted(threads)
    if "torch" in sys.modules:
        return set_torch_threads(n)
    if not any(isinstance(f, _TorchThreadsFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, _TorchThreadsFinder(n))
    return n


class _TorchThreadsFinder(importlib.abc.MetaPathFinder):
    """Finds ``torch`` with the other finders and sets its thread count once it has loaded."""

    def __init__(self, threads: int):
        self.threads = threads

    def find_spec(self, fullname, path=None, target=None):
        if fullname != "torch":
            return None
        sys.meta_path.remove(self)  # one shot; also keeps the lookup below from finding us
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        if spec is None or spec.loader is None:
            return spec
        loader, threads = spec.loader, self.threads
        exec_module = loader.exec_module

        def exec_then_set(module):
            exec_module(module)
            module.set_num_threads(threads)

        loader.exec_module = exec_then_set
        return spec
