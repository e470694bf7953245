"""One configuration tree for a whole run, its complete presets, and how it is set.

``PipelineConfig`` holds a few run-wide settings (preset, seed, device, num_parts,
holdout_every, progress) and one section per stage, each the stage's own frozen config
dataclass:

    sfm        structuregs.sfm.SfmConfig                (photo folders only)
    init       structuregs.model.init.InitConfig        (initial part boxes)
    train      structuregs.train.config.TrainConfig     (weights, schedule, lr, densify)
    joints     structuregs.articulate.JointConfig
    mesh       structuregs.mesh.MeshConfig              (TSDF fusion)
    collision  exporters.collision.CollisionConfig      (CoACD)
    export     exporters.build.BuildConfig              (name, density, scale bounds)
    check      sim_checks.config.CheckConfig            (tolerances included)

A setting is named by its dotted path in the tree (``train.steps``, ``train.lr.means``,
``mesh.voxel_fraction``, ``check.tolerances.penetration``). Values come, lowest first, from
the preset (``PRESETS``), then a config file (TOML whose tables mirror the tree, or JSON),
then the command line (flags, which are shortcuts for keys, and ``--set KEY=VALUE``).

A few leaf fields repeat a run-wide setting (``train.seed``, ``train.device``,
``init.num_parts`` ...): they are filled from it (``OWNED``) and cannot be set on their own,
so that each setting has one name.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import sys
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Literal, Union

from exporters.build import BuildConfig
from exporters.collision import PRESETS as COLLISION_PRESETS
from exporters.collision import CollisionConfig
from sim_checks.config import CheckConfig
from structuregs.articulate.joints import JointConfig
from structuregs.errors import StructureGSError
from structuregs.mesh.tsdf import MESH_PRESETS, MeshConfig
from structuregs.model.init import InitConfig
from structuregs.run_layout import SETTINGS_FILE
from structuregs.sfm.stage import SfmConfig
from structuregs.train.config import FINE, PAPER, QUICK, TrainConfig, with_steps

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

CONFIG_FILE = SETTINGS_FILE
"""Name of the resolved config written into every run folder."""

NONE_WORDS = ("none", "null")
"""How a file or ``--set`` clears an optional setting (TOML has no null)."""


class ConfigError(StructureGSError):
    """A config file, key or value that cannot be used; the message names it."""


@dataclass(frozen=True)
class PipelineConfig:
    """Every setting of a run. Build one with :func:`resolve_config` (or take ``PRESETS[name]``);
    the bare constructor gives the quick preset's sections."""

    preset: str = "quick"
    """the complete preset the other values start from: quick (CPU, minutes) or paper (GPU)"""
    seed: int = 0
    """seeds the fit, the photo SfM and the sim check's random actuation"""
    device: Literal["auto", "cpu", "cuda"] = "auto"
    """auto (CUDA when available), cpu or cuda: the fit and the mesh stage's depth renders"""
    num_parts: int | None = None
    """total parts including the base (none: from the initialization's clusters)"""
    holdout_every: int = 0
    """hold out every k-th view of each state from training for PSNR/SSIM (0 = none)"""
    progress: bool = True
    """progress bars"""
    sfm: SfmConfig = field(default_factory=SfmConfig)
    init: InitConfig = field(default_factory=InitConfig)
    train: TrainConfig = field(default_factory=lambda: QUICK)
    joints: JointConfig = field(default_factory=lambda: JointConfig(pivot_at="box"))
    mesh: MeshConfig = field(default_factory=lambda: MESH_PRESETS["quick"])
    collision: CollisionConfig = field(default_factory=lambda: COLLISION_PRESETS["quick"])
    export: BuildConfig = field(default_factory=BuildConfig)
    check: CheckConfig = field(default_factory=lambda: CheckConfig(duration=2.0, strict=True))

    def __post_init__(self) -> None:
        # the leaves that repeat a run-wide setting follow it (OWNED), however the tree is built
        owned = {
            "sfm": {"seed": self.seed, "progress": self.progress},
            "init": {"num_parts": self.num_parts},
            "train": {
                "preset": self.preset,
                "seed": self.seed,
                "device": self.device,
                "num_parts": self.num_parts,
            },
            "export": {"collision": self.collision},
            "check": {"seed": self.seed},
        }
        for section, values in owned.items():
            leaf = getattr(self, section)
            if any(getattr(leaf, k) != v for k, v in values.items()):
                object.__setattr__(self, section, replace(leaf, **values))

    def to_dict(self) -> dict:
        """The settable tree as plain data (owned fields left out; ``None`` kept)."""
        return _plain(self, "")


# The complete presets: every stage's settings of a run come from one of these. Adding a
# preset is one entry here (its sections may reuse the stage modules' own constants).
PRESETS: dict[str, PipelineConfig] = {
    "quick": PipelineConfig(),
    "fine": PipelineConfig(
        preset="fine",
        train=FINE,
        mesh=MESH_PRESETS["fine"],
        collision=COLLISION_PRESETS["quick"],
    ),
    "paper": PipelineConfig(
        preset="paper",
        train=PAPER,
        mesh=MESH_PRESETS["paper"],
        collision=COLLISION_PRESETS["paper"],
    ),
}

OWNED: dict[str, str] = {
    "sfm.seed": "seed",
    "sfm.progress": "progress",
    "init.num_parts": "num_parts",
    "train.preset": "preset",
    "train.seed": "seed",
    "train.device": "device",
    "train.num_parts": "num_parts",
    "mesh.device": "device",
    "export.collision": "collision",
    "check.seed": "seed",
}
"""Leaf fields filled from another setting (the value) rather than set on their own."""

SHORTCUTS: dict[str, str] = {
    "steps": "train.steps",
    "image_size": "train.image_size",
    "pivot_at": "joints.pivot_at",
    "limit_pad_fraction": "joints.pad_fraction",
    "mesh_image_size": "mesh.max_image_size",
    "face_budget": "mesh.face_budget",
    "max_hulls": "collision.max_convex_hull",
    "density": "export.density",
    "name": "export.name",
    "check_duration": "check.duration",
    "skip_checks": "check.skip",
    "marker": "sfm.marker",
    "object_height": "sfm.object_height",
}
"""Command-line flags (and batch options) that name a key of the tree: ``--steps`` is
``train.steps``. Run-wide settings (``seed``, ``device`` ...) are their own flags."""


# --------------------------------------------------------------------------- the tree's keys


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _optional_inner(tp: Any) -> tuple[Any, bool]:
    """``Optional[X]`` -> (X, True); anything else -> (tp, False)."""
    if typing.get_origin(tp) in (Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) < len(typing.get_args(tp)):
            return (args[0] if len(args) == 1 else Union[tuple(args)]), True  # noqa: UP007
    return tp, False


def _section_type(tp: Any) -> type | None:
    inner, _ = _optional_inner(tp)
    return inner if isinstance(inner, type) and dataclasses.is_dataclass(inner) else None


def _children(cls: type, path: str) -> dict[str, Any]:
    """Settable fields of the section ``cls`` at ``path`` -> their type."""
    hints = _hints(cls)
    return {f.name: hints[f.name] for f in fields(cls) if _join(path, f.name) not in OWNED}


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def all_keys(cls: type = PipelineConfig, path: str = "") -> list[str]:
    """Every settable key of the tree, dotted, in the tree's order."""
    out = []
    for name, tp in _children(cls, path).items():
        sub = _section_type(tp)
        out += all_keys(sub, _join(path, name)) if sub else [_join(path, name)]
    return out


def _lookup(key: str) -> Any:
    """The type of the leaf ``key``; ConfigError naming the key and its section's valid keys."""
    cls, path = PipelineConfig, ""
    parts = key.split(".")
    for i, name in enumerate(parts):
        here = _join(path, name)
        if here in OWNED:
            raise ConfigError(
                f"{here} follows the run's {OWNED[here]!r} setting; set {OWNED[here]} instead"
            )
        kids = _children(cls, path)
        if name not in kids:
            where = f"section [{path}]" if path else "the top level"
            hint = (
                f" (the flag --{key.replace('_', '-')} is {SHORTCUTS[key]})"
                if key in SHORTCUTS
                else ""
            )
            raise ConfigError(
                f"unknown setting {key!r}{hint}; valid keys of {where}: {', '.join(kids)}"
            )
        sub = _section_type(kids[name])
        if i == len(parts) - 1:
            if sub is not None:
                raise ConfigError(
                    f"{here} is a section, not a value; set one of its keys: "
                    f"{', '.join(_join(here, k) for k in _children(sub, here))}"
                )
            return kids[name]
        if sub is None:
            raise ConfigError(f"{here} is a value, not a section (no key {key!r})")
        cls, path = sub, here
    raise ConfigError(f"empty setting name {key!r}")  # pragma: no cover


# --------------------------------------------------------------------------- typed values


def _type_name(tp: Any) -> str:
    inner, optional = _optional_inner(tp)
    if typing.get_origin(inner) is Literal:
        name = " | ".join(repr(a) for a in typing.get_args(inner))
    elif isinstance(inner, type):
        name = inner.__name__
    else:
        name = str(inner).replace("typing.", "")
    return name + (" or none" if optional else "")


def coerce(key: str, value: Any, tp: Any) -> Any:
    """``value`` (from TOML, JSON, a flag, or ``--set`` text) as the field type ``tp``;
    ConfigError naming ``key`` and the expected type otherwise."""
    try:
        return _coerce(value, tp)
    except _Expected as e:
        raise ConfigError(f"{key} = {value!r}: expected {_type_name(tp)} ({e})") from None
    except (TypeError, ValueError, json.JSONDecodeError):
        raise ConfigError(f"{key} = {value!r}: expected {_type_name(tp)}") from None


class _Expected(ValueError):
    """A value of the right kind but not an allowed one; the message says what is allowed."""


def _coerce(value: Any, tp: Any) -> Any:
    inner, optional = _optional_inner(tp)
    if optional and (value is None or (isinstance(value, str) and value.lower() in NONE_WORDS)):
        return None
    if value is None:
        raise TypeError("")
    origin = typing.get_origin(inner)
    if origin in (Union, types.UnionType):  # e.g. Literal["auto", "both"] | int
        for option in typing.get_args(inner):
            try:
                return _coerce(value, option)
            except (TypeError, ValueError):
                continue
        raise ValueError("")
    if origin is Literal:
        choices = typing.get_args(inner)
        for c in choices:
            if value == c or (
                isinstance(value, str) and not isinstance(c, str) and value == str(c)
            ):
                return c
        raise ValueError("")
    if inner is Any:
        return value
    if inner is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "yes", "no", "on", "off"):
            return value.lower() in ("true", "yes", "on")
        raise TypeError("")
    if inner is int:
        if isinstance(value, bool):
            raise TypeError("")
        if isinstance(value, float) and not value.is_integer():
            raise _Expected("a whole number")
        return int(value)
    if inner is float:
        if isinstance(value, bool):
            raise TypeError("")
        return float(value)
    if inner is str:
        if isinstance(value, (dict, list, tuple, bool)):
            raise TypeError("")
        return str(value)
    if origin is tuple:
        args = typing.get_args(inner)
        if isinstance(value, str):
            value = [s.strip() for s in value.split(",") if s.strip()]
        if not isinstance(value, (list, tuple)):
            raise TypeError("")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0]) for v in value)
        if len(value) != len(args):
            raise _Expected(f"{len(args)} items")
        return tuple(_coerce(v, a) for v, a in zip(value, args))
    if origin in (dict, Mapping) or inner in (dict, Mapping) or origin is typing.Mapping:
        if isinstance(value, str):
            value = json.loads(value)
        if not isinstance(value, Mapping):
            raise TypeError("")
        args = typing.get_args(inner)
        if len(args) == 2:
            return {str(k): _coerce(v, args[1]) for k, v in value.items()}
        return dict(value)
    raise TypeError(f"no reader for {inner!r}")


def parse_value(text: str) -> Any:
    """``--set`` text as a TOML value (``2000``, ``0.004``, ``true``, ``[0, 0, 0]``,
    ``{upper = 1.2}``, ``"x"``), else the bare text (``cpu``, ``4X4_50:0:0.05``)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_sets(items: Sequence[str]) -> dict[str, Any]:
    """``["train.steps=2000", "mesh.face_budget=3000"]`` -> {key: value}; ConfigError for an
    item without ``=`` or naming an unknown key."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--set expects KEY=VALUE (e.g. train.steps=2000), got {item!r}")
        tp = _lookup(key)
        raw = text.strip()
        value = parse_value(raw)
        # text meant as a string (a marker 4X4_50:0:0.05, a name "123") stays text
        if _optional_inner(tp)[0] is str and not isinstance(value, str):
            value = raw
        out[key] = coerce(key, value, tp)
    return out


def flatten(
    data: Mapping[str, Any], where: str, cls: type = PipelineConfig, path: str = ""
) -> dict[str, Any]:
    """A nested mapping (a config file's tables) -> {dotted key: typed value}; ``where`` names
    the source in errors."""
    out: dict[str, Any] = {}
    kids = _children(cls, path)
    for name, value in data.items():
        key = _join(path, str(name))
        try:
            if name not in kids:
                _lookup(key)  # raises, naming the key and the valid ones
            sub = _section_type(kids[name])
            if sub is None:
                out[key] = coerce(key, value, kids[name])
            elif isinstance(value, Mapping):
                out.update(flatten(value, where, sub, key))
            else:
                raise ConfigError(
                    f"{key} is a section: write it as a table [{key}] of its keys "
                    f"({', '.join(_children(sub, key))})"
                )
        except ConfigError as e:
            if str(e).startswith(where):
                raise
            raise ConfigError(f"{where}: {e}") from None
    return out


def load_config_file(path: Path | str) -> dict[str, Any]:
    """A TOML (or ``.json``) config file -> {dotted key: typed value}."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file {p} not found")
    try:
        if p.suffix.lower() == ".json":
            data = json.loads(p.read_text())
        else:
            data = tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ConfigError(f"config file {p} cannot be read: {e}") from None
    if not isinstance(data, Mapping):
        raise ConfigError(f"config file {p}: expected a table of settings")
    return flatten(data, str(p))


# --------------------------------------------------------------------------- resolution


def _assign(cfg: Any, path: str, changes: dict[str, Any]) -> Any:
    """``cfg`` (a section at ``path``) with the dotted ``changes`` under it applied."""
    own: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for key, value in changes.items():
        head, _, rest = key.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            own[head] = value
    for head, sub in nested.items():
        own[head] = _assign(getattr(cfg, head), _join(path, head), sub)
    try:
        return replace(cfg, **own)
    except (ValueError, StructureGSError) as e:  # the section's own checks (__post_init__)
        raise ConfigError(f"[{path or 'top level'}] {e}") from None


def preset_config(name: str) -> PipelineConfig:
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    return PRESETS[name]


def shortcut_values(options: Mapping[str, Any]) -> dict[str, Any]:
    """Flag or batch options by their short names (``steps``, ``seed``, ``check_duration``)
    -> {key: typed value}; ``None`` means "not given" and is left out."""
    out: dict[str, Any] = {}
    for name, value in options.items():
        if value is None:
            continue
        key = SHORTCUTS.get(name, name)
        out[key] = coerce(key, value, _lookup(key))
    return out


def resolve_config(
    preset: str | None = None,
    files: Sequence[Path | str] = (),
    sets: Sequence[str] = (),
    flags: Mapping[str, Any] | None = None,
    base: PipelineConfig | None = None,
    defaults: Mapping[str, Any] | None = None,
    rescale_steps: bool = True,
) -> PipelineConfig:
    """The run's config: ``base`` (a run folder's saved config) or the named preset, then a
    command's own ``defaults`` (shortcut names), each config file in order, then ``flags``
    (shortcut names, ``None`` = not given), then ``--set`` items; later values win. A changed
    ``train.steps`` rescales the preset's schedule and densification steps (``with_steps``)
    before any other ``train`` key is applied, unless ``rescale_steps`` is False (a resumed
    fit, which keeps its schedule and only changes its length)."""
    layers: dict[str, Any] = shortcut_values(defaults or {}) if base is None else {}
    for f in files:
        layers.update(load_config_file(f))
    layers.update(shortcut_values(dict(flags or {}, **({"preset": preset} if preset else {}))))
    layers.update(parse_sets(sets))
    name = layers.pop("preset", None)
    if base is not None and name not in (None, base.preset):
        raise ConfigError(
            f"preset {name!r}: this run folder was made with the {base.preset!r} "
            "preset; a rerun keeps it (start a new run folder for another preset)"
        )
    cfg = base if base is not None else preset_config(name or "quick")
    steps = layers.pop("train.steps", None)
    if steps is not None and steps != cfg.train.steps and not rescale_steps:
        layers["train.steps"] = steps
    elif steps is not None and steps != cfg.train.steps:
        try:
            cfg = replace(cfg, train=with_steps(cfg.train, steps))
        except StructureGSError as e:
            raise ConfigError(f"train.steps = {steps}: {e}") from None
    return _assign(cfg, "", layers)


def from_options(**options: Any) -> PipelineConfig:
    """A config from flat options (``preset``, ``seed``, ... and the ``SHORTCUTS`` names such as
    ``steps``, ``face_budget``), as the flags of ``structuregs run`` give them."""
    return resolve_config(flags=options)


def config_from_dict(data: Mapping[str, Any], where: str) -> PipelineConfig:
    """A whole saved tree (``config.toml``/``pipeline.json``'s ``config``) -> PipelineConfig,
    built from its own preset."""
    flat = flatten(data, where)
    cfg = preset_config(flat.pop("preset", "quick"))
    # the saved steps are the final ones: no rescaling of the saved schedule
    return _assign(cfg, "", flat)


def read_run_config(path: Path | str) -> PipelineConfig:
    return config_from_dict(
        tomllib.loads(Path(path).read_text())
        if Path(path).suffix != ".json"
        else json.loads(Path(path).read_text()),
        str(path),
    )


# --------------------------------------------------------------------------- writing


def _plain(value: Any, path: str) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {
            f.name: _plain(getattr(value, f.name), _join(path, f.name))
            for f in fields(value)
            if _join(path, f.name) not in OWNED
        }
    if isinstance(value, Mapping):
        return {str(k): _plain(v, path) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v, path) for v in value]
    if isinstance(value, Path):
        return str(value)
    return value


def _toml_ready(value: Any) -> Any:
    """None -> "none" (TOML has no null; the reader maps it back for optional settings)."""
    if isinstance(value, dict):
        return {k: _toml_ready(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_toml_ready(v) for v in value]
    return "none" if value is None else value


def to_toml(cfg: PipelineConfig) -> str:
    import tomli_w

    head = (
        "# structuregs run configuration: tables mirror the settings tree; "
        "'none' clears an optional value.\n"
    )
    return head + tomli_w.dumps(_toml_ready(cfg.to_dict()))


def write_run_config(path: Path | str, cfg: PipelineConfig) -> None:
    """Write ``cfg`` as TOML, atomically (a reader never sees half a file)."""
    from structuregs.io_utils import write_text_atomic

    write_text_atomic(path, to_toml(cfg))


# --------------------------------------------------------------------------- reruns


KEY_STAGE: dict[str, str] = {
    "seed": "fit",
    "num_parts": "fit",
    "holdout_every": "fit",
    "init": "fit",
    "train": "fit",
    "joints": "articulate",
    "mesh": "mesh",
    "collision": "export",
    "export": "export",
    "check": "check",
}
"""First stage whose output a setting changes (the ones not listed change none: the sfm
capture is reused by its own fingerprint, device and progress change no result)."""


def stale_changes(
    saved: PipelineConfig,
    new: PipelineConfig,
    first_stage: str,
    stages: Sequence[str],
    resume: bool = False,
) -> list[str]:
    """Settings that differ between ``saved`` and ``new`` but change a stage before
    ``first_stage`` (which a rerun reuses), as ``key: old -> new``. A resumed fit keeps its
    saved training settings except its length."""
    old_flat, new_flat = _flat(saved.to_dict()), _flat(new.to_dict())
    first = stages.index(first_stage)
    out = []
    for key, value in new_flat.items():
        if old_flat.get(key) == value:
            continue
        stage = KEY_STAGE.get(key.split(".")[0])
        if stage is None:
            continue
        reused = stages.index(stage) < first or (resume and stage == "fit" and key != "train.steps")
        if reused:
            out.append(f"{key}: {old_flat.get(key)!r} -> {value!r}")
    return out


def _flat(d: Mapping[str, Any], path: str = "") -> dict[str, Any]:
    """A nested tree (``to_dict``) -> {dotted key: value}, stopping at the tree's leaves (some
    leaves are mappings themselves: ``joints.overrides``)."""
    leaves = _leaf_keys()
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = _join(path, k)
        if isinstance(v, Mapping) and key not in leaves:
            out.update(_flat(v, key))
        else:
            out[key] = v
    return out


@functools.lru_cache(maxsize=1)
def _leaf_keys() -> frozenset[str]:
    return frozenset(all_keys())


def describe_keys(cfg: PipelineConfig | None = None) -> list[tuple[str, str, Any]]:
    """(key, type, value) of every settable key, for ``structuregs config keys``."""
    cfg = cfg or PRESETS["quick"]
    flat = _flat(cfg.to_dict())
    return [(k, _type_name(_lookup(k)), flat.get(k)) for k in all_keys()]


__all__ = [
    "CONFIG_FILE",
    "KEY_STAGE",
    "OWNED",
    "PRESETS",
    "SHORTCUTS",
    "ConfigError",
    "PipelineConfig",
    "all_keys",
    "coerce",
    "config_from_dict",
    "describe_keys",
    "flatten",
    "from_options",
    "load_config_file",
    "parse_sets",
    "parse_value",
    "preset_config",
    "read_run_config",
    "resolve_config",
    "shortcut_values",
    "stale_changes",
    "to_toml",
    "write_run_config",
]
