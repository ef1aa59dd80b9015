"""The shared strict reading of parameter dataclasses."""
from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from components.params import params_from_dict


@dataclass(frozen=True)
class _Params:
    step: float = 0.05
    chunk: int = 16


def test_values_are_coerced_and_defaults_kept():
    assert params_from_dict(_Params, {"step": "0.1", "name": "x"}, "p") == _Params(0.1, 16)
    assert params_from_dict(_Params, {"chunk": 32.0}, "p") == _Params(0.05, 32)
    assert params_from_dict(_Params, None, "p") == _Params()


@pytest.mark.parametrize("values, message", [
    ({"stepp": 1}, r"p: unknown keys \['stepp'\]; known keys are \['chunk', 'step'\]"),
    ({"chunk": 2.5}, r"p\.chunk must be an integer, got 2\.5"),
    ({"chunk": True}, r"p\.chunk must be an integer, got True"),
    ({"step": "fast"}, r"p\.step must be a number, got 'fast'"),
    ({"step": None}, r"p\.step must be a number, got None"),
    ({"step": float("inf")}, r"p\.step must be a number, got inf"),
])
def test_bad_values_name_the_key(values, message):
    with pytest.raises(ValueError, match=message):
        params_from_dict(_Params, values, "p")


def test_name_is_a_key_unless_ignored():
    with pytest.raises(ValueError, match="unknown keys"):
        params_from_dict(_Params, {"name": "x"}, "p", ignore=())


@dataclass(frozen=True)
class _Typed:
    flag: bool = False
    mode: str = field(default="a", metadata={"choices": ("a", "b")})
    cap: int | None = None
    offsets: tuple[float, ...] = (0.1,)
    rate: float = field(default=1.0, metadata={"key": "other.rate"})


def test_type_hints_decide_the_reading():
    read = params_from_dict(_Typed, {"flag": True, "mode": "b", "cap": 3.0, "offsets": [1, 2.5], "rate": 2}, "t")
    assert read == _Typed(True, "b", 3, (1.0, 2.5), 2.0) and isinstance(read.cap, int)
    assert params_from_dict(_Typed, {"cap": None}, "t").cap is None


@pytest.mark.parametrize("values, message", [
    ({"flag": 1}, r"t\.flag must be true or false, got 1"),
    ({"mode": "c"}, r"t\.mode must be one of a, b, got 'c'"),
    ({"cap": 1.5}, r"t\.cap must be null or an integer, got 1\.5"),
    ({"offsets": "0.1"}, r"t\.offsets must be a list of numbers, got '0\.1'"),
    ({"offsets": [0.1, "x"]}, r"t\.offsets\[1\] must be a number, got 'x'"),
    ({"rate": "fast"}, r"other\.rate must be a number, got 'fast'"),
])
def test_typed_fields_name_the_key_and_the_kind(values, message):
    with pytest.raises(ValueError, match=message):
        params_from_dict(_Typed, values, "t")
