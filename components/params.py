"""Parameter dataclasses from config mappings: the one strict reading every parameter class shares.

A field's type hint says what it accepts: bool (true / false only), int (integral numbers; not bools),
float (finite numbers), str (optionally one of `choices`), `X | None`, and `tuple[X, ...]` (a list or
tuple of X). Field metadata may hold `choices` (the allowed strings) and `key` (the config key to name
in errors, where it is not `<what>.<field>`). Range checks stay with each class (`__post_init__`)."""
from __future__ import annotations

import math
import types
import typing
from dataclasses import fields
from typing import Any, Mapping

import numpy as np

_NONE = type(None)


def params_from_dict(cls, values: Mapping | None, what: str, ignore: tuple[str, ...] = ("name",)) -> Any:
    """cls(**values) for a frozen dataclass (a Hydra subtree, say), each value read by its field's type
    hint. Keys in `ignore` (the group's `name`) are dropped; an unknown key or a value of the wrong kind
    raises ValueError naming the key (`<what>.<field>`, or the field's metadata `key`) and the value."""
    values = {k: v for k, v in dict(values or {}).items() if k not in ignore}
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ValueError(f"{what}: unknown keys {unknown}; known keys are {sorted(known)}")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, value in values.items():
        metadata = known[name].metadata
        kwargs[name] = read_value(hints[name], value, metadata.get("key", f"{what}.{name}"), metadata.get("choices"))
    return cls(**kwargs)


def read_value(hint, value, where: str, choices: tuple[str, ...] | None = None):
    """value read as `hint` (see the module doc); ValueError '<where> must be <kind>, got <value>'."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and _NONE in args:
            return None
        rest = [a for a in args if a is not _NONE]
        if len(rest) != 1:
            raise TypeError(f"{where}: unsupported type hint {hint!r}")
        try:
            return read_value(rest[0], value, where, choices)
        except ValueError:
            raise ValueError(f"{where} must be null or {_kind(rest[0], choices)}, got {value!r}") from None
    if origin is tuple:
        if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
            raise ValueError(f"{where} must be a list of {_kind(args[0], None, plural=True)}, got {value!r}")
        item = args[0]
        return tuple(read_value(item, v, f"{where}[{i}]") for i, v in enumerate(value))
    if hint is bool:
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(f"{where} must be true or false, got {value!r}")
        return bool(value)
    if hint in (int, float):
        number = _number(value)
        if number is None or hint is int and number != int(number):
            raise ValueError(f"{where} must be {_kind(hint, None)}, got {value!r}")
        return int(number) if hint is int else number
    if hint is str:
        if choices is not None and isinstance(value, (int, np.integer)) and not isinstance(value, bool):
            value = str(value)  # `train.precision=32` on the command line is an int
        if not isinstance(value, str) or choices is not None and value not in choices:
            raise ValueError(f"{where} must be {_kind(str, choices)}, got {value!r}")
        return value
    raise TypeError(f"{where}: unsupported type hint {hint!r}")


def _number(value) -> float | None:
    """A finite float from a number (or a numeric string); None for bools, None and anything else."""
    if isinstance(value, (bool, np.bool_)) or value is None:
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def _kind(hint, choices, plural: bool = False) -> str:
    if choices is not None:
        return f"one of {', '.join(choices)}"
    names = {bool: ("true or false", "booleans"), int: ("an integer", "integers"), float: ("a number", "numbers"),
             str: ("a string", "strings")}
    return names.get(hint, (str(hint), str(hint)))[plural]
