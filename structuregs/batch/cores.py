"""How many cores one run may use, and a small parallel map over independent per-part work.

A batch gives each of its parallel tasks a share of the machine through ``STRUCTUREGS_CORES``
(set in the task's worker); a run started by hand uses the CPUs this process may run on. Stages
whose work is independent per part (CoACD per link, TSDF fusion per part) map over the parts
with at most that many threads. Threads overlap where the work leaves the GIL: CoACD runs in a
subprocess per link, and the depth renders of TSDF fusion are torch kernels; open3d's
integration and scikit-image's marching cubes hold the GIL (measured), so those steps of two
parts take turns.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
from collections.abc import Callable, Iterable, Sequence
from typing import TypeVar

CORES_ENV = "STRUCTUREGS_CORES"

T = TypeVar("T")
R = TypeVar("R")


def machine_cores() -> int:
    """CPUs this process may run on (its affinity mask, not the host's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def cores_given() -> int:
    """``$STRUCTUREGS_CORES`` when set to a positive integer, else :func:`machine_cores`."""
    value = os.environ.get(CORES_ENV, "").strip()
    if value:
        try:
            n = int(value)
        except ValueError:
            n = 0
        if n > 0:
            return n
    return machine_cores()


def parallel_map(fn: Callable[[T], R], items: Iterable[T], workers: int | None = None) -> list[R]:
    """``[fn(x) for x in items]`` in input order, on up to ``workers`` threads (default: the cores
    given). One item or one worker runs inline; the first exception is raised after the others
    finish, so no thread is left running."""
    seq: Sequence[T] = list(items)
    n = min(len(seq), max(1, workers if workers is not None else cores_given()))
    if n <= 1:
        return [fn(x) for x in seq]
    with cf.ThreadPoolExecutor(max_workers=n) as pool:
        futures = [pool.submit(fn, x) for x in seq]
        cf.wait(futures)
    return [f.result() for f in futures]
