"""Typed building of the configuration dataclasses from plain YAML data, strictly.

An unknown key is an error that lists the allowed ones, a missing key or a value of the wrong type
is an error that names the key, and numbers are checked against their field's bounds.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import types
import typing
from typing import Any, Literal, get_args, get_origin, get_type_hints

from pipetopo.config.strict_yaml import check_keys, shown
from pipetopo.errors import ConfigError


def _check_value(value: Any, hint: Any, key: str) -> Any:
    """Check one value against a type hint and return it converted (int -> float, list -> tuple)."""
    origin = get_origin(hint)
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise ConfigError(f"'{key}' must be a mapping, got {shown(value)}")
        return _build(hint, value, f"{key}.")
    if origin is Literal:
        choices = get_args(hint)
        if value not in choices:
            allowed = ", ".join(repr(c) for c in choices)
            raise ConfigError(f"'{key}' must be one of {allowed}, got {shown(value)}")
        return value
    if origin in (typing.Union, types.UnionType):
        options = get_args(hint)
        if value is None and type(None) in options:
            return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return _check_value(value, option, key)
            except ConfigError as err:
                errors.append(err.message)
        raise ConfigError(errors[0] if errors else f"'{key}' has an invalid value {value!r}")
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"'{key}' must be a list, got {shown(value)}")
        args = get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_check_value(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"'{key}' must have {len(args)} items, got {len(value)}")
        pairs = enumerate(zip(value, args, strict=True))
        return tuple(_check_value(v, a, f"{key}[{i}]") for i, (v, a) in pairs)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"'{key}' must be true or false, got {shown(value)}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"'{key}' must be an integer, got {shown(value)}")
        return value
    if hint is float:
        if isinstance(value, str):
            # YAML 1.1 reads 1e-3 (no dot) as text; a number written so is still meant.
            with contextlib.suppress(ValueError):
                value = float(value.strip())
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"'{key}' must be a number, got {shown(value)}")
        try:
            number = float(value)
        except OverflowError:
            number = math.inf
        if not math.isfinite(number):
            raise ConfigError(f"'{key}' must be a finite number, got {value!r}")
        return number
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"'{key}' must be a string, got {shown(value)}")
        return value
    raise TypeError(f"unsupported configuration type {hint!r} for '{key}'")


def _build(cls: type, data: dict[str, Any], prefix: str = "") -> Any:
    """Build dataclass ``cls`` from ``data`` strictly: no unknown keys, no missing keys."""
    hints = get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    check_keys(data, names, prefix.rstrip(".") or "the top level", prefix=prefix)
    missing = [n for n in names if n not in data]
    if missing:
        raise ConfigError(f"missing key '{prefix}{missing[0]}'")
    values = {}
    for item in dataclasses.fields(cls):
        key = f"{prefix}{item.name}"
        values[item.name] = _check_value(data[item.name], hints[item.name], key)
        _check_bounds(values[item.name], item.metadata, key)
    return cls(**values)


def _check_bounds(value: Any, bounds: Any, key: str) -> None:
    """Check a number against its field's ``metadata`` bounds: ``min``, ``max``, ``above``."""
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return
    if "min" in bounds and value < bounds["min"]:
        raise ConfigError(f"'{key}' must be at least {bounds['min']}, got {value}")
    if "max" in bounds and value > bounds["max"]:
        raise ConfigError(f"'{key}' must be at most {bounds['max']}, got {value}")
    if "above" in bounds and value <= bounds["above"]:
        raise ConfigError(f"'{key}' must be greater than {bounds['above']}, got {value}")


def check_bounds_of(section: Any, prefix: str) -> None:
    """Check every field of the config dataclass ``section`` (nested ones too) against its
    ``metadata`` bounds, as the loader does: for a section made without the loader
    (``dataclasses.replace``), so a consumer keeps no copy of the bounds. ``prefix``: the
    section's key with its dot (``"simulate."``). Raises ConfigError naming the key."""
    for item in dataclasses.fields(section):
        value = getattr(section, item.name)
        if dataclasses.is_dataclass(value):
            check_bounds_of(value, f"{prefix}{item.name}.")
        else:
            _check_bounds(value, item.metadata, f"{prefix}{item.name}")


def _build_partial_check(layer: dict[str, Any], cls: type, prefix: str = "") -> None:
    """Reject unknown keys in a partial layer before merging, so the file can be named."""
    hints = get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    check_keys(layer, names, prefix.rstrip(".") or "the top level", prefix=prefix)
    for key, value in layer.items():
        if isinstance(value, dict) and dataclasses.is_dataclass(hints[key]):
            _build_partial_check(value, hints[key], f"{prefix}{key}.")
