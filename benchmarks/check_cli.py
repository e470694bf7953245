"""A timed ``structuregs check`` in a fresh process: what CI pays, imports included."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path


def timed_check(target: Path | str, *args: str) -> tuple[subprocess.CompletedProcess[str], float]:
    """``structuregs check TARGET -q ARGS...`` in a new interpreter -> (the finished process,
    its wall seconds). The exit code is the caller's to read: it never raises on 1 or 2."""
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "structuregs.cli", "check", str(target), "-q", *args],
        capture_output=True,
        text=True,
        check=False,
    )
    return proc, time.perf_counter() - t0
