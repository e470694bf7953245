"""What the tool promises about the files it touches, in one place: it never writes over its
inputs, never replaces what another command made without being told, and never waits forever
on a file or a setting.

- ``check_report_path``: a report file (``--json``, ``--junit``) is never one of the command's
  inputs nor inside an input folder.
- ``marker_kind`` / ``check_kind``: the output marker records what kind of folder a command
  wrote (a fit, a capture, an asset, a run); a command that writes another kind never replaces
  it, ``--overwrite`` or not.
- ``folder_lock``: one writer per output folder; a second command says who holds it and stops.
- ``regular_file``: reads only regular files (a named pipe or a device would block or never end).
- ``load_yaml``: YAML with a cap on aliases (the XML parsers cap entity expansion the same way).
- ``umask_mode`` / ``chmod_like_open``: files and folders made through ``mkstemp``/``mkdtemp``
  get the permissions ``open``/``mkdir`` would give under the user's umask, not 0600/0700.
- ``check_setting_bounds``: every number of the settings tree finite, not negative, and within
  a sensible maximum where one exists, checked when settings are resolved, naming the key.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import functools
import inspect
import json
import math
import os
import stat
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any, TypeVar, cast

from structuregs.errors import StructureGSError

MARKER_NAME = ".structuregs-output.json"  # the same file as io_utils.OUTPUT_MARKER
F = TypeVar("F", bound=Callable[..., Any])
GENERIC_KIND = "output"
"""The kind of folders marked before kinds were recorded; such a folder matches any kind."""


def _resolved(p: Path | str) -> Path:
    return Path(p).expanduser().resolve()


# ---- report files ------------------------------------------------------------------------------
def check_report_path(
    report: Path | str | None,
    inputs: Iterable[Path | str | None],
    option: str,
    error: type[StructureGSError] = StructureGSError,
) -> None:
    """Raise ``error`` if the report file ``report`` (given with ``option``) is one of
    ``inputs``, lies inside an input folder, or exists and is not a regular file."""
    if report is None or str(report) == "":
        return
    r = _resolved(report)
    for inp in inputs:
        if inp is None:
            continue
        i = _resolved(inp)
        if r == i:
            raise error(
                f"{option} {report}: that is the input {i}; the report would write over it. "
                "Give another file name"
            )
        if i.is_dir() and r.is_relative_to(i):
            raise error(
                f"{option} {report}: that is inside the input folder {i}; the report would "
                "write into the input. Give a file outside it"
            )
    if r.exists() and not r.is_file():
        raise error(f"{option} {report}: exists and is not a regular file; give a file name")


# ---- output kinds --------------------------------------------------------------------------------
def marker_kind(folder: Path | str) -> str | None:
    """The kind recorded in ``folder``'s output marker (None: no marker, or unreadable)."""
    p = Path(folder) / MARKER_NAME
    try:
        data = json.loads(p.read_text()) if p.is_file() else None
    except (OSError, ValueError):
        return GENERIC_KIND
    if not isinstance(data, dict):
        return None if data is None else GENERIC_KIND
    kind = data.get("kind", GENERIC_KIND)
    return kind if isinstance(kind, str) else GENERIC_KIND


def check_kind(
    folder: Path | str, kind: str | None, error: type[StructureGSError] = StructureGSError
) -> None:
    """Raise ``error`` if ``folder`` holds structuregs output of another kind than ``kind``
    (a fit where an asset would go): it is never replaced by this command, even with
    --overwrite. ``kind`` None or the generic kind on either side: nothing to compare."""
    if kind is None or kind == GENERIC_KIND:
        return
    there = marker_kind(folder)
    if there is None or there in (GENERIC_KIND, kind):
        return
    raise error(
        f"{_resolved(folder)} holds a {there} folder written by another structuregs command, "
        f"not a {kind}; it is never replaced by this command, even with --overwrite. "
        "Choose another folder (or delete that one yourself if you mean it)"
    )


# ---- one writer per folder ---------------------------------------------------------------------
_HELD: dict[Path, int] = {}  # lock file -> depth, so one process may nest its own locks


def _lock_path(out: Path) -> Path:
    return out.parent / f".{out.name}.lock"


def _holder(path: Path) -> str:
    try:
        info = json.loads(path.read_text() or "{}")
    except (OSError, ValueError):
        info = {}
    if not isinstance(info, dict) or "pid" not in info:
        return "another structuregs command"
    since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(float(info.get("since", 0))))
    return f"process {info['pid']} ({info.get('command', 'structuregs')}, since {since})"


@contextlib.contextmanager
def folder_lock(
    out: Path | str, error: type[StructureGSError] = StructureGSError
) -> Iterator[None]:
    """Hold the write lock of the output folder ``out`` for the block (a ``.NAME.lock`` file
    beside it, removed afterwards). A second process asking for it gets ``error`` naming the
    process that holds it; the lock ends with its process, however that ends."""
    out = _resolved(out)
    path = _lock_path(out)
    if path in _HELD:
        _HELD[path] += 1
        try:
            yield
        finally:
            _HELD[path] -= 1
        return
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise error(
            f"cannot write the output folder {out}: {e.strerror or e}; choose a writable folder"
        ) from e
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, umask_mode(0o666))
        except OSError as e:
            raise error(
                f"cannot lock the output folder {out}: {e.strerror or e}; choose a writable folder"
            ) from e
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            os.close(fd)
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise
            raise error(
                f"{out} is being written by {_holder(path)}; wait for it to end or choose "
                "another output folder"
            ) from None
        try:  # the file may have been removed by the holder that just let go: lock it anew
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        info = {"pid": os.getpid(), "command": " ".join(_command()), "since": time.time()}
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps(info).encode())
        _HELD[path] = 1
        yield
    finally:
        _HELD.pop(path, None)
        with contextlib.suppress(OSError):
            path.unlink()
        os.close(fd)


def locks_output(param: str = "out") -> Callable[[F], F]:
    """Decorator: the call holds ``folder_lock`` on its argument ``param`` (an output folder it
    adds to over time, such as a pipeline run) from its first line to its return."""

    def wrap(fn: F) -> F:
        sig = inspect.signature(fn)

        @functools.wraps(fn)
        def locked(*args: Any, **kwargs: Any) -> Any:
            out = sig.bind(*args, **kwargs).arguments[param]
            with folder_lock(out):
                return fn(*args, **kwargs)

        return cast("F", locked)

    return wrap


def _command() -> list[str]:
    argv = list(sys.argv[:3]) or ["structuregs"]
    argv[0] = Path(argv[0]).name
    return argv


# ---- reading -----------------------------------------------------------------------------------
def regular_file(
    path: Path | str, what: str = "file", error: type[StructureGSError] = StructureGSError
) -> Path:
    """``path`` if it is a regular file (links followed); ``error`` naming it otherwise. A named
    pipe or a device would block the reader, or never end."""
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise error(f"{what} {p} not found") from None
    except OSError as e:
        raise error(f"{what} {p}: cannot be read ({e.strerror or e})") from None
    if not stat.S_ISREG(st.st_mode):
        kind = (
            "a named pipe (FIFO)"
            if stat.S_ISFIFO(st.st_mode)
            else "a folder"
            if stat.S_ISDIR(st.st_mode)
            else "a device or socket"
        )
        raise error(f"{what} {p} is {kind}, not a regular file; give a file")
    return p


MAX_YAML_ALIASES = 100
"""Aliases (``*name``) a YAML file may use: a few hand-written ones pass, an alias bomb (each
level doubling the one below) is refused before it grows."""


def load_yaml(text: str, where: str, error: type[StructureGSError] = StructureGSError) -> Any:
    """``yaml.safe_load(text)`` with at most ``MAX_YAML_ALIASES`` aliases; ``error`` naming
    ``where`` for more."""
    import yaml

    class _Capped(yaml.SafeLoader):
        aliases = 0

        def compose_node(self, parent, index):  # type: ignore[no-untyped-def]
            if self.check_event(yaml.AliasEvent):
                self.aliases += 1
                if self.aliases > MAX_YAML_ALIASES:
                    raise error(
                        f"{where}: more than {MAX_YAML_ALIASES} YAML aliases (*name); "
                        "refused as a possible alias bomb. Write the values out"
                    )
            return super().compose_node(parent, index)

    loader = _Capped(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


# ---- permissions -------------------------------------------------------------------------------
def umask_mode(mode: int) -> int:
    """``mode`` less this process's umask (what open() and mkdir() would have given; mkstemp and
    mkdtemp make private files)."""
    mask = os.umask(0)
    os.umask(mask)
    return mode & ~mask


def chmod_like_open(path: Path | str) -> None:
    """Give a file or folder made by ``mkstemp``/``mkdtemp`` (0600/0700) the mode ``open`` or
    ``mkdir`` would have given under the user's umask."""
    os.chmod(path, umask_mode(0o777 if Path(path).is_dir() else 0o666))


# ---- settings ----------------------------------------------------------------------------------
MAXIMA: dict[str, float] = {
    "check.duration": 600.0,  # seconds of simulated time per check
    "check.pybullet_timeout": 3600.0,
    "check.fk_samples": 10_000,
    "collision.timeout_s": 24 * 3600.0,
    "train.steps": 1_000_000,
    "train.image_size": 8192,
    "train.gaussians_per_part": 10_000_000,
    "train.densify.max_gaussians": 50_000_000,
    "train.views_per_step": 1024,
    "sfm.max_image_size": 20_000,
    "mesh.max_image_size": 8192,
    "mesh.max_resolution": 2048,
    "init.resolution": 1024,
    "export.density": 100_000.0,  # kg/m^3: well above osmium (22,590)
}
"""Sensible upper bounds: past these a run would take days or all the memory."""

POSITIVE = ("check.duration", "check.pybullet_timeout", "collision.timeout_s", "export.density")
"""Keys that must be above zero (a zero time-out or density means nothing sensible)."""

AT_MOST_ONE = ("train.init_opacity", "mesh.alpha_threshold", "init.sfm_mask_fraction")

SIGNED = ("init.bounds", "joints.overrides")
"""Keys whose numbers may be negative (coordinates)."""


def _numbers(value: Any) -> Iterator[float]:
    if isinstance(value, bool):
        return
    if isinstance(value, (int, float)):
        yield value
    elif isinstance(value, (list, tuple)):
        for v in value:
            yield from _numbers(v)
    elif isinstance(value, Mapping):
        for v in value.values():
            yield from _numbers(v)


def check_setting_bounds(flat: Mapping[str, Any], error: type[StructureGSError]) -> None:
    """Raise ``error`` naming the key of the first number in the flat settings ``flat``
    (``{dotted key: value}``) that is NaN or infinite, negative (outside ``SIGNED``), zero
    where it must be positive, or above its ``MAXIMA``."""
    for key, value in flat.items():
        for x in _numbers(value):
            if not math.isfinite(x):
                raise error(f"{key} = {x}: must be a finite number")
            if x < 0 and key not in SIGNED:
                raise error(f"{key} = {x}: must not be negative")
            if key in POSITIVE and x <= 0:
                raise error(f"{key} = {x}: must be above 0")
            if key in AT_MOST_ONE and x > 1:
                raise error(f"{key} = {x}: must be within [0, 1]")
            if key in MAXIMA and x > MAXIMA[key]:
                raise error(
                    f"{key} = {x:g}: above the sensible maximum {MAXIMA[key]:g}; "
                    "a run this long or large would not end in useful time"
                )
