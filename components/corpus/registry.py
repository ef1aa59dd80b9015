"""Registry of object classes a corpus can draw instances from.

A class is registered by name with a factory `options -> ObjectClass`; `options` is the rest of the
class's config entry (empty for a bare name). Procedural classes (mug, bowl; later bottle, can...)
take no options; a real-mesh loader (ShapeNet / 3DNet folder) would take e.g.
{"root": "/data/shapenet", "synset": "03797390"} and set `max_instances` to the number of files.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable

import numpy as np

# Modules whose import registers the built-in classes (imported on first lookup, avoiding import cycles).
BUILTIN_CLASS_MODULES = ("components.corpus.procedural", "components.corpus.shapes")


@dataclass(frozen=True)
class ObjectClass:
    name: str
    # instance id -> (vertices float32 [V, 3], faces int32 [F, 3]): watertight, object frame
    # (z up, bottom at z = 0, vertical axis at x = y = 0), metres. Must be deterministic in the id.
    arrays: Callable[[str], tuple[np.ndarray, np.ndarray]]
    # instance id -> the instance's dimensions (for tests and docs); None when unknown (scanned meshes)
    dimensions: Callable[[str], dict] | None = None
    # how many distinct instances exist (files in a folder); None for procedural (unbounded)
    max_instances: int | None = None
    # stable per-instance keys (file paths relative to the corpus root) hashed for the split instead of
    # the index; None for procedural classes (the index is the key)
    instance_keys: tuple[str, ...] | None = None


ObjectClassFactory = Callable[[dict], ObjectClass]
_FACTORIES: dict[str, ObjectClassFactory] = {}


def register_object_class(name: str, factory: ObjectClassFactory) -> None:
    if name in _FACTORIES and _FACTORIES[name] is not factory:
        raise ValueError(f"object class {name!r} is already registered")
    _FACTORIES[name] = factory


def _load_builtins() -> None:
    for module in BUILTIN_CLASS_MODULES:
        importlib.import_module(module)


def registered_classes() -> list[str]:
    _load_builtins()
    return sorted(_FACTORIES)


def make_object_class(name: str, options: dict | None = None) -> ObjectClass:
    _load_builtins()
    if name not in _FACTORIES:
        raise ValueError(f"corpus.classes: unknown class {name!r}; registered: {sorted(_FACTORIES)}")
    return _FACTORIES[name](dict(options or {}))
