"""Small I/O helpers shared by every stage: output folders (marked, atomic, never someone
else's) and stable JSON."""

from __future__ import annotations

import contextlib
import glob
import json
import os
import re
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from structuregs.errors import StructureGSError
from structuregs.safety import GENERIC_KIND, check_kind, chmod_like_open, folder_lock


def cache_dir() -> Path:
    """Cache root: ``$STRUCTUREGS_CACHE`` or ``~/.cache/structuregs``."""
    env = os.environ.get("STRUCTUREGS_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "structuregs"


def to_jsonable(obj: Any) -> Any:
    """numpy scalars/arrays and paths -> JSON types (``json.dumps(default=...)``)."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def write_json(path: Path | str, data: Any) -> None:
    """Deterministic JSON (sorted keys, fixed indent) so outputs can be diffed."""
    Path(path).write_text(json.dumps(data, indent=2, sort_keys=True, default=to_jsonable) + "\n")


def write_text_atomic(path: Path | str, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file beside it and a rename: a reader
    (or an interrupted run) never sees half a file."""
    p = Path(path)
    tmp = p.with_name(f".{p.name}.tmp-{os.getpid()}")
    try:
        tmp.write_text(text)
        os.replace(tmp, p)
    finally:
        tmp.unlink(missing_ok=True)


def read_json(path: Path | str, what: str = "JSON file") -> Any:
    p = Path(path)
    if not p.is_file():
        raise StructureGSError(f"{what} not found: {p}")
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise StructureGSError(f"{what} {p} is not valid JSON: {e}") from e


# ---- output folders ---------------------------------------------------------------------------
#
# Every folder a command writes carries OUTPUT_MARKER. A folder is deleted or replaced only when
# it carries the marker (we wrote it) or is empty; anything else (a user's folder, a thesis, the
# input capture) is refused with a message naming it. An output must also never equal, contain
# or sit inside one of the command's inputs, because replacing it would delete that input.

OUTPUT_MARKER = ".structuregs-output.json"
"""File in every output folder written through this module: ``{"written_by": "structuregs",
"kind": ...}``. Its presence is what allows a later run to replace the folder."""

_TEMP_TAGS = (".tmp-", ".old-")
_TEMP_NAME = re.compile(r"\..+\.tmp-\d+-[A-Za-z0-9_]{8}")  # what mkdtemp makes in atomic_output_dir


def _resolved(p: Path | str) -> Path:
    return Path(p).expanduser().resolve()


def is_tool_output(folder: Path | str) -> bool:
    """True when ``folder`` is a folder that structuregs wrote (it holds ``OUTPUT_MARKER``)."""
    return (Path(folder) / OUTPUT_MARKER).is_file()


def mark_output_dir(folder: Path | str, kind: str) -> None:
    """Write ``OUTPUT_MARKER`` into ``folder`` (deterministic content, so folders still diff)."""
    write_json(Path(folder) / OUTPUT_MARKER, {"written_by": "structuregs", "kind": kind})


def check_separate(
    out: Path | str,
    inputs: Iterable[Path | str | None],
    what: str = "output",
    error: type[StructureGSError] = StructureGSError,
) -> None:
    """Raise StructureGSError if ``out`` equals, contains or is inside any of ``inputs``.

    ``inputs``: the files and folders the command reads (``None`` entries are skipped). Replacing
    ``out`` would otherwise delete the input, or the command would write into its own input.
    ``error``: the StructureGSError subclass to raise (a stage's own, e.g. FitError).
    """
    o = _resolved(out)
    for inp in inputs:
        if inp is None:
            continue
        i = _resolved(inp)
        if o == i:
            raise error(f"the {what} {o} is the input {i}; choose another folder")
        if i.is_relative_to(o):
            raise error(
                f"the {what} {o} contains the input {i}; replacing it would delete the input. "
                "Choose a folder outside the input"
            )
        if o.is_relative_to(i):
            raise error(
                f"the {what} {o} is inside the input {i}; choose a folder outside the input"
            )


def check_replaceable(
    out: Path | str,
    overwrite: bool,
    hint: str = "pass --overwrite",
    error: type[StructureGSError] = StructureGSError,
    kind: str | None = None,
) -> bool:
    """Whether ``out`` exists; raise StructureGSError if it exists and may not be replaced.

    It may be replaced when ``overwrite`` is set and it is a folder that is empty or carries
    ``OUTPUT_MARKER`` of the same ``kind`` (a command never replaces another kind of output,
    see ``safety.check_kind``). ``hint`` says how to allow replacing (e.g. "pass --overwrite");
    ``error``: the StructureGSError subclass to raise.
    """
    p = _resolved(out)
    if not p.exists():
        base = next(a for a in p.parents if a.exists())  # checked up front, before hours of work
        if not (base.is_dir() and os.access(base, os.W_OK | os.X_OK)):
            raise error(
                f"cannot write the output folder {p}: {base} is not a writable folder; "
                "choose a writable folder"
            )
        return False
    if not p.is_dir():
        raise error(f"{p} exists and is not a folder; choose another output folder")
    empty = not any(p.iterdir())
    if not (empty or is_tool_output(p)):
        raise error(
            f"{p} exists and was not written by structuregs (it has no {OUTPUT_MARKER}); "
            "it is left as it is. Choose another output folder, or move its contents away first"
        )
    check_kind(p, kind, error)
    if not overwrite:
        raise error(f"output folder {p} exists; {hint} or choose another")
    return True


def remove_output_dir(folder: Path | str) -> None:
    """Delete ``folder`` if it exists; StructureGSError (nothing deleted) unless it carries
    ``OUTPUT_MARKER`` or is empty."""
    p = Path(folder)
    if not p.exists():
        return
    check_replaceable(p, overwrite=True)
    shutil.rmtree(p)


def ensure_output_dir(
    folder: Path | str, kind: str, inputs: Iterable[Path | str | None] = ()
) -> Path:
    """Create ``folder`` (marked) for a command that adds files to it over time (a pipeline run,
    a training work folder), or reuse it when structuregs wrote it. Raises StructureGSError for a
    folder that holds someone else's files, for a file in its place, for a folder that overlaps
    an input, or when it cannot be created (naming it)."""
    p = _resolved(folder)
    check_separate(p, inputs)
    check_replaceable(p, overwrite=True, kind=kind)
    try:
        p.mkdir(parents=True, exist_ok=True)
        if not is_tool_output(p):
            mark_output_dir(p, kind)
    except OSError as e:
        raise StructureGSError(
            f"cannot write the output folder {p}: {e.strerror or e}; choose a writable folder"
        ) from e
    return p


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def clean_stale_temps(out: Path | str) -> list[Path]:
    """Remove ``.<name>.tmp-<pid>-*`` / ``.<name>.old-<pid>`` siblings of ``out`` left by a run
    that was killed (its process is gone). Only marked folders, and unmarked temporary folders
    of exactly the name ``atomic_output_dir`` gives (a run that failed before its marker, e.g. on
    a full disk), are removed. Returns them."""
    out = _resolved(out)
    removed: list[Path] = []
    if not out.parent.is_dir():
        return removed
    for tag in _TEMP_TAGS:
        for p in out.parent.glob(f".{glob.escape(out.name)}{tag}*"):
            pid = p.name[len(out.name) + 1 + len(tag) :].split("-")[0]
            ours = is_tool_output(p) or (tag == ".tmp-" and _TEMP_NAME.fullmatch(p.name))
            if pid.isdigit() and not _pid_alive(int(pid)) and p.is_dir() and ours:
                shutil.rmtree(p, ignore_errors=True)
                removed.append(p)
    return removed


@contextlib.contextmanager
def atomic_output_dir(
    out: Path | str,
    overwrite: bool = True,
    *,
    kind: str = GENERIC_KIND,
    inputs: Iterable[Path | str | None] = (),
) -> Iterator[Path]:
    """Yield a temporary, marked folder beside ``out``; move it to ``out`` only if the block
    succeeds. The one way commands write an output folder.

    - ``out`` is replaced only if it is empty or carries ``OUTPUT_MARKER`` (a folder structuregs
      wrote), and only with ``overwrite``; anything else raises StructureGSError naming it.
    - ``inputs``: files/folders the command reads; an ``out`` that equals, contains or is inside
      one of them raises StructureGSError (see ``check_separate``).
    - ``kind`` is recorded in the marker (e.g. "fit", "asset"); a folder of another kind is
      never replaced.
    - One writer at a time: the folder is locked for the block (``safety.folder_lock``).
    - On any exception the temporary folder is removed and ``out`` is left as it was, so a failed
      run never leaves a half-written output behind; temporary folders of killed runs (their
      process is gone) are removed on the next write to the same ``out``.
    - An unwritable location raises StructureGSError naming the folder.
    """
    out = _resolved(out)
    check_separate(out, inputs)
    check_replaceable(out, overwrite, kind=kind)
    with folder_lock(out):
        clean_stale_temps(out)
        tmp: Path | None = None
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-{os.getpid()}-", dir=out.parent))
            chmod_like_open(tmp)  # the user's umask, not mkdtemp's 0700
            mark_output_dir(tmp, kind)
        except OSError as e:
            if tmp is not None:  # e.g. a full disk while writing the marker
                shutil.rmtree(tmp, ignore_errors=True)
            raise StructureGSError(
                f"cannot write the output folder {out}: {e.strerror or e}; choose a writable folder"
            ) from e
        try:
            yield tmp
            if out.exists():
                check_replaceable(out, overwrite, kind=kind)  # it may have changed meanwhile
                old = out.parent / f".{out.name}.old-{os.getpid()}"
                out.rename(old)
                tmp.rename(out)
                shutil.rmtree(old, ignore_errors=True)
            else:
                tmp.rename(out)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
