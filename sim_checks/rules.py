"""Running rules: each rule timed, a rule that raises turned into a failed result, and the
caller told which rule starts (the CLI's progress line).

Every rule module imports ``timed_rules`` from here; this module imports no other part of
``sim_checks`` but the report types, so no rule module needs the runner.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable

from sim_checks.config import CheckConfig
from sim_checks.report import FAIL, PASS, CheckResult

_progress: list[Callable[[str, str], None] | None] = [None]
_current_model: list[str] = [""]


def report_progress(rule: str) -> None:
    """Tell the caller of run_checks which rule starts now (the CLI shows it on a terminal)."""
    cb = _progress[0]
    if cb is not None:
        cb(_current_model[0], rule)


def timed_rules(
    rules: list[tuple[str, Callable[[], list[CheckResult]]]], cfg: CheckConfig
) -> list[CheckResult]:
    """Run rules in order; a rule that raises becomes a failed result (never a crash)."""
    out: list[CheckResult] = []
    for name, fn in rules:
        if cfg.skipped(name):
            continue
        report_progress(name)
        t0 = time.perf_counter()
        try:
            res = fn()
        except Exception as e:  # a checker bug or an asset so broken the rule cannot run  # noqa: BLE001
            res = [
                CheckResult(
                    name,
                    FAIL,
                    f"the check could not run: {type(e).__name__}: {e}",
                    details={"traceback": traceback.format_exc(limit=4)},
                )
            ]
        if res:
            res[0].seconds = time.perf_counter() - t0
        out += res
    return out


def rule_results(name: str, bad: list[CheckResult], ok_msg: str) -> list[CheckResult]:
    """A rule's results: its findings, or one ``pass`` saying what was found right."""
    return bad if bad else [CheckResult(name, PASS, ok_msg)]
