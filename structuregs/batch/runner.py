"""``run_batch``: collect the tasks, skip the complete ones, run the rest on an engine, and keep
the manifest of results and the summary page up to date as tasks finish."""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from structuregs.batch.engines import Resources, make_engine, visible_gpus
from structuregs.batch.inputs import Task, collect_tasks
from structuregs.batch.results import totals, write_results
from structuregs.batch.summary import write_summary
from structuregs.batch.tasks import completed_row
from structuregs.errors import StructureGSError
from structuregs.io_utils import ensure_output_dir

LOCK_FILE = ".batch.lock"


@dataclass
class BatchOutcome:
    """What a batch did: every task's row (sorted by id), which ran now and which were already
    complete, and where the manifest and summary page are."""

    rows: list[dict[str, Any]]
    ran: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    results_json: Path | None = None
    results_csv: Path | None = None
    summary_html: Path | None = None
    seconds: float = 0.0

    @property
    def totals(self) -> dict[str, int]:
        return totals(self.rows)

    @property
    def exit_code(self) -> int:
        """0 when every task finished and passed its check, 1 when a check failed, 2 when a task
        failed or an asset could not be loaded."""
        t = self.totals
        if t["error"] or t["not_loaded"]:
            return 2
        return 1 if t["fail"] else 0


@contextlib.contextmanager
def _batch_lock(out: Path) -> Iterator[None]:
    """One batch at a time writes into an output folder (the lock goes with the process)."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / LOCK_FILE, "a+") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StructureGSError(
                f"another batch is writing into {out}; wait for it or choose another --out"
            ) from None
        yield


def _remove_stale_partials(tasks: list[Task]) -> None:
    """Temporary folders of tasks killed mid-way (``.<id>.tmp-*``, ``.<id>.old-*``): written by a
    batch into this output folder, never complete; the lock says no one is writing them."""
    for t in tasks:
        final = Path(t.out)
        for pattern in (f".{final.name}.tmp-*", f".{final.name}.old-*"):
            for p in final.parent.glob(pattern):
                if p.is_dir():
                    shutil.rmtree(p, ignore_errors=True)


def task_resources(
    kind: str, options: dict[str, Any], engine: str, cpus_per_task: int | None = None
) -> Resources:
    """CPU only for checks (and for runs on the CPU); one GPU for a run whose fit goes to CUDA
    (``device: cuda``, or ``auto`` with a GPU visible to the local engine)."""
    gpus = 0
    if kind == "run":
        device = options.get("device", "auto")
        if device == "cuda" or (device == "auto" and engine == "local" and visible_gpus()):
            gpus = 1
    return Resources(cpus=max(1, int(cpus_per_task or 1)), gpus=gpus)


def run_batch(
    kind: str,
    source: Path | str,
    out: Path | str,
    *,
    engine: str = "local",
    jobs: int | None = None,
    address: str | None = None,
    options: dict[str, Any] | None = None,
    cpus_per_task: int | None = None,
    shared_disk: bool = True,
    progress: bool = True,
) -> BatchOutcome:
    """Check every asset (kind "check") or reconstruct every capture (kind "run") of ``source``
    (a folder or a manifest file) into ``out/<task id>/``; ``options`` are the command line's
    defaults for every task; ``shared_disk=False`` (Ray) brings each task's output back to this
    machine instead of letting workers write into ``out``. Returns the outcome; results.json,
    results.csv and index.html are in ``out``."""
    t0 = time.perf_counter()
    out = Path(out).resolve()
    tasks = collect_tasks(source, kind, out, options)
    devices = {t.options.get("device", "auto") for t in tasks}
    resources = {task_resources(kind, t.options, engine, cpus_per_task) for t in tasks}
    if len(resources) > 1:
        raise StructureGSError(
            f"the tasks ask for different devices ({sorted(devices)}); run the "
            "CPU and the GPU captures as two batches"
        )
    res = resources.pop()
    runner = make_engine(engine, jobs=jobs, address=address, resources=res, shared_disk=shared_disk)
    rows: dict[str, dict[str, Any]] = {}
    ran: list[str] = []
    meta = {"kind": kind, "source": str(Path(source).resolve()), **runner.describe()}
    # OUT is marked as ours and may not overlap the input (a rerun into it is fine)
    ensure_output_dir(out, kind="batch", inputs=[source])
    with _batch_lock(out):
        _remove_stale_partials(tasks)
        pending = []
        for t in tasks:
            row = completed_row(t)
            if row is None:
                pending.append(t)
            else:
                rows[t.id] = row
        reused = sorted(rows)
        bar = _progress(len(tasks), len(reused), progress)

        def flush(final: bool) -> tuple[Path, Path, Path]:
            batch = {
                **meta,
                "ran": len(ran),
                "reused": len(reused),
                "complete": final,
                "seconds": round(time.perf_counter() - t0, 3),
                "load_average": [round(x, 2) for x in os.getloadavg()],
            }
            jpath, cpath = write_results(out, rows.values(), batch)
            return jpath, cpath, write_summary(out, list(rows.values()), batch)

        try:
            for row in runner.run(pending):
                rows[row["id"]] = row
                ran.append(row["id"])
                flush(final=False)
                if bar is not None:
                    bar.update(1)
                    counts = totals(rows.values())
                    bar.set_postfix(
                        passed=counts["pass"],
                        failed=counts["fail"] + counts["not_loaded"],
                        errors=counts["error"],
                        refresh=False,
                    )
        finally:
            if bar is not None:
                bar.close()
            _remove_stale_partials(pending)  # tasks stopped by Ctrl-C leave nothing behind
            jpath, cpath, html = flush(final=len(rows) == len(tasks))
    return BatchOutcome(
        rows=[rows[k] for k in sorted(rows)],
        ran=sorted(ran),
        reused=reused,
        results_json=jpath,
        results_csv=cpath,
        summary_html=html,
        seconds=time.perf_counter() - t0,
    )


def _progress(total: int, done: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=done, unit="task", desc="batch", dynamic_ncols=True)
