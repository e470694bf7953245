"""What a batch works on: capture folders or URDF/MJCF assets, found under a folder or listed in a
manifest file, each with its per-object options.

A manifest file (YAML or JSON; paths relative to the file)::

    defaults: {preset: quick, steps: 400}        # options for every entry (optional)
    captures:                                    # batch run
      - path: captures/cabinet_12
        num_parts: 3                             # any `structuregs run` option; --num-parts works too
      - {path: captures/laptop_4, name: laptop}
    assets:                                      # batch check
      - path: robots/arm.urdf
        expect: specs/arm.yaml                   # expected-limits spec of this asset
        skip: [pybullet]

An entry may be a bare path. ``name`` sets the task's id (its output folder's name); by default
the id is the entry's path relative to the manifest (or to the searched folder), with ``/``
written as ``__``.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from structuregs.asset_folder import EXPORTED_MODEL_NAMES as ASSET_FOLDER_MODELS
from structuregs.asset_folder import is_mjcf
from structuregs.errors import StructureGSError
from structuregs.safety import content_digest, load_yaml, model_references, regular_file

KINDS = ("check", "run")
MANIFEST_SUFFIXES = (".yaml", ".yml", ".json")
SPEC_SUFFIXES = (".expect.json", ".expect.yaml", ".expect.yml")
_INCLUDE = re.compile(rb"<include\s[^>]*file\s*=\s*[\"']([^\"']+)[\"']")
# check options a manifest entry may set, besides the CheckConfig fields
_CHECK_EXTRA = ("tolerances",)


class BatchInputError(StructureGSError):
    """A batch's input folder or manifest file cannot be used as given."""


@dataclass(frozen=True)
class Task:
    """One unit of a batch: check one asset or run the pipeline on one capture.

    id: unique within the batch; the name of the task's output folder.
    kind: "check" or "run".
    input: absolute path of the asset (file or folder) or capture folder.
    options: per-object options (CheckConfig or PipelineConfig fields, plus ``name`` for run).
    out: absolute path of the task's output folder.
    """

    id: str
    kind: str
    input: str
    options: dict[str, Any] = field(default_factory=dict)
    out: str = ""

    def key(self) -> dict[str, Any]:
        """What makes an output complete for this task: a folder made from the same input,
        the same content of the files it reads, and the same options."""
        return {
            "kind": self.kind,
            "input": self.input,
            "options": self.options,
            "content": content_digest(self.reads()),
        }

    def reads(self) -> list[Path]:
        """The files and folders the task reads: the capture or asset folder; for a model
        file, it, the files it names and the expected-limits spec beside it (or given)."""
        p = Path(self.input)
        files = [p] if p.is_dir() else [p, *model_references(p), _spec_beside(p)]
        expect = self.options.get("expect")
        if isinstance(expect, str) and Path(expect).exists():
            files.append(Path(expect))
        return [f for f in files if f is not None]


def normalize_options(raw: dict[str, Any], kind: str, where: str, base: Path) -> dict[str, Any]:
    """Option names as the CLI spells them (``--num-parts``) or as fields (``num_parts``) ->
    validated fields; paths (``expect``) resolved against ``base``."""
    valid = option_names(kind)
    out: dict[str, Any] = {}
    for k, v in raw.items():
        name = str(k).lstrip("-").replace("-", "_")
        if name not in valid:
            raise BatchInputError(
                f"{where}: unknown option {k!r} for batch {kind}; valid: {', '.join(sorted(valid))}"
            )
        if name == "expect" and v is not None:
            v = str((base / str(v)).resolve())
        if name in ("skip", "skip_checks") and isinstance(v, str):
            v = [s.strip() for s in v.split(",") if s.strip()]
        if isinstance(v, (list, tuple)):
            v = list(v)
        out[name] = v
    return dict(sorted(out.items()))


def option_names(kind: str) -> set[str]:
    if kind == "check":
        from sim_checks.config import CheckConfig

        return {f.name for f in fields(CheckConfig)} | set(_CHECK_EXTRA)
    from structuregs.settings.keys import all_keys
    from structuregs.settings.tree import SHORTCUTS

    # run-wide settings, any key of the tree (train.steps) and the flags' short names (steps)
    return (set(all_keys()) - {"progress"}) | set(SHORTCUTS)


def task_id(rel: Path | str) -> str:
    """A folder name from a relative path: ``a/b/model.urdf`` -> ``a__b__model.urdf``."""
    text = "__".join(Path(rel).parts) or "root"
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).lstrip(".") or "root"


# ----------------------------------------------------------------------------- discovery


def _hidden(name: str) -> bool:
    return name.startswith(".") or name == "__pycache__"


def _included_files(mjcf: Path) -> set[Path]:
    """Files an MJCF pulls in with <include file=...> (fragments, not models of their own).
    MuJoCo resolves them against the including model's folder."""
    try:
        text = mjcf.read_bytes()
    except OSError:
        return set()
    return {(mjcf.parent / m.decode(errors="replace")).resolve() for m in _INCLUDE.findall(text)}


def find_assets(root: Path, skip: Path | None = None) -> list[tuple[str, Path]]:
    """(relative name, path) of every asset under ``root``, in path order.

    A folder holding model.urdf or model.xml is one asset (``structuregs check FOLDER`` checks
    both models and their consistency; its scene.xml and meshes are not assets of their own).
    Elsewhere every .urdf file and every .xml file whose root element is <mujoco> is an asset,
    except MJCF fragments that another MJCF of the tree includes.
    """
    found: list[tuple[str, Path]] = []
    mjcf: list[Path] = []
    skip = skip.resolve() if skip is not None else None
    for dirpath, dirnames, filenames in os.walk(root):
        here = Path(dirpath)
        dirnames[:] = sorted(
            d for d in dirnames if not _hidden(d) and (skip is None or (here / d).resolve() != skip)
        )
        if any((here / m).is_file() for m in ASSET_FOLDER_MODELS):
            found.append((str(here.relative_to(root)) if here != root else ".", here))
            dirnames[:] = []
            continue
        for name in sorted(filenames):
            p = here / name
            if _hidden(name):
                continue
            if name.lower().endswith(".urdf"):
                found.append((str(p.relative_to(root)), p))
            elif name.lower().endswith(".xml") and is_mjcf(p):
                mjcf.append(p)
    included: set[Path] = set()
    for p in mjcf:
        included |= _included_files(p)
    found += [(str(p.relative_to(root)), p) for p in mjcf if p.resolve() not in included]
    return sorted(found, key=lambda item: item[0])


def _is_capture(path: Path) -> bool:
    """A folder `structuregs run` takes: a capture of any layout, or photos of both states."""
    from structuregs.capture.io import detect_format
    from structuregs.sfm import is_photo_folder

    if is_photo_folder(path):
        return True
    try:
        detect_format(path)
    except StructureGSError:
        return False
    return True


def find_captures(root: Path, skip: Path | None = None) -> list[tuple[str, Path]]:
    """(relative name, path) of every capture folder under ``root`` (any layout ``structuregs
    run`` reads, or a folder of photos with start/ and end/), not looking inside a capture."""
    found: list[tuple[str, Path]] = []
    skip = skip.resolve() if skip is not None else None
    for dirpath, dirnames, _ in os.walk(root):
        here = Path(dirpath)
        if _is_capture(here):
            found.append((str(here.relative_to(root)) if here != root else ".", here))
            dirnames[:] = []
            continue
        dirnames[:] = sorted(
            d for d in dirnames if not _hidden(d) and (skip is None or (here / d).resolve() != skip)
        )
    return sorted(found, key=lambda item: item[0])


def _spec_beside(path: Path) -> Path | None:
    """``arm.expect.json`` (or .yaml/.yml) beside ``arm.urdf``: that asset's expected limits."""
    if not path.is_file():
        return None
    stem = path.name.rsplit(".", 1)[0]
    for suffix in SPEC_SUFFIXES:
        spec = path.with_name(stem + suffix)
        if spec.is_file():
            return spec
    return None


# ----------------------------------------------------------------------------- tasks


def read_manifest(path: Path) -> dict[str, Any]:
    text = regular_file(path, "manifest", BatchInputError).read_text()
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            data = load_yaml(text, f"manifest {path}", BatchInputError)
    except BatchInputError:
        raise
    except Exception as e:  # noqa: BLE001  (json and yaml raise different errors)
        raise BatchInputError(f"manifest {path} does not parse: {e}") from None
    if not isinstance(data, dict):
        raise BatchInputError(f"manifest {path}: expected a mapping with 'captures' or 'assets'")
    return data


def collect_tasks(
    source: Path | str, kind: str, out: Path | str, defaults: dict[str, Any] | None = None
) -> list[Task]:
    """The tasks of ``batch check`` (kind "check") or ``batch run`` (kind "run") on a folder or a
    manifest file, sorted by id; ``defaults`` (CLI options) apply where an entry sets nothing."""
    if kind not in KINDS:
        raise BatchInputError(f"unknown batch kind {kind!r}; choose one of {list(KINDS)}")
    source, out = Path(source), Path(out).resolve()
    if not source.exists():
        raise BatchInputError(
            f"{source} not found: pass a folder or a manifest file ({', '.join(MANIFEST_SUFFIXES)})"
        )
    cli = normalize_options(defaults or {}, kind, "command line", Path.cwd())
    entries: list[tuple[str, Path, dict[str, Any]]] = []
    if source.is_dir():
        finder = find_assets if kind == "check" else find_captures
        for rel, path in finder(source, skip=out):
            opts = dict(cli)
            spec = _spec_beside(path) if kind == "check" else None
            if spec is not None and "expect" not in opts:
                opts["expect"] = str(spec.resolve())
            entries.append((task_id(rel), path, opts))
        if not entries:
            what = "URDF/MJCF asset" if kind == "check" else "capture folder"
            raise BatchInputError(f"{source}: no {what} found under it")
    elif source.suffix.lower() in MANIFEST_SUFFIXES:
        entries = _manifest_entries(source, kind, cli)
    else:
        raise BatchInputError(
            f"{source}: a batch takes a folder or a manifest file "
            f"({', '.join(MANIFEST_SUFFIXES)}), not a {source.suffix or 'bare'} file"
        )
    tasks: list[Task] = []
    seen: dict[str, Path] = {}
    for tid, path, opts in entries:
        if tid in seen:
            raise BatchInputError(
                f"{source}: two entries have the id {tid!r} ({seen[tid]} and "
                f"{path}); give one of them a 'name'"
            )
        seen[tid] = path
        tasks.append(
            Task(id=tid, kind=kind, input=str(path.resolve()), options=opts, out=str(out / tid))
        )
    return sorted(tasks, key=lambda t: t.id)


def _manifest_entries(path: Path, kind: str, cli: dict[str, Any]):
    data = read_manifest(path)
    key = "assets" if kind == "check" else "captures"
    other = "captures" if kind == "check" else "assets"
    items = data.get(key)
    if not isinstance(items, list) or not items:
        hint = (
            f" (it lists {other}: use batch {'run' if kind == 'check' else 'check'})"
            if data.get(other)
            else ""
        )
        raise BatchInputError(f"manifest {path}: needs a non-empty '{key}' list{hint}")
    base = path.parent
    shared = {
        **cli,
        **normalize_options(data.get("defaults") or {}, kind, f"manifest {path} defaults", base),
    }
    out = []
    for i, item in enumerate(items):
        where = f"manifest {path} {key}[{i}]"
        if isinstance(item, str):
            item = {"path": item}
        if not isinstance(item, dict) or "path" not in item:
            raise BatchInputError(f"{where}: an entry is a path or a mapping with 'path'")
        item = dict(item)
        target = (base / str(item.pop("path"))).resolve()
        if not target.exists():
            raise BatchInputError(f"{where}: {target} not found")
        tid = item.pop("name", None) if kind == "check" else item.get("name")
        opts = {**shared, **normalize_options(item, kind, where, base)}
        if kind == "check" and "expect" not in opts and (spec := _spec_beside(target)):
            opts["expect"] = str(spec.resolve())
        try:
            rel = target.relative_to(base.resolve())
        except ValueError:
            rel = Path(target.name)
        out.append((task_id(tid) if tid else task_id(rel), target, dict(sorted(opts.items()))))
    return out
