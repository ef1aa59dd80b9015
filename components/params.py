"""Parameter dataclasses from config mappings: one strict reading shared by the stages' params."""
from __future__ import annotations

import math
from dataclasses import fields
from typing import Any, Mapping


def params_from_dict(cls, values: Mapping | None, what: str, ignore: tuple[str, ...] = ("name",)) -> Any:
    """cls(**values) for a frozen dataclass of int / float / bool fields (a Hydra subtree, say). Keys in
    `ignore` (the group's `name`) are dropped; an unknown key, a non-number (a non-bool for a bool field)
    or a non-integral value for an int field raises ValueError naming `what` and the key. Range checks
    stay with the class."""
    values = {k: v for k, v in dict(values or {}).items() if k not in ignore}
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ValueError(f"{what}: unknown keys {unknown}; known keys are {sorted(known)}")
    kwargs = {}
    for name, value in values.items():
        if known[name].type in ("bool", bool):
            if not isinstance(value, bool):
                raise ValueError(f"{what}: {name} must be true or false, got {value!r}")
            kwargs[name] = value
            continue
        integer = known[name].type in ("int", int)
        try:
            if isinstance(value, bool) or value is None:
                raise TypeError
            number = float(value)
            if integer and (not math.isfinite(number) or number != int(number)):
                raise ValueError
        except (TypeError, ValueError):
            raise ValueError(f"{what}: {name} must be {'an integer' if integer else 'a number'}, got {value!r}") from None
        kwargs[name] = int(number) if integer else number
    return cls(**kwargs)
