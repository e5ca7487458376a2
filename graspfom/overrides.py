"""``key=value`` overrides onto frozen dataclass configs (CLI ablations: ``K=4 updater=off``)."""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, Iterable, Mapping, TypeVar

from graspfom.errors import ConfigError

#: Spellings of a boolean override value (lower case).
TRUE_WORDS = frozenset({"1", "true", "on", "yes"})
FALSE_WORDS = frozenset({"0", "false", "off", "no"})

ConfigT = TypeVar("ConfigT")


def parse_overrides(items: Iterable[str]) -> dict[str, str]:
    """``["K=4", "updater=off"]`` → ``{"K": "4", "updater": "off"}``; raises naming a malformed item."""
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"override {item!r} must look like key=value")
        out[key.strip()] = value.strip()
    return out


def parse_switch(name: str, value: str | bool) -> bool:
    """An on/off override value (a bool, or one of :data:`TRUE_WORDS` / :data:`FALSE_WORDS`).

    Raises:
        ConfigError: "<name> must be on or off: expected one of [...], got <value>".
    """
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in TRUE_WORDS | FALSE_WORDS:
        return text in TRUE_WORDS
    raise ConfigError(f"{name} must be on or off: expected one of {sorted(TRUE_WORDS | FALSE_WORDS)}, got {value!r}")


def _coerce(name: str, text: str, kind: Any) -> Any:
    origin = typing.get_origin(kind)
    args = [a for a in typing.get_args(kind) if a is not type(None)]
    if origin is typing.Union or (origin is not None and type(None) in typing.get_args(kind)):
        if text.lower() in {"none", "null"}:
            return None
        return _coerce(name, text, args[0]) if args else text
    if kind is bool:
        return parse_switch(f"override {name}", text)
    if kind in (int, float, str):
        try:
            return kind(text)
        except ValueError:
            raise ConfigError(f"override {name}={text!r}: expected {kind.__name__}") from None
    if origin in (tuple, list):
        inner = typing.get_args(kind)[0] if typing.get_args(kind) else str
        return tuple(_coerce(name, t, inner) for t in text.split(",") if t)
    return text


def apply_overrides(config: ConfigT, overrides: Mapping[str, Any], aliases: Mapping[str, str] | None = None) -> ConfigT:
    """A copy of dataclass ``config`` with string (or typed) overrides applied via ``dataclasses.replace``.

    ``aliases`` maps CLI names to field names (e.g. ``{"updater": "use_updater"}``). An unknown key
    raises ``ConfigError`` listing the valid ones.
    """
    aliases = dict(aliases or {})
    hints = typing.get_type_hints(type(config))
    fields = {f.name for f in dataclasses.fields(config)}
    changes = {}
    for key, value in overrides.items():
        name = aliases.get(key, key)
        if name not in fields:
            valid = sorted(fields | set(aliases))
            raise ConfigError(f"unknown override {key!r} for {type(config).__name__}; valid: {valid}")
        changes[name] = _coerce(key, value, hints[name]) if isinstance(value, str) else value
    return dataclasses.replace(config, **changes)
