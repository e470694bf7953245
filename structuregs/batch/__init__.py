"""Batch mode: check hundreds of URDF/MJCF assets or reconstruct hundreds of captures, on a local
process pool (default) or a Ray cluster, resumably (docs/batch.md).

    from structuregs.batch import run_batch
    outcome = run_batch("check", "assets/", "out/batch-check")              # local pool
    outcome = run_batch("run", "captures.yaml", "out/batch", engine="ray")  # Ray
    outcome.rows        # one result row per task, sorted by id
    outcome.exit_code   # 0 all pass, 1 a check failed, 2 a task failed / an asset not loadable

Names are imported on first use, so that ``structuregs --help`` stays light.
"""

from importlib import import_module

_EXPORTS = {
    "run_batch": "runner",
    "BatchOutcome": "runner",
    "Task": "inputs",
    "collect_tasks": "inputs",
    "execute_task": "tasks",
    "comparable": "results",
    "read_results": "results",
}
__all__ = [
    "BatchOutcome",
    "Task",
    "collect_tasks",
    "comparable",
    "execute_task",
    "read_results",
    "run_batch",
]


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(import_module(f"structuregs.batch.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'structuregs.batch' has no attribute {name!r}")
