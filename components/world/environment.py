"""Environment registry, scene sampling entry point, and per-scene seeds.

An environment (tabletop; later box) is registered by name with a `from_dict(cfg) -> Environment`
factory; its module is imported on first use (BUILTIN_ENVIRONMENT_MODULES), so adding one is a new
module plus one line here.
"""
from __future__ import annotations

import hashlib
import importlib
from collections.abc import Mapping
from typing import Callable, Protocol

import numpy as np

from components.corpus import SPLITS, Corpus
from components.world.scene import SceneGeometry

# A scene belongs to train or test (validation scenes are train-split scenes with objects of the val pool).
SCENE_SPLITS = ("train", "test")

BUILTIN_ENVIRONMENT_MODULES = {"tabletop": "components.world.tabletop", "box": "components.world.box",
                               "varied_tabletop": "components.world.varied"}


class Environment(Protocol):
    name: str

    def obstacle_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(vertices float32 [V, 3], faces int32 [F, 3]) of the environment in the world frame."""

    def sample_scene(self, corpus: Corpus, n_objects: int, split: str, rng: np.random.Generator) -> SceneGeometry:
        ...


_FACTORIES: dict[str, Callable[[dict], Environment]] = {}


def register_environment(name: str, from_dict: Callable[[dict], Environment]) -> None:
    if name in _FACTORIES and _FACTORIES[name] is not from_dict:
        raise ValueError(f"environment {name!r} is already registered")
    _FACTORIES[name] = from_dict


def make_environment(environment_cfg: dict) -> Environment:
    name = environment_cfg.get("name") if isinstance(environment_cfg, Mapping) else None
    if name in BUILTIN_ENVIRONMENT_MODULES:
        importlib.import_module(BUILTIN_ENVIRONMENT_MODULES[name])
    if name not in _FACTORIES:
        known = sorted(set(_FACTORIES) | set(BUILTIN_ENVIRONMENT_MODULES))
        raise ValueError(f"environment.name: unknown environment {name!r}; known: {known}")
    return _FACTORIES[name](environment_cfg)


def check_environment_dict(d: Mapping, name: str, mappings: tuple[str, ...]) -> dict:
    """A copy of an environment config after the checks every environment shares: its name, and that
    the named sub-configs are mappings (errors name the `environment.<key>`)."""
    d = dict(d)
    if d.get("name", name) != name:
        raise ValueError(f"environment.name must be {name!r} here, got {d.get('name')!r}")
    for key in mappings:
        if not isinstance(d.get(key), Mapping):
            raise ValueError(f"environment.{key} must be a mapping, got {d.get(key)!r}")
    return d


def integer_setting(d: Mapping, key: str, default: int, minimum: int) -> int:
    """An integer `environment.<key>` (bools refused) of at least `minimum`."""
    value = d.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"environment.{key} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def placement_settings(d: Mapping, default_attempts: int) -> tuple[float, int]:
    """(clearance, max_attempts) of an environment config, the settings every placement shares."""
    clearance = float(d.get("clearance", 0.005))
    if not clearance >= 0:
        raise ValueError(f"environment.clearance must be >= 0, got {d.get('clearance')!r}")
    return clearance, integer_setting(d, "max_attempts", default_attempts, 1)


def check_n_objects(n_objects) -> int:
    if isinstance(n_objects, bool) or not isinstance(n_objects, (int, np.integer)) or n_objects < 1:
        raise ValueError(f"scene.n_objects must be an integer >= 1, got {n_objects!r}")
    return int(n_objects)


def sample_scene(environment_cfg: dict, corpus: Corpus, n_objects: int, split: str, seed: int) -> SceneGeometry:
    """One scene: n objects of `split` placed in the environment; a pure function of its arguments."""
    n_objects = check_n_objects(n_objects)
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    environment = make_environment(environment_cfg)
    return environment.sample_scene(corpus, n_objects, split, np.random.default_rng(seed))


def scene_seed(experiment_seed: int, split: str, index: int) -> int:
    """Stable seed in [0, 2**63) for scene `index` of `split` (sha256; Python's hash() is salted)."""
    if split not in SCENE_SPLITS:
        raise ValueError(f"split must be one of {SCENE_SPLITS}, got {split!r}")
    digest = hashlib.sha256(f"reachfcn/scene/{int(experiment_seed)}/{split}/{int(index)}".encode()).digest()
    return int.from_bytes(digest[:8], "little") >> 1
