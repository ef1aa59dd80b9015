"""A small disk cache for per-robot precomputations that are pure functions of their key (sphere fits,
self-collision pairs, joint-space pair tables): seconds per process otherwise, paid by every worker.

REACHFCN_CACHE=<folder> picks the folder (default ~/.cache/reachfcn), REACHFCN_CACHE=off disables it.
Writes go to a temp file renamed into place (atomic: concurrent writers store the same bytes); a file
that cannot be read is ignored and recomputed. Nothing here is an artifact: deleting the folder only
costs time. `kind` carries a version tag, bumped when the computation changes.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile

import numpy as np


def cache_file(kind: str, key: tuple, suffix: str) -> str | None:
    root = os.environ.get("REACHFCN_CACHE", os.path.join(os.path.expanduser("~"), ".cache", "reachfcn"))
    if root == "off":
        return None
    digest = hashlib.sha256(repr((kind,) + tuple(key)).encode()).hexdigest()[:32]
    return os.path.join(root, kind.split("-v")[0], f"{digest}{suffix}")


def _write_atomic(path: str, write) -> None:
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), prefix=".tmp-", suffix=os.path.splitext(path)[1])
        try:
            with os.fdopen(fd, "wb") as f:
                write(f)
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    except OSError:
        pass  # a read-only or full disk only costs the recomputation next time


def load_arrays(kind: str, key: tuple) -> dict[str, np.ndarray] | None:
    path = cache_file(kind, key, ".npz")
    if path is None or not os.path.isfile(path):
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except Exception:  # damaged: recompute
        return None


def store_arrays(kind: str, key: tuple, arrays: dict[str, np.ndarray]) -> None:
    path = cache_file(kind, key, ".npz")
    if path is not None:
        _write_atomic(path, lambda f: np.savez(f, **arrays))


def load_json(kind: str, key: tuple):
    path = cache_file(kind, key, ".json")
    if path is None or not os.path.isfile(path):
        return None
    try:
        with open(path) as f:
            return json.load(f)
    except Exception:
        return None


def store_json(kind: str, key: tuple, value) -> None:
    path = cache_file(kind, key, ".json")
    if path is not None:
        _write_atomic(path, lambda f: f.write(json.dumps(value, sort_keys=True).encode()))
