"""The batch's manifest of results: ``results.json`` and ``results.csv`` in the output folder.

One row per task, sorted by id, so the files depend on neither the engine nor the order in which
tasks finished. Wall times live apart from the rest (``seconds`` in JSON, ``seconds_*`` columns in
CSV): :func:`comparable` drops them, and what is left is the same for the same inputs.
"""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from structuregs.safety import umask_mode

RESULTS_JSON = "results.json"
RESULTS_CSV = "results.csv"
RESULTS_FORMAT = "structuregs-batch-results"
CSV_COLUMNS = (
    "id",
    "kind",
    "input",
    "status",
    "verdict",
    "exit_code",
    "error",
    "joints",
    "joint_types",
    "passed",
    "failed",
    "warnings",
    "skipped",
    "failed_rules",
)
# per-row keys that are not results of the task (times, and the log of a failure)
VOLATILE = ("seconds", "log_tail")


def sorted_rows(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    return sorted(rows, key=lambda r: r["id"])


def comparable(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows without their wall times: equal across engines, worker counts and reruns."""
    return [{k: v for k, v in r.items() if k not in VOLATILE} for r in sorted_rows(rows)]


def totals(rows: Iterable[dict[str, Any]]) -> dict[str, int]:
    rows = list(rows)
    out = {"tasks": len(rows), "error": sum(r["status"] == "error" for r in rows)}
    for v in ("pass", "fail", "not_loaded"):
        out[v] = sum(r.get("verdict") == v for r in rows)
    return out


def atomic_write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", newline="") as f:
            f.write(text)
        os.chmod(tmp, umask_mode(0o666))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def csv_text(rows: Iterable[dict[str, Any]]) -> str:
    rows = sorted_rows(rows)
    metric_cols = sorted({f"metric_{k}" for r in rows for k in r.get("metrics", {})})
    output_cols = sorted({f"output_{k}" for r in rows for k in r.get("outputs", {})})
    time_cols = sorted({f"seconds_{k}" for r in rows for k in r.get("seconds", {})})
    columns = list(CSV_COLUMNS) + metric_cols + output_cols + time_cols
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    w.writeheader()
    for r in rows:
        counts = r.get("counts") or {}
        flat = {
            "id": r["id"],
            "kind": r["kind"],
            "input": r["input"],
            "status": r["status"],
            "verdict": r.get("verdict", ""),
            "exit_code": "" if r.get("exit_code") is None else r["exit_code"],
            "error": r.get("error", ""),
            "joints": ";".join(f"{j['name']}:{j['type']}" for j in r.get("joints", [])),
            "joint_types": ";".join(sorted({j["type"] for j in r.get("joints", [])})),
            "passed": counts.get("pass", ""),
            "failed": counts.get("fail", ""),
            "warnings": counts.get("warn", ""),
            "skipped": counts.get("skip", ""),
            "failed_rules": ";".join(r.get("failed_rules", [])),
        }
        flat.update({f"metric_{k}": v for k, v in r.get("metrics", {}).items()})
        flat.update({f"output_{k}": v for k, v in r.get("outputs", {}).items()})
        flat.update({f"seconds_{k}": v for k, v in r.get("seconds", {}).items()})
        w.writerow(flat)
    return buf.getvalue()


def write_results(
    out: Path | str, rows: Iterable[dict[str, Any]], batch: dict[str, Any]
) -> tuple[Path, Path]:
    """Write (atomically) results.json and results.csv; returns their paths."""
    out = Path(out)
    rows = sorted_rows(rows)
    doc = {
        "format": RESULTS_FORMAT,
        "version": 1,
        "batch": batch,
        "totals": totals(rows),
        "tasks": rows,
    }
    jpath, cpath = out / RESULTS_JSON, out / RESULTS_CSV
    atomic_write_text(jpath, json.dumps(doc, indent=2, sort_keys=True, default=str) + "\n")
    atomic_write_text(cpath, csv_text(rows))
    return jpath, cpath


def read_tagged_json(path: Path | str, fmt: str) -> dict[str, Any] | None:
    """A JSON object whose ``format`` is ``fmt`` (a file a batch wrote), else None: missing,
    unreadable, or someone else's."""
    p = Path(path)
    if not p.is_file():
        return None
    try:
        data = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) and data.get("format") == fmt else None


def read_results(out: Path | str) -> dict[str, Any] | None:
    """The results.json of a batch output folder, or None."""
    return read_tagged_json(Path(out) / RESULTS_JSON, RESULTS_FORMAT)
