"""Typed configuration: frozen dataclasses built from TOML tables with clear errors.

Every parameter dataclass in cosim (vehicle, driver, radio, FCW, population, ...) is a frozen
dataclass whose fields all have defaults and which validates itself in ``__post_init__`` with
:func:`check` / :func:`check_range`. :func:`from_dict` builds such a dataclass from a plain dict
(a TOML table): it rejects unknown keys, checks types against the field annotations and prefixes
every error with the dotted field path, so a user sees one message naming the field, the value
and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any, Literal, Union, get_args, get_origin


class ConfigError(ValueError):
    """A configuration value is invalid. ``str(err)`` names the field, the value, what is allowed."""

    def __init__(self, field: str, value: Any, allowed: str):
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {value!r} is invalid: {allowed}")


def check(condition: bool, field: str, value: Any, allowed: str) -> None:
    """Raise :class:`ConfigError` unless ``condition`` holds."""
    if not condition:
        raise ConfigError(field, value, allowed)


def check_choice(field: str, value: Any, allowed: tuple) -> None:
    """Raise :class:`ConfigError` unless ``value`` is one of ``allowed``."""
    check(value in allowed, field, value, "must be one of " + ", ".join(repr(a) for a in allowed))


def check_range(
    field: str,
    value: float,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> None:
    """Check ``lo <= value <= hi`` (or strict where ``*_open``); NaN is always rejected."""
    ok = isinstance(value, int | float) and not math.isnan(value)
    if ok and lo is not None:
        ok = value > lo if lo_open else value >= lo
    if ok and hi is not None:
        ok = value < hi if hi_open else value <= hi
    if not ok:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        raise ConfigError(field, value, f"must be a number in {left}{lo_s}, {hi_s}{right}")


def check_interval(field: str, value: tuple[float, float], lo: float = 0.0) -> None:
    """Check a ``(low, high)`` pair with ``lo <= low <= high``."""
    check(
        len(value) == 2 and value[0] <= value[1] and value[0] >= lo,
        field,
        list(value),
        f"must be [low, high] with {lo:g} <= low <= high",
    )


def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin in (Union, types.UnionType):
        return " or ".join(_type_name(a) for a in get_args(tp))
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0])}"
        return f"a list of {len(args)} values ({', '.join(_type_name(a) for a in args)})"
    if tp is type(None):
        return "absent"
    if dataclasses.is_dataclass(tp):
        return "a table"
    return {float: "a number", int: "an integer", str: "a string", bool: "true or false"}.get(
        tp, getattr(tp, "__name__", str(tp))
    )


def _convert(tp: Any, value: Any, field: str) -> Any:
    """Convert a TOML value to the annotated type, or raise ConfigError."""
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(arg, value, field)
            except ConfigError as err:
                errors.append(err)
        if len(errors) == 1:
            raise errors[0]
        raise ConfigError(field, value, f"must be {_type_name(tp)}")
    if origin is Literal:
        if value in get_args(tp):
            return value
        raise ConfigError(field, value, f"must be {_type_name(tp)}")
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(field, value, f"must be {_type_name(tp)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{field}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(field, value, f"must be {_type_name(tp)}")
        return tuple(_convert(a, v, f"{field}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, dict):
            raise ConfigError(field, value, "must be a table")
        return from_dict(tp, value, field)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(field, value, "must be a number")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(field, value, "must be an integer")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(field, value, "must be true or false")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(field, value, "must be a string")
        return value
    if isinstance(tp, type) and isinstance(value, tp):
        return value
    raise ConfigError(field, value, f"must be {_type_name(tp)}")


def from_dict(cls: type, data: dict[str, Any], path: str = "") -> Any:
    """Build the frozen dataclass ``cls`` from ``data``; unknown keys and bad values raise.

    ``path`` is the dotted prefix used in error messages (e.g. ``"driver"``).
    """
    prefix = f"{path}." if path else ""
    if not isinstance(data, dict):
        raise ConfigError(path or cls.__name__, data, "must be a table")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(
            prefix + unknown[0],
            data[unknown[0]],
            "unknown key; allowed keys here: " + ", ".join(sorted(fields)),
        )
    kwargs = {name: _convert(hints[name], value, prefix + name) for name, value in data.items()}
    try:
        return cls(**kwargs)
    except ConfigError as err:
        if path and not err.field.startswith(prefix):
            raise ConfigError(prefix + err.field, err.value, err.allowed) from None
        raise


def to_dict(obj: Any) -> dict[str, Any]:
    """The TOML-ready dict of a config dataclass (``None`` fields dropped, tuples as lists)."""

    def conv(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)
                    if getattr(v, f.name) is not None}
        if isinstance(v, tuple | list):
            return [conv(x) for x in v]
        return v

    return conv(obj)
