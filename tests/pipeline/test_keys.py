import pytest

from pipeline.engine.keys import canonical_json, content_key, derive_seed


def test_canonical_json_ignores_dict_order():
    assert canonical_json({"b": 1, "a": [1.5, None]}) == canonical_json({"a": [1.5, None], "b": 1})


def test_key_changes_with_each_part():
    base = content_key("ik", "1", {"tol": 0.005}, {"grasps": "abc"})
    assert base == content_key("ik", "1", {"tol": 0.005}, {"grasps": "abc"})
    assert base != content_key("ik", "2", {"tol": 0.005}, {"grasps": "abc"})
    assert base != content_key("prune", "1", {"tol": 0.005}, {"grasps": "abc"})
    assert base != content_key("ik", "1", {"tol": 0.006}, {"grasps": "abc"})
    assert base != content_key("ik", "1", {"tol": 0.005}, {"grasps": "abd"})
    assert len(base) == 64 and int(base, 16) >= 0


def test_non_plain_values_are_refused():
    with pytest.raises(TypeError, match="params.x"):
        canonical_json({"x": object()})
    with pytest.raises(ValueError, match="non-finite"):
        canonical_json({"x": float("nan")})


def test_derive_seed_is_stable_and_varies():
    assert derive_seed("train", 0) == derive_seed("train", 0)
    assert derive_seed("train", 0) != derive_seed("train", 1)
    assert 0 <= derive_seed("x") < 2**63
