"""The keys of the settings tree and their typed values.

A setting is named by its dotted path in the tree (``train.steps``, ``train.lr.means``,
``check.tolerances.penetration``). Here: every settable key (``all_keys``), the type of one
(``key_type``, whose errors name the key and the valid ones), values read as their field's type
(``coerce``, ``parse_value``, ``parse_sets``), a file's nested tables as dotted keys
(``flatten``), dotted changes applied to the tree (``apply_changes``) and the list of keys that
``structuregs config keys`` prints (``describe_keys``).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import sys
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import fields, replace
from typing import Any, Literal, Union

from structuregs.errors import StructureGSError
from structuregs.settings.tree import (
    OWNED,
    PRESETS,
    SHORTCUTS,
    ConfigError,
    PipelineConfig,
    join_key,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

NONE_WORDS = ("none", "null")
"""How a file or ``--set`` clears an optional setting (TOML has no null)."""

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
    return {f.name: hints[f.name] for f in fields(cls) if join_key(path, f.name) not in OWNED}


def all_keys(cls: type = PipelineConfig, path: str = "") -> list[str]:
    """Every settable key of the tree, dotted, in the tree's order."""
    out = []
    for name, tp in _children(cls, path).items():
        sub = _section_type(tp)
        out += all_keys(sub, join_key(path, name)) if sub else [join_key(path, name)]
    return out


def key_type(key: str) -> Any:
    """The type of the leaf ``key``; ConfigError naming the key and its section's valid keys."""
    cls: type = PipelineConfig
    path = ""
    parts = key.split(".")
    for i, name in enumerate(parts):
        here = join_key(path, name)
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
                    f"{', '.join(join_key(here, k) for k in _children(sub, here))}"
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
        tp = key_type(key)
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
        key = join_key(path, str(name))
        try:
            if name not in kids:
                key_type(key)  # raises, naming the key and the valid ones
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


def apply_changes(cfg: Any, path: str, changes: dict[str, Any]) -> Any:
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
        own[head] = apply_changes(getattr(cfg, head), join_key(path, head), sub)
    try:
        return replace(cfg, **own)
    except (ValueError, StructureGSError) as e:  # the section's own checks (__post_init__)
        raise ConfigError(f"[{path or 'top level'}] {e}") from None


def flat_tree(d: Mapping[str, Any], path: str = "") -> dict[str, Any]:
    """A nested tree (``to_dict``) -> {dotted key: value}, stopping at the tree's leaves (some
    leaves are mappings themselves: ``joints.overrides``)."""
    leaves = _leaf_keys()
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = join_key(path, k)
        if isinstance(v, Mapping) and key not in leaves:
            out.update(flat_tree(v, key))
        else:
            out[key] = v
    return out


@functools.lru_cache(maxsize=1)
def _leaf_keys() -> frozenset[str]:
    return frozenset(all_keys())


def describe_keys(cfg: PipelineConfig | None = None) -> list[tuple[str, str, Any]]:
    """(key, type, value) of every settable key, for ``structuregs config keys``."""
    cfg = cfg or PRESETS["quick"]
    flat = flat_tree(cfg.to_dict())
    return [(k, _type_name(key_type(k)), flat.get(k)) for k in all_keys()]
