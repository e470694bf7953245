"""Helpers of the safety tests: the real ``structuregs`` entry point run in-process, exit code
included (project errors are exit 2 there, not in typer's test runner), and a user's file that
must survive."""

from __future__ import annotations

import contextlib
import io
import sys
from pathlib import Path


def run_main(*args) -> tuple[int, str, str]:
    """``structuregs ARGS...`` through ``structuregs.cli.main``; returns (exit code, stdout, stderr)."""
    from structuregs.cli import main

    out, err, argv = io.StringIO(), io.StringIO(), sys.argv
    sys.argv = ["structuregs", *map(str, args)]
    code = 0
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            main()
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 1
    finally:
        sys.argv = argv
    return code, out.getvalue(), err.getvalue()


def thesis(folder: Path) -> Path:
    """A user's file that must survive every refused command."""
    folder.mkdir(parents=True, exist_ok=True)
    f = folder / "thesis.tex"
    f.write_text("\\chapter{Results} six months of work\n")
    return f
