"""Check results and their renderings: a terminal table, JSON and JUnit XML.

A :class:`CheckResult` is one named rule applied to one subject (a joint, a link, a file or the
whole model). A rule that finds nothing wrong reports a single ``pass`` result for the model; a
rule that finds problems reports one ``fail`` (or ``warn``) result per offending subject, so a
person reading CI output sees which joint/link/file breaks which rule.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape, quoteattr

PASS, FAIL, WARN, SKIP = "pass", "fail", "warn", "skip"
STATUSES = (PASS, FAIL, WARN, SKIP)


@dataclass
class CheckResult:
    """One rule on one subject.

    name: dotted rule name, ``<group>.<rule>`` (e.g. ``static.joint_limits``).
    status: ``pass`` | ``fail`` | ``warn`` | ``skip``.
    message: one line a person can act on (names the subject and the rule).
    subject: the joint / link / file the result is about ("" = the whole model).
    details: machine-readable numbers behind the message (JSON-serialisable).
    model: the model file the result belongs to (set by the runner).
    seconds: wall time spent on this rule (set for the first result of a rule).
    """

    name: str
    status: str
    message: str
    subject: str = ""
    details: dict[str, Any] = field(default_factory=dict)
    model: str = ""
    seconds: float = 0.0

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {self.status!r}")
        # one result, one line: simulators' multi-line errors would break the table's rows
        lines = [ln.strip() for ln in str(self.message).splitlines() if ln.strip()]
        self.message = " | ".join(lines)

    @property
    def group(self) -> str:
        return self.name.split(".", 1)[0]


@dataclass
class CheckReport:
    """All results of one ``run_checks`` call.

    ``load_error`` is set when the asset could not be read at all (missing path, XML that does
    not parse, an unreadable --expect spec); the exit code is then 2.
    """

    asset: str
    models: list[str] = field(default_factory=list)
    results: list[CheckResult] = field(default_factory=list)
    load_error: str | None = None
    seconds: float = 0.0
    config: dict[str, Any] = field(default_factory=dict)

    @property
    def exit_code(self) -> int:
        if self.load_error:
            return 2
        return 1 if any(r.status == FAIL for r in self.results) else 0

    @property
    def ok(self) -> bool:
        return self.exit_code == 0

    def failures(self) -> list[CheckResult]:
        return [r for r in self.results if r.status == FAIL]

    def by_name(self, name: str, model: str | None = None) -> list[CheckResult]:
        """Results of one rule (``name`` exact, or a group prefix ending with '.')."""
        out = [
            r
            for r in self.results
            if r.name == name or (name.endswith(".") and r.name.startswith(name))
        ]
        return [
            r
            for r in out
            if model is None or Path(r.model).name == Path(model).name or r.model == model
        ]

    def counts(self) -> dict[str, int]:
        c = {s: 0 for s in STATUSES}
        for r in self.results:
            c[r.status] += 1
        return c

    def to_dict(self) -> dict[str, Any]:
        return {
            "asset": self.asset,
            "models": self.models,
            "exit_code": self.exit_code,
            "load_error": self.load_error,
            "counts": self.counts(),
            "seconds": round(self.seconds, 3),
            "config": self.config,
            "results": [_result_dict(r) for r in self.results],
        }


def _result_dict(r: CheckResult) -> dict[str, Any]:
    d = asdict(r)
    d["seconds"] = round(d["seconds"], 4)
    return d


def _jsonable(obj: Any) -> Any:
    """Like ``structuregs.io_utils.to_jsonable``, but anything else becomes its string."""
    from structuregs.io_utils import to_jsonable

    if isinstance(obj, float):
        return obj
    try:
        return to_jsonable(obj)
    except TypeError:
        return str(obj)


def to_json(report: CheckReport) -> str:
    """Deterministic JSON (sorted keys); non-finite floats are written as strings."""
    return (
        json.dumps(
            _finite(report.to_dict()), indent=2, sort_keys=True, default=_jsonable, allow_nan=False
        )
        + "\n"
    )


def _finite(obj: Any) -> Any:
    import math

    import numpy as np

    if isinstance(obj, np.ndarray):
        obj = obj.tolist()
    if isinstance(obj, float) and not math.isfinite(obj):
        return repr(obj)
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def write_text_atomic(path: Path | str, text: str) -> None:
    """Write through a temporary file in the same folder and rename it into place, so a reader
    never sees half a report. OSError (unwritable folder, a directory in the way) propagates."""
    import os
    import tempfile

    from structuregs.safety import chmod_like_open

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a folder")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        chmod_like_open(tmp)  # the user's umask, not mkstemp's 0600
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json_report(report: CheckReport, path: Path | str) -> None:
    write_text_atomic(path, to_json(report))


def to_junit(report: CheckReport) -> str:
    """JUnit XML: one <testsuite> per model file, one <testcase> per result.

    Shape: testsuites > testsuite(name, tests, failures, errors, skipped, time) >
    testcase(classname, name, time) > failure(message, type) | skipped(message) | system-out.
    A load error becomes one testcase with an <error>.
    """
    suites: dict[str, list[CheckResult]] = {}
    for r in report.results:
        suites.setdefault(r.model or report.asset, []).append(r)
    lines = ['<?xml version="1.0" encoding="UTF-8"?>']
    total = len(report.results) + (1 if report.load_error else 0)
    n_fail = sum(r.status == FAIL for r in report.results)
    n_skip = sum(r.status == SKIP for r in report.results)
    n_err = 1 if report.load_error else 0
    lines.append(
        f'<testsuites name="sim_checks" tests="{total}" failures="{n_fail}" errors="{n_err}" '
        f'skipped="{n_skip}" time="{report.seconds:.3f}">'
    )
    if report.load_error:
        lines.append(
            f'  <testsuite name={quoteattr("sim_checks:" + report.asset)} tests="1" failures="0" '
            f'errors="1" skipped="0" time="0.000">'
        )
        lines.append('    <testcase classname="sim_checks.load" name="load" time="0.000">')
        lines.append(f'      <error message={quoteattr(report.load_error)} type="AssetError"/>')
        lines.append("    </testcase>")
        lines.append("  </testsuite>")
    for model, results in suites.items():
        t = sum(r.seconds for r in results)
        lines.append(
            f'  <testsuite name={quoteattr("sim_checks:" + Path(model).name)} tests="{len(results)}" '
            f'failures="{sum(r.status == FAIL for r in results)}" errors="0" '
            f'skipped="{sum(r.status == SKIP for r in results)}" time="{t:.3f}">'
        )
        seen: dict[str, int] = {}
        for r in results:
            case = r.name.split(".", 1)[-1] + (f"[{r.subject}]" if r.subject else "")
            seen[case] = seen.get(case, 0) + 1
            if seen[case] > 1:  # CI tools key test cases by name: keep them unique
                case = f"{case}#{seen[case]}"
            lines.append(
                f"    <testcase classname={quoteattr('sim_checks.' + r.group)} name={quoteattr(case)} "
                f'time="{r.seconds:.3f}">'
            )
            if r.status == FAIL:
                body = escape(json.dumps(_finite(r.details), sort_keys=True, default=_jsonable))
                lines.append(
                    f"      <failure message={quoteattr(r.message)} type={quoteattr(r.name)}>{body}</failure>"
                )
            elif r.status == SKIP:
                lines.append(f"      <skipped message={quoteattr(r.message)}/>")
            elif r.status == WARN:
                lines.append(f"      <system-out>{escape('WARNING: ' + r.message)}</system-out>")
            lines.append("    </testcase>")
        lines.append("  </testsuite>")
    lines.append("</testsuites>")
    return "\n".join(lines) + "\n"


def write_junit(report: CheckReport, path: Path | str) -> None:
    write_text_atomic(path, to_junit(report))


_MARK = {PASS: "PASS", FAIL: "FAIL", WARN: "WARN", SKIP: "skip"}


def render_table(report: CheckReport, width: int | None = None, show_pass: bool = True) -> str:
    """A plain-text table, one row per result, grouped by model file, with a summary line.

    width: truncate messages so rows fit (None = never truncate, best for CI logs).
    show_pass: False prints only failures and warnings (what ``--quiet`` does).
    """
    out: list[str] = []
    if report.load_error:
        out.append(
            "LOAD ERROR  "
            + " | ".join(ln.strip() for ln in report.load_error.splitlines() if ln.strip())
        )
    models: dict[str, list[CheckResult]] = {}
    for r in report.results:
        if show_pass or r.status in (FAIL, WARN):
            models.setdefault(r.model, []).append(r)
    for model, results in models.items():
        out.append(f"== {model}")
        name_w = max([len(r.name) for r in results] + [10])
        subj_w = min(max([len(r.subject) for r in results] + [7]), 24)
        out.append(f"  {'status':<6} {'check':<{name_w}} {'subject':<{subj_w}} message")
        for r in results:
            msg = r.message
            if width is not None:
                room = max(20, width - 10 - name_w - subj_w)
                if len(msg) > room:
                    msg = msg[: room - 3] + "..."
            subj = r.subject if len(r.subject) <= subj_w else r.subject[: subj_w - 1] + "~"
            out.append(f"  {_MARK[r.status]:<6} {r.name:<{name_w}} {subj:<{subj_w}} {msg}")
    c = report.counts()
    verdict = {0: "OK", 1: "FAILED", 2: "NOT LOADED"}[report.exit_code]
    out.append(
        f"{verdict}: {c[PASS]} passed, {c[FAIL]} failed, {c[WARN]} warnings, {c[SKIP]} skipped "
        f"in {report.seconds:.1f} s (exit {report.exit_code})"
    )
    return "\n".join(out)


def summarize(results: Iterable[CheckResult]) -> str:
    return ", ".join(f"{r.name}[{r.subject}]: {r.message}" for r in results)
