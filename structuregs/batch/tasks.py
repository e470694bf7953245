"""The task functions a batch runs: plain top-level functions, so that the local process pool and
Ray workers run the very same code on the same :class:`~structuregs.batch.inputs.Task`.

Each task writes into a temporary folder beside its output folder and renames it into place once
everything, ``result.json`` last, is written (``structuregs.io_utils.atomic_output_dir``): a task
killed halfway leaves no half-written folder, and a folder with a ``result.json`` made from the
same input and options is complete, so a rerun skips it. A task's own failure (bad input, a stage
that raises) is returned as a row with ``status: error``; it never stops the batch.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import time
import traceback
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

from structuregs.batch.inputs import Task
from structuregs.batch.results import read_tagged_json
from structuregs.errors import StructureGSError
from structuregs.io_utils import atomic_output_dir, write_json
from structuregs.run_layout import CHECK_REPORT_FILE, JUNIT_FILE, AssetLayout, RunLayout
from structuregs.safety import umask_mode

RESULT_FILE = "result.json"
LOG_FILE = "log.txt"
THUMB_FILE = "thumb.png"
RESULT_FORMAT = "structuregs-batch-task"
RESULT_VERSION = 1
VERDICTS = {0: "pass", 1: "fail", 2: "not_loaded"}
THUMB_SIZE = (160, 120)
LOG_TAIL_LINES = 20


class TaskOutputError(StructureGSError):
    """A task's output folder exists but was not written by a batch."""


def read_result(out: Path | str) -> dict[str, Any] | None:
    """The ``result.json`` of a task folder, or None when there is none (or it is not ours)."""
    return read_tagged_json(Path(out) / RESULT_FILE, RESULT_FORMAT)


def completed_row(task: Task) -> dict[str, Any] | None:
    """The result row of ``task`` when its output folder is complete for this very input and
    options; None when the task still has to run."""
    data = read_result(task.out)
    if data is None or data.get("task") != json.loads(json.dumps(task.key())):
        return None
    return data.get("row")


def execute_task(task: Task, cpus: int | None = None) -> dict[str, Any]:
    """Run one task in this process within ``cpus`` cores (None: the cores given); returns its
    result row. Never raises for the task's own failure; Ctrl-C and worker shutdown propagate,
    leaving no output folder behind."""
    if cpus:
        from structuregs.batch.cores import CORES_ENV

        os.environ[CORES_ENV] = str(int(cpus))
        os.environ["OMP_NUM_THREADS"] = str(int(cpus))
    done = completed_row(task)
    if done is not None:
        return done
    final = Path(task.out)
    t0 = time.perf_counter()
    try:
        if final.exists() and read_result(final) is None:
            raise TaskOutputError(
                f"{final} exists and was not written by structuregs batch; move it away or "
                "choose another --out"
            )
        handler = {"check": _check_task, "run": _run_task}[task.kind]
        with atomic_output_dir(final) as tmp:
            os.chmod(tmp, umask_mode(0o777))
            try:
                with _output_to(tmp / LOG_FILE):
                    row = handler(task, tmp)
            except Exception as e:
                with contextlib.suppress(AttributeError):  # the folder goes with the exception
                    setattr(e, "log_tail", _tail(tmp / LOG_FILE))  # noqa: B010 (not an Exception field)
                raise
            row["seconds"]["total"] = round(time.perf_counter() - t0, 3)
            fix_paths(tmp, tmp, final)
            write_json(
                tmp / RESULT_FILE,
                {
                    "format": RESULT_FORMAT,
                    "version": RESULT_VERSION,
                    "task": task.key(),
                    "row": row,
                },
            )
        return row
    except Exception as e:  # noqa: BLE001  (any failure of one task is that task's result)
        return error_row(task, e, time.perf_counter() - t0)


def error_row(task: Task, exc: BaseException, seconds: float = 0.0) -> dict[str, Any]:
    message = f"{type(exc).__name__}: {exc}" if not isinstance(exc, StructureGSError) else str(exc)
    row = base_row(task, "error")
    row["error"] = message.strip().splitlines()[0] if message.strip() else type(exc).__name__
    tail = getattr(exc, "log_tail", None)
    if not isinstance(exc, StructureGSError):
        tail = (tail or "") + "".join(
            traceback.format_exception(type(exc), exc, exc.__traceback__, limit=6)
        )
    row["log_tail"] = tail or ""
    row["seconds"] = {"total": round(seconds, 3)}
    return row


def base_row(task: Task, status: str) -> dict[str, Any]:
    return {
        "id": task.id,
        "kind": task.kind,
        "input": task.input,
        "options": task.options,
        "status": status,
        "verdict": "",
        "exit_code": None,
        "error": "",
        "joints": [],
        "counts": {},
        "failed_rules": [],
        "metrics": {},
        "outputs": {},
        "seconds": {},
    }


# ----------------------------------------------------------------------------- check


def check_config(options: dict[str, Any]):
    from sim_checks.config import CheckConfig, Tolerances

    opts = dict(options)
    tol = Tolerances().updated(opts.pop("tolerances", None) or {})
    if "skip" in opts:
        opts["skip"] = tuple(opts["skip"])
    return CheckConfig(**opts, tolerances=tol)


def _check_task(task: Task, out: Path) -> dict[str, Any]:
    from sim_checks import run_checks, write_json_report, write_junit

    t0 = time.perf_counter()
    report = run_checks(task.input, check_config(task.options))
    seconds = {"check": round(time.perf_counter() - t0, 3)}
    write_json_report(report, out / CHECK_REPORT_FILE)
    write_junit(report, out / JUNIT_FILE)
    row = base_row(task, "ok")
    row["exit_code"] = report.exit_code
    row["verdict"] = VERDICTS[report.exit_code]
    row["error"] = report.load_error or ""
    row["counts"] = report.counts()
    fails = report.failures()
    row["failed_rules"] = sorted({r.name for r in fails})
    row["failures"] = [f"{r.model}: {r.name}[{r.subject}]: {r.message}" for r in fails]
    row["joints"] = _asset_joints(report.models)
    row["outputs"] = {"report": f"{task.id}/report.json", "junit": f"{task.id}/junit.xml"}
    t1 = time.perf_counter()
    if _thumbnail(_render_target(Path(task.input)), out / THUMB_FILE):
        row["outputs"]["thumbnail"] = f"{task.id}/{THUMB_FILE}"
    seconds["thumbnail"] = round(time.perf_counter() - t1, 3)
    row["seconds"] = seconds
    return row


def _asset_joints(models: list[str]) -> list[dict[str, str]]:
    """Name and type of each joint of the asset's first model (its URDF when it has both)."""
    if not models:
        return []
    from sim_checks.model_info import read_model

    try:
        info = read_model(Path(models[0]))
    except StructureGSError:
        return []
    return [{"name": j.name, "type": j.type} for j in info.joints if j.type != "fixed"]


def _render_target(asset: Path) -> Path:
    if asset.is_dir():
        layout = AssetLayout(asset)
        for path in (layout.scene, layout.mjcf, layout.urdf):
            if path.is_file():
                return path
    return asset


def _thumbnail(model: Path, dst: Path) -> bool:
    """A small MuJoCo render of the model halfway through its joint ranges; False when MuJoCo
    cannot load it (the check report says why)."""
    from PIL import Image

    from structuregs.report.sim_render import joint_sweep_frames

    try:
        frames = joint_sweep_frames(model, n_frames=3, width=THUMB_SIZE[0], height=THUMB_SIZE[1])
    except Exception:  # noqa: BLE001  (an unloadable asset has no picture; its report has the reason)
        return False
    Image.fromarray(frames[len(frames) // 2]).save(dst)
    return True


# ----------------------------------------------------------------------------- run


def pipeline_config(options: dict[str, Any]):
    from structuregs.settings.resolve import from_options

    return from_options(**{k: v for k, v in options.items() if k != "name"}, progress=False)


def _run_task(task: Task, out: Path) -> dict[str, Any]:
    from structuregs.pipeline.run import run_pipeline

    _limit_torch_threads()
    name = str(task.options.get("name") or task.id)
    summary = run_pipeline(task.input, out, pipeline_config(task.options), name=name)
    row = base_row(task, "ok")
    check = summary.get("check")
    row["verdict"] = check or ""
    run = RunLayout(out)
    report = run.check_report
    if report.is_file():
        data = json.loads(report.read_text())
        row["exit_code"] = data.get("exit_code")
        row["counts"] = data.get("counts", {})
        row["failed_rules"] = sorted(
            {r["name"] for r in data.get("results", []) if r.get("status") == "fail"}
        )
    joints = run.joints
    if joints.is_file():
        row["joints"] = [
            {"name": j["name"], "type": j["type"]}
            for j in json.loads(joints.read_text()).get("joints", [])
        ]
    row["metrics"] = _run_metrics(out)
    row["outputs"] = {
        k: f"{task.id}/{v.relative_to(out).as_posix()}"
        for k, v in (
            ("report", run.check_report),
            ("html", run.report),
            ("urdf", run.asset.urdf),
            ("mjcf", run.asset.mjcf),
        )
        if v.is_file()
    }
    t0 = time.perf_counter()
    if _thumbnail(_render_target(run.asset_dir), out / THUMB_FILE):
        row["outputs"]["thumbnail"] = f"{task.id}/{THUMB_FILE}"
    row["seconds"] = {
        **{k: round(float(v), 3) for k, v in summary["timings"].items()},
        "thumbnail": round(time.perf_counter() - t0, 3),
    }
    return row


def _run_metrics(out: Path) -> dict[str, Any]:
    """Key numbers of a run: the evaluation summary (when the capture has ground truth) and the
    fit's last total loss."""
    metrics: dict[str, Any] = {}
    ev = RunLayout(out).eval
    if ev.is_file():
        summary = json.loads(ev.read_text()).get("summary", {})
        metrics.update({k: v for k, v in summary.items() if isinstance(v, (int, float))})
    losses = RunLayout(out).fit.losses
    if losses.is_file():
        import csv

        with open(losses, newline="") as f:
            rows = list(csv.DictReader(f))
        if rows and "total" in rows[-1]:
            metrics["final_loss"] = float(rows[-1]["total"])
    return metrics


def _limit_torch_threads() -> None:
    """A task given a share of the machine keeps torch within it (two busy threads on one
    core run many times slower than one)."""
    from structuregs.batch.cores import CORES_ENV, cores_given

    if os.environ.get(CORES_ENV):
        import torch

        torch.set_num_threads(cores_given())


def fix_paths(folder: Path, written_in: Path, final: Path) -> None:
    """Files that record their own folder's absolute path (pipeline.json) name the final folder,
    not the temporary one (or the other machine's) they were written in."""
    old, new = str(written_in.resolve()), str(final.resolve())
    for p in (RunLayout(folder).summary,):
        if p.is_file():
            text = p.read_text()
            if old in text:
                p.write_text(text.replace(old, new))


# ----------------------------------------------------------------------------- no shared disk


def execute_task_shipped(task: Task, cpus: int | None = None) -> tuple[dict[str, Any], bytes]:
    """:func:`execute_task` on a worker that does not share the driver's disk: the task runs in a
    folder of the worker's own, and its complete output comes back as a tar archive (empty when
    the task failed) for :func:`unpack_output` to put in place on the driver."""
    import io
    import tarfile
    import tempfile

    with tempfile.TemporaryDirectory(prefix="structuregs-batch-") as local:
        here = Path(local) / task.id
        row = execute_task(replace(task, out=str(here)), cpus)
        if row["status"] != "ok" or not here.is_dir():
            return row, b""
        fix_paths(here, here, Path(task.out))
        buf = io.BytesIO()
        with tarfile.open(fileobj=buf, mode="w:gz") as tar:
            tar.add(here, arcname=task.id)
        return row, buf.getvalue()


def unpack_output(task: Task, archive: bytes) -> None:
    """Put a shipped task folder in place as ``task.out``, atomically (a kill while unpacking
    leaves only a temporary folder, which the next batch removes)."""
    import io
    import tarfile

    if not archive:
        return
    final = Path(task.out)
    if final.exists() and read_result(final) is None:
        raise TaskOutputError(
            f"{final} exists and was not written by structuregs batch; move "
            "it away or choose another --out"
        )
    with atomic_output_dir(final) as tmp:
        os.chmod(tmp, umask_mode(0o777))
        with tarfile.open(fileobj=io.BytesIO(archive), mode="r:gz") as tar:
            if hasattr(tarfile, "data_filter"):  # Python >= 3.12 and recent 3.10/3.11
                tar.extractall(tmp, filter="data")
            else:  # an archive of a task folder: plain files and folders only
                tar.extractall(tmp)
        for p in (tmp / task.id).iterdir():
            p.rename(tmp / p.name)
        (tmp / task.id).rmdir()


# ----------------------------------------------------------------------------- logs


@contextlib.contextmanager
def _output_to(path: Path) -> Iterator[None]:
    """Send this process's stdout and stderr (Python and native writes alike) to ``path``."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with open(path, "w") as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            yield
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


def _tail(path: Path, lines: int = LOG_TAIL_LINES) -> str:
    try:
        return "".join(path.read_text(errors="replace").splitlines(keepends=True)[-lines:])
    except OSError:
        return ""
