"""Content-hash keys: canonical JSON of (stage, version, params, inputs) -> sha256 hex."""
from __future__ import annotations

import hashlib
import json
import math
from typing import Any


def _check_plain(value: Any, where: str) -> None:
    """Keys must be a function of plain data only: reject anything JSON cannot represent exactly."""
    if isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f"{where}: key {k!r} is not a string")
            _check_plain(v, f"{where}.{k}")
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_plain(v, f"{where}[{i}]")
    elif isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{where}: non-finite value {value!r} cannot be hashed")
    elif value is not None and not isinstance(value, (str, int, bool)):
        raise TypeError(f"{where}: {type(value).__name__} is not plain data (resolve configs before hashing)")


def canonical_json(value: Any) -> str:
    """Sorted keys, no whitespace, floats as Python's shortest round-trip repr: stable across runs."""
    _check_plain(value, "params")
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=True)


def content_key(stage: str, version: str, params: dict, inputs: dict[str, str]) -> str:
    payload = {"stage": stage, "version": version, "params": params, "inputs": inputs}
    return hashlib.sha256(canonical_json(payload).encode("ascii")).hexdigest()


def derive_seed(*parts: Any) -> int:
    """A 63-bit seed from plain parts (e.g. a content key): never from global state or time."""
    digest = hashlib.sha256(canonical_json(list(parts)).encode("ascii")).digest()
    return int.from_bytes(digest[:8], "little") & ((1 << 63) - 1)
