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
import re
import stat
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any, TypeVar, cast

from structuregs.errors import StructureGSError

MARKER_NAME = ".structuregs-output.json"  # the same file as io_utils.OUTPUT_MARKER
F = TypeVar("F", bound=Callable[..., Any])
T = TypeVar("T")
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
    if r.is_dir():
        raise error(f"{option} {report}: is a folder; give a file name")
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
    adds to over time, such as a pipeline run or a fit and its checkpoints) from its first line
    to its return; a ``None`` argument (nothing written) takes no lock."""

    def wrap(fn: F) -> F:
        sig = inspect.signature(fn)

        @functools.wraps(fn)
        def locked(*args: Any, **kwargs: Any) -> Any:
            out = sig.bind(*args, **kwargs).arguments.get(param)
            if out is None:  # nothing written (e.g. a fit kept in memory)
                return fn(*args, **kwargs)
            with folder_lock(out):
                return fn(*args, **kwargs)

        return cast("F", locked)

    return wrap


def _command() -> list[str]:
    argv = list(sys.argv[:3]) or ["structuregs"]
    name = Path(argv[0]).name
    argv[0] = "structuregs" if name in ("cli.py", "__main__.py", "") else name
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


MAX_YAML_NODES = 100_000
"""Values a YAML file may expand to, aliases (``*name``) counted at every use: a hand-written
manifest has hundreds; an alias bomb (each level repeating the one below) has billions and is
refused before it is built."""


def load_yaml(text: str, where: str, error: type[StructureGSError] = StructureGSError) -> Any:
    """``yaml.safe_load(text)``, refused with ``error`` naming ``where`` when it would expand to
    more than ``MAX_YAML_NODES`` values (the XML parsers cap entity expansion the same way)."""
    import yaml

    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        size: dict[int, int] = {}  # node id -> expanded size; shared nodes counted per use

        def expanded(n: Any) -> int:
            if id(n) in size:
                return size[id(n)]
            size[id(n)] = 1  # a recursive alias counts once (safe_load builds it as a cycle)
            kids: list[Any] = []
            if isinstance(n, yaml.SequenceNode):
                kids = list(n.value)
            elif isinstance(n, yaml.MappingNode):
                kids = [x for kv in n.value for x in kv]
            total = 1 + sum(expanded(k) for k in kids)
            size[id(n)] = min(total, MAX_YAML_NODES + 1)
            return size[id(n)]

        if expanded(node) > MAX_YAML_NODES:
            raise error(
                f"{where}: expands to more than {MAX_YAML_NODES:,} values through YAML aliases "
                "(*name); refused as a possible alias bomb. Write the values out"
            )
        return loader.construct_document(node)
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


CONFLICTS: tuple[tuple[str, str, str], ...] = (
    (
        "sfm.marker",
        "sfm.object_height",
        "the marker gives the scale; pass --marker or --object-height, not both",
    ),
)
"""Pairs of keys that may not both be set, and why."""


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
    where it must be positive, or above its ``MAXIMA``; or two ``CONFLICTS`` keys both set."""
    for a, b, why in CONFLICTS:
        if flat.get(a) is not None and flat.get(b) is not None:
            raise error(f"{a} = {flat[a]!r} and {b} = {flat[b]!r} are both set: {why}")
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


# ---- what a task read --------------------------------------------------------------------------
_MODEL_REF = re.compile(rb"""\b(?:filename|file)\s*=\s*["']([^"']+)["']""")
_HASH_SKIP = (MARKER_NAME,)


def model_references(model: Path) -> list[Path]:
    """The files a URDF/MJCF file names (``filename=``/``file=`` attributes: meshes, textures,
    includes), relative to its folder, that exist as regular files; URIs other than ``file://``
    and ``package://`` are left out."""
    try:
        text = regular_file(model).read_bytes()
    except (StructureGSError, OSError):
        return []
    out = []
    for m in _MODEL_REF.finditer(text):
        ref = m.group(1).decode("utf-8", "replace")
        if ref.startswith("file://"):
            ref = ref[len("file://") :]
        elif ref.startswith("package://"):
            ref = ref[len("package://") :].partition("/")[2]
        elif "://" in ref:
            continue
        for p in {(model.parent / ref), (model.parent / "meshes" / ref)}:
            if p.is_file():
                out.append(p)
    return out


def content_digest(paths: Iterable[Path | str | None]) -> str:
    """SHA-256 of the named files and of every file under the named folders (their paths
    relative to the folder, and their bytes), so that a rerun knows when an input changed and
    not only whether its path did. Missing paths count as such; special files are not read."""
    import hashlib

    h = hashlib.sha256()
    for item in paths:
        if item is None:
            continue
        p = Path(item)
        h.update(b"\0path\0" + str(p).encode())
        if p.is_dir():
            files = sorted(f for f in p.rglob("*") if f.is_file() and f.name not in _HASH_SKIP)
            entries = [(str(f.relative_to(p)), f) for f in files]
        elif p.is_file():
            entries = [("", p)]
        else:
            h.update(b"\0missing")
            continue
        for rel, f in entries:
            h.update(b"\0file\0" + rel.encode())
            with open(f, "rb") as fh:
                while chunk := fh.read(1 << 20):
                    h.update(chunk)
    return h.hexdigest()


# ---- child processes ---------------------------------------------------------------------------
def exit_with_parent(poll_s: float = 1.0) -> None:
    """Make this (worker) process end when the process that started it ends, however that ends
    (kill -9 included): the kernel's parent-death signal on Linux, and a watch on the parent's
    pid everywhere. Call it first thing in a worker."""
    import signal
    import threading

    parent = os.getppid()
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the parent ended before the signal was set
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="structuregs-parent-watch", daemon=True).start()


def check_reachable(
    address: str,
    what: str,
    timeout_s: float = 10.0,
    error: type[StructureGSError] = StructureGSError,
) -> None:
    """Raise ``error`` naming ``what`` unless something accepts a TCP connection at ``address``
    ("HOST:PORT" or "SCHEME://HOST:PORT") within ``timeout_s``; other forms (e.g. "auto") pass."""
    import socket

    rest = address.split("://", 1)[-1]
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit() or not host:
        return
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as e:
        why = "no answer" if isinstance(e, TimeoutError) else (e.strerror or str(e))
        raise error(
            f"{what} {address}: cannot connect ({why}; waited up to {timeout_s:g} s); start the "
            "cluster there or give the right address"
        ) from None


# ---- one-line errors for the file system's refusals ---------------------------------------------
_OS_HINTS = {
    errno.ENOSPC: "free some disk space (or choose another folder) and run again",
    errno.EDQUOT: "free some of your disk quota (or choose another folder) and run again",
    errno.EACCES: "you have no permission for it; choose a folder you can write, or ask its owner",
    errno.EPERM: "the operation is not permitted there; choose another folder",
    errno.EROFS: "the file system is read-only; choose another folder",
    errno.EMFILE: "too many open files; raise the limit (ulimit -n) and run again",
}


def os_error_line(e: OSError) -> str | None:
    """A one-line message for a file-system refusal (disk full, permission, read-only), naming
    the path; None for other errors (those stay tracebacks: they are bugs to report)."""
    hint = _OS_HINTS.get(e.errno or -1)
    if hint is None:
        return None
    where = " -> ".join(str(f) for f in (e.filename, e.filename2) if f) or "a file"
    return f"{where}: {e.strerror or e}; {hint}"


# ---- progress on long loops ---------------------------------------------------------------------
class ThrottledLines:
    """Prints the lines it is given on stderr only once ``after_s`` seconds have passed since
    it was made, and then at most one every ``every_s`` seconds: quiet on small inputs, never
    silent for minutes on large ones (a 1,000-link model). ``shown``: whether it printed."""

    def __init__(self, after_s: float = 5.0, every_s: float = 10.0):
        self.t0 = self.last = time.monotonic()
        self.after_s, self.every_s, self.shown = after_s, every_s, False

    def __call__(self, line: str, force: bool = False) -> None:
        now = time.monotonic()
        due = now - self.t0 >= self.after_s and (not self.shown or now - self.last >= self.every_s)
        if due or (force and self.shown):
            print(line, file=sys.stderr, flush=True)
            self.shown, self.last = True, now


def slow_progress(
    items: Iterable[T],
    what: str,
    total: int | None = None,
    after_s: float = 5.0,
    every_s: float = 10.0,
) -> Iterator[T]:
    """``items`` as they are, with a line on stderr (``what: i/total``) through
    ``ThrottledLines``, and a last ``done`` line when any was printed."""
    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    say = ThrottledLines(after_s, every_s)
    i = 0
    for i, item in enumerate(items, 1):
        say(f"  {what}: {i}/{total if total is not None else '?'}")
        yield item
    say(f"  {what}: {i}/{total or i} done", force=True)


# ---- models ------------------------------------------------------------------------------------
def check_model_numbers(
    joints: Iterable[Any],
    links: Iterable[Any],
    where: str,
    error: type[StructureGSError] = StructureGSError,
) -> None:
    """Raise ``error`` naming ``where`` and the joint or link whose numbers cannot describe a
    model: a zero or non-finite joint axis, a non-finite joint origin or limit, a mesh with
    non-finite vertices. ``joints``: ``name``, ``axis``, ``origin`` (4x4), ``limits`` (with
    ``lower``/``upper``) or None; ``links``: ``name`` and mesh lists ``visuals``/``collisions``."""
    import numpy as np

    for j in joints:
        if getattr(j, "type", "") != "fixed":
            axis = np.asarray(j.axis, float)
            if not (np.all(np.isfinite(axis)) and np.linalg.norm(axis) > 1e-12):
                raise error(
                    f"{where}: joint {j.name!r} has axis {axis.tolist()}; an axis must be a "
                    "finite, non-zero vector. Fix the joint's <axis>"
                )
        if not np.all(np.isfinite(np.asarray(j.origin, float))):
            raise error(f"{where}: joint {j.name!r} has a non-finite origin (NaN or inf)")
        lim = getattr(j, "limits", None)
        if lim is not None and any(math.isnan(float(v)) for v in (lim.lower, lim.upper)):
            raise error(f"{where}: joint {j.name!r} has a NaN limit")
    for lk in links:
        for role in ("visuals", "collisions"):
            for m in getattr(lk, role, []):
                if not np.all(np.isfinite(np.asarray(m.vertices, float))):
                    raise error(
                        f"{where}: link {lk.name!r} has geometry with non-finite numbers "
                        "(NaN or inf); fix its size, position or mesh"
                    )


CAPTURE_CAMERA_FILES = ("start/cameras.json", "end/cameras.json")
"""What tells two captures apart cheaply: their cameras (a copy of a capture has the same)."""


def check_same_input(
    given: Path | str,
    recorded: Path | str | None,
    files: Iterable[str],
    what: str,
    error: type[StructureGSError] = StructureGSError,
) -> None:
    """Raise ``error`` when the folder ``given`` is not the folder ``recorded`` (what an
    earlier stage was made from) nor a copy of it: the ``files`` inside the two differ. Passes
    when nothing is recorded or the recorded folder is gone (nothing to compare with)."""
    if recorded is None or not Path(recorded).is_dir():
        return
    g, r = _resolved(given), _resolved(recorded)
    if g == r:
        return
    names = list(files)
    if content_digest_of(g, names) != content_digest_of(r, names):
        raise error(
            f"{what} {given} is not the one this was made from ({recorded}): its "
            f"{', '.join(names)} differ. Pass {recorded}, or leave the option out"
        )


def content_digest_of(folder: Path, names: Iterable[str]) -> str:
    """``content_digest`` of the files ``names`` inside ``folder``, independent of where the
    folder lies (a copy elsewhere gives the same digest)."""
    import hashlib

    h = hashlib.sha256()
    for n in names:
        p = folder / n
        h.update(b"\0" + n.encode() + (p.read_bytes() if p.is_file() else b"\0missing"))
    return h.hexdigest()
