"""The shared strict reading of parameter dataclasses."""
from dataclasses import dataclass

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
    ({"chunk": 2.5}, "p: chunk must be an integer, got 2.5"),
    ({"chunk": True}, "p: chunk must be an integer, got True"),
    ({"step": "fast"}, "p: step must be a number, got 'fast'"),
    ({"step": None}, "p: step must be a number, got None"),
])
def test_bad_values_name_the_key(values, message):
    with pytest.raises(ValueError, match=message):
        params_from_dict(_Params, values, "p")


def test_name_is_a_key_unless_ignored():
    with pytest.raises(ValueError, match="unknown keys"):
        params_from_dict(_Params, {"name": "x"}, "p", ignore=())
