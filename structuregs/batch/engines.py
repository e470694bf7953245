"""Where a batch's tasks run: a local process pool (the default) or a Ray cluster.

Both engines take the same :class:`~structuregs.batch.inputs.Task` objects, run the same
top-level function (:func:`structuregs.batch.tasks.execute_task`) and yield result rows as tasks
finish; the batch sorts them, so the results do not depend on the engine or on completion order.

Resources: a check, meshing or CoACD needs CPU only; a fit on CUDA takes one GPU. The local
engine starts one worker per visible GPU for CUDA fits (each worker sees its GPU alone through
``CUDA_VISIBLE_DEVICES``); Ray is told ``num_gpus=1`` and picks the GPU itself.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
from collections.abc import Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from structuregs.batch.cores import machine_cores
from structuregs.batch.inputs import Task
from structuregs.batch.tasks import error_row, execute_task, execute_task_shipped, unpack_output
from structuregs.errors import MissingDependencyError, StructureGSError
from structuregs.safety import check_reachable, exit_with_parent

ENGINES = ("local", "ray")
RAY_CONNECT_TIMEOUT_S = 10.0
"""Seconds to wait for a Ray cluster at ``--address`` to answer before giving up."""


@dataclass(frozen=True)
class Resources:
    """What one task of the batch asks for: ``cpus`` cores (its stages' per-part parallelism stays
    within them) and ``gpus`` (0 or 1)."""

    cpus: int = 1
    gpus: int = 0


def visible_gpus() -> list[str]:
    """CUDA devices this process may use, as ``CUDA_VISIBLE_DEVICES`` names them."""
    env = os.environ.get("CUDA_VISIBLE_DEVICES")
    if env is not None:
        return [d.strip() for d in env.split(",") if d.strip() and d.strip() != "-1"]
    try:
        import torch

        return [str(i) for i in range(torch.cuda.device_count())]
    except Exception:  # noqa: BLE001  (no torch CUDA runtime: no GPU)
        return []


def _init_worker(gpu_queue) -> None:
    exit_with_parent()  # a killed batch leaves no worker writing into OUT behind it
    if gpu_queue is not None:
        os.environ["CUDA_VISIBLE_DEVICES"] = gpu_queue.get()


class LocalEngine:
    """A process pool on this machine (spawned workers: no state inherited from the driver).

    jobs: tasks at once (default: the machine's cores / ``resources.cpus``, or one per visible
    GPU for GPU tasks).
    """

    name = "local"

    def __init__(self, jobs: int | None = None, resources: Resources = Resources()):
        self.resources = resources
        self.gpus = visible_gpus() if resources.gpus else []
        if resources.gpus and not self.gpus:
            raise StructureGSError(
                "GPU tasks were asked for (--device cuda) but no CUDA device "
                "is visible; use --device cpu"
            )
        default = len(self.gpus) if self.gpus else max(1, machine_cores() // resources.cpus)
        self.jobs = max(1, int(jobs or default))
        if self.gpus and self.jobs > len(self.gpus):
            raise StructureGSError(
                f"--jobs {self.jobs}: one CUDA fit per GPU, and "
                f"{len(self.gpus)} are visible ({','.join(self.gpus)})"
            )

    def describe(self) -> dict[str, Any]:
        return {
            "engine": self.name,
            "jobs": self.jobs,
            "cpus_per_task": self.resources.cpus,
            "gpus": self.gpus,
        }

    def run(self, tasks: Sequence[Task]) -> Iterator[dict[str, Any]]:
        """Rows as tasks finish. A worker that dies (killed, out of memory, a crash in native
        code) fails the tasks that were running; the pool is started again for the rest."""
        pending = list(tasks)
        while pending:
            pending = yield from self._run_pool(pending)

    def _run_pool(self, tasks: list[Task]):
        ctx = mp.get_context("spawn")
        queue = None
        if self.gpus:
            queue = ctx.Queue()
            for g in self.gpus[: self.jobs]:
                queue.put(g)
        pool = cf.ProcessPoolExecutor(
            max_workers=min(self.jobs, len(tasks)),
            mp_context=ctx,
            initializer=_init_worker,
            initargs=(queue,),
        )
        futures = {pool.submit(execute_task, t, self.resources.cpus): t for t in tasks}
        broken: list[Task] = []
        cause: BaseException | None = None
        finished = False
        try:
            for fut in cf.as_completed(futures):
                try:
                    yield fut.result()
                except BrokenProcessPool as e:
                    broken.append(futures[fut])
                    cause = e
                except Exception as e:  # noqa: BLE001  (the task could not be sent or returned)
                    yield error_row(futures[fut], e)
            finished = True
        finally:
            if not finished:  # Ctrl-C: stop the running tasks now rather than wait for them
                _terminate_workers(pool)
            pool.shutdown(wait=True, cancel_futures=True)
        # the tasks that had started have a temporary folder: those were running when a worker
        # died (the pool ends the other workers too); the rest never started and go on
        started = {t.id for t in broken if _started(t)}
        if broken and not started:  # the workers could not even start: no point in retrying
            assert cause is not None  # set with each broken task
            for task in broken:
                yield error_row(task, cause)
            return []
        again = []
        for task in sorted(broken, key=lambda t: t.id):
            if task.id in started:
                yield error_row(
                    task,
                    RuntimeError(
                        "the worker process running this task died (killed, out of memory or a "
                        "crash in native code); run the batch again to retry it"
                    ),
                )
            else:
                again.append(task)
        return again


def _started(task: Task) -> bool:
    final = Path(task.out)
    return any(p.is_dir() for p in final.parent.glob(f".{final.name}.tmp-*"))


def _terminate_workers(pool: cf.ProcessPoolExecutor) -> None:
    """End a pool's worker processes. A task killed this way leaves only its temporary folder,
    which the next batch removes. (``ProcessPoolExecutor`` has no public way to do this before
    Python 3.14's ``terminate_workers``.)"""
    if hasattr(pool, "terminate_workers"):
        pool.terminate_workers()
        return
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        if proc.is_alive():
            proc.terminate()


class RayEngine:
    """Ray tasks, on a local Ray instance or a cluster (``address``: "auto", "ray://HOST:10001",
    "HOST:6379"). An already initialized Ray (``ray.init`` by the caller) is used as it is."""

    name = "ray"

    def __init__(
        self,
        address: str | None = None,
        resources: Resources = Resources(),
        jobs: int | None = None,
        shared_disk: bool = True,
    ):
        try:
            import ray
        except ImportError as e:
            raise MissingDependencyError(
                f"--engine ray needs Ray ({e}); pip install 'structuregs[ray]' (or ray)"
            ) from e
        if address and not ray.is_initialized():  # before OUT is made: nothing is written
            check_reachable(address, "--address", RAY_CONNECT_TIMEOUT_S)
        self.address = address
        self.resources = resources
        self.jobs = jobs
        self.shared_disk = shared_disk

    def describe(self) -> dict[str, Any]:
        return {
            "engine": self.name,
            "address": self.address,
            "cpus_per_task": self.resources.cpus,
            "gpus_per_task": self.resources.gpus,
            "jobs": self.jobs,
            "shared_disk": self.shared_disk,
        }

    def run(self, tasks: Sequence[Task]) -> Iterator[dict[str, Any]]:
        import ray

        if not tasks:
            return
        started = not ray.is_initialized()
        if started:  # this batch's own connection (or local instance), closed at its end
            ray.init(address=self.address, include_dashboard=False, log_to_driver=False)
        fn = execute_task if self.shared_disk else execute_task_shipped
        remote = ray.remote(fn).options(
            num_cpus=self.resources.cpus, num_gpus=self.resources.gpus, max_retries=0
        )
        waiting = list(tasks)
        running: dict[Any, Task] = {}
        limit = self.jobs or len(tasks)  # Ray's own scheduler queues by resources
        try:
            while waiting or running:
                while waiting and len(running) < limit:
                    t = waiting.pop(0)
                    running[remote.remote(t, self.resources.cpus)] = t
                ready, _ = ray.wait(list(running), num_returns=1)
                for ref in ready:
                    task = running.pop(ref)
                    try:
                        row = ray.get(ref)
                        if not self.shared_disk:
                            row, archive = row
                            unpack_output(task, archive)
                    except Exception as e:  # noqa: BLE001  (worker crash, lost node, bad unpack)
                        row = error_row(task, e)
                    yield row
        finally:
            for ref in running:
                ray.cancel(ref, force=True)
            if started:
                ray.shutdown()


def make_engine(
    name: str,
    *,
    jobs: int | None = None,
    address: str | None = None,
    resources: Resources = Resources(),
    shared_disk: bool = True,
):
    if name == "local":
        if address:
            raise StructureGSError("--address is for --engine ray")
        if not shared_disk:
            raise StructureGSError(
                "--no-shared-disk is for --engine ray (local workers share this machine's disk)"
            )
        return LocalEngine(jobs=jobs, resources=resources)
    if name == "ray":
        return RayEngine(address=address, resources=resources, jobs=jobs, shared_disk=shared_disk)
    raise StructureGSError(f"unknown engine {name!r}; choose one of {list(ENGINES)}")
