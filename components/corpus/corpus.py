"""A corpus: object classes, their instances, an instance-level train/test split, and sampling.

Config (the Hydra `corpus` subtree):
    {"name": "mugs_bowls", "classes": ["mug", "bowl"], "instances_per_class": 50,
     "test_fraction": 0.2, "seed": 0}
`classes` entries are class names or {"name": ..., **options} for classes that take options
(real-mesh loaders); when `classes` is omitted the preset for `name` is used.

Real-mesh corpora (components/corpus/loaders.py): `name` "shapenet" or "3dnet" (or any name with
`loader: shapenet|3dnet`) reads meshes from `root`:
    {"name": "3dnet", "root": "/data/3dnet", "classes": null, "instances_per_class": null,
     "test_fraction": 0.2, "seed": 0, "skip_bad": false, "target_size": [0.05, 0.075],
     "scale_mode": "min_width", "non_watertight": "hull"}
`classes` null: every class folder under root; `instances_per_class` null: every usable file of each
class. The loader keys (root, skip_bad, target_size, scale_mode, up_axis, non_watertight) are defaults
for every class; a class entry may override them. `Corpus.skipped` lists the (path, reason) of the
files skipped with skip_bad=true.
"""
from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import trimesh

from components.corpus.registry import ObjectClass, make_object_class

# Object pools: every instance belongs to one. Validation scenes draw from "val" (when the corpus has a
# val_fraction), so a threshold calibrated on them is calibrated on objects never trained or tested on.
SPLITS = ("train", "val", "test")
# Named corpora and their default classes.
CORPUS_PRESETS: dict[str, tuple[str, ...]] = {"mugs_bowls": ("mug", "bowl"),
                                               "mugs_bowls_bottles": ("mug", "bowl", "bottle")}


@dataclass(frozen=True)
class CorpusInstance:
    id: str  # e.g. "mug_007"
    cls: str  # class name, e.g. "mug"
    index: int  # index within its class
    split: str  # "train" | "val" | "test"


@dataclass(frozen=True)
class ClassEntry:
    name: str
    options: dict = field(default_factory=dict)


@dataclass(frozen=True)
class CorpusConfig:
    name: str
    classes: tuple[ClassEntry, ...]
    instances_per_class: int | None  # None: every instance a (file-backed) class has
    test_fraction: float
    seed: int
    val_fraction: float = 0.0  # share of instances per class in the val pool (0: none, validation uses train)
    loader: str | None = None  # "shapenet" | "3dnet" for real-mesh corpora
    loader_options: dict = field(default_factory=dict)

    @classmethod
    def from_dict(cls, cfg: dict) -> "CorpusConfig":
        cfg = dict(cfg)
        name = cfg.get("name")
        if not isinstance(name, str) or not name:
            raise ValueError(f"corpus.name must be a non-empty string, got {name!r}")
        from components.corpus import loaders

        loader = cfg.get("loader", name if name in loaders.LOADERS else None)
        if loader is not None and loader not in loaders.LOADERS:
            raise ValueError(f"corpus.loader must be one of {loaders.LOADERS}, got {loader!r}")
        loader_options = {k: cfg[k] for k in loaders.LOADER_OPTIONS if k in cfg} if loader else {}
        raw_classes = cfg.get("classes")
        if raw_classes is None and loader is not None:
            root = loaders.LoaderOptions.from_dict(loader, loader_options).root
            raw_classes = loaders.default_classes(loader, root)
        if name == "clutter33" and raw_classes is None:
            from components.corpus.shapes import CLUTTER33

            raw_classes = list(CLUTTER33)
        if raw_classes is None:
            if name not in CORPUS_PRESETS:
                raise ValueError(f"corpus.name {name!r} has no preset classes (known: {sorted(CORPUS_PRESETS)}); "
                                 "give corpus.classes")
            raw_classes = list(CORPUS_PRESETS[name])
        if isinstance(raw_classes, (str, bytes)) or len(raw_classes) == 0:
            raise ValueError(f"corpus.classes must be a non-empty list, got {raw_classes!r}")
        entries = []
        for entry in raw_classes:
            if isinstance(entry, str):
                entries.append(ClassEntry(entry))
            elif isinstance(entry, Mapping) and isinstance(entry.get("name"), str):
                entries.append(ClassEntry(entry["name"], {k: v for k, v in entry.items() if k != "name"}))
            else:
                raise ValueError(f"corpus.classes entries must be names or {{'name': ...}} dicts, got {entry!r}")
        names = [e.name for e in entries]
        if len(set(names)) != len(names):
            raise ValueError(f"corpus.classes has duplicate names: {names}")
        n = cfg.get("instances_per_class", None if loader else 50)
        if n is None and loader is None:
            raise ValueError("corpus.instances_per_class may be null only for a real-mesh corpus (corpus.root)")
        if n is not None and (isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2):
            # Two at least: every class needs an instance in each split.
            raise ValueError(f"corpus.instances_per_class must be an integer >= 2, got {n!r}")
        test_fraction = cfg.get("test_fraction", 0.2)
        if isinstance(test_fraction, bool) or not isinstance(test_fraction, (int, float)) \
                or not 0.0 < float(test_fraction) < 1.0:
            raise ValueError(f"corpus.test_fraction must be a number in (0, 1), got {test_fraction!r}")
        val_fraction = cfg.get("val_fraction", 0.0)
        if isinstance(val_fraction, bool) or not isinstance(val_fraction, (int, float)) \
                or not 0.0 <= float(val_fraction) < 1.0 or float(val_fraction) + float(test_fraction) >= 1.0:
            raise ValueError(f"corpus.val_fraction must be a number in [0, 1) with val_fraction + test_fraction < 1, "
                             f"got {val_fraction!r} (test_fraction {test_fraction!r})")
        seed = cfg.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise ValueError(f"corpus.seed must be an integer, got {seed!r}")
        return cls(name, tuple(entries), None if n is None else int(n), float(test_fraction), int(seed),
                   val_fraction=float(val_fraction), loader=loader, loader_options=loader_options)


def _stable_unit(*parts) -> float:
    """Deterministic value in [0, 1) from a canonical string (never Python's salted hash())."""
    digest = hashlib.sha256("/".join(str(p) for p in parts).encode()).digest()
    return int.from_bytes(digest[:8], "little") / 2.0 ** 64


class Corpus:
    def __init__(self, config: CorpusConfig):
        self.config = config
        self.skipped: list[tuple[str, str]] = []  # (path, reason) of files skipped with skip_bad=true
        if config.loader is not None:
            from components.corpus.loaders import make_file_class

            self.classes: dict[str, ObjectClass] = {}
            for e in config.classes:
                self.classes[e.name], scanned = make_file_class(
                    config.loader, e.name, {**config.loader_options, **e.options}, config.instances_per_class,
                    config.seed)
                self.skipped.extend(scanned.skipped)
        else:
            self.classes = {e.name: make_object_class(e.name, e.options) for e in config.classes}
        for object_class in self.classes.values():
            n = config.instances_per_class
            if object_class.max_instances is not None and n is not None and n > object_class.max_instances:
                raise ValueError(f"corpus.instances_per_class={n} exceeds the {object_class.max_instances} "
                                 f"instances of class {object_class.name!r}")
            if n is None and object_class.max_instances is None:
                raise ValueError(f"corpus.instances_per_class is null but class {object_class.name!r} is procedural")
        self._by_split: dict[str, dict[str, list[CorpusInstance]]] = {s: {} for s in SPLITS}
        self._by_id: dict[str, CorpusInstance] = {}
        for name, object_class in self.classes.items():
            n = config.instances_per_class if config.instances_per_class is not None else object_class.max_instances
            width = max(3, len(str(n - 1)))
            # Exactly round(test_fraction * n) test instances per class (at least 1, at most n - 1), chosen
            # by ranking a hash of (seed, class, index or file key): deterministic, independent of other classes.
            # The val pool takes the next round(val_fraction * n) of the same ranking (at least 1 when
            # val_fraction > 0, leaving at least 1 train instance), so the test pool is the same with or without it.
            n_test = min(max(int(round(config.test_fraction * n)), 1), n - 1)
            n_val = 0 if config.val_fraction == 0 else min(max(int(round(config.val_fraction * n)), 1), n - 1 - n_test)
            split_keys = object_class.instance_keys[:n] if object_class.instance_keys is not None else range(n)
            keys = np.array([_stable_unit("reachfcn/corpus/split", config.seed, name, k) for k in split_keys])
            pool = np.full(n, "train", dtype=object)
            ranked = np.argsort(keys, kind="stable")
            pool[ranked[:n_test]] = "test"
            pool[ranked[n_test:n_test + n_val]] = "val"
            for split in SPLITS:
                self._by_split[split][name] = []
            for i in range(n):
                instance = CorpusInstance(f"{name}_{i:0{width}d}", name, i, str(pool[i]))
                self._by_split[instance.split][name].append(instance)
                self._by_id[instance.id] = instance
        self._arrays: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    @classmethod
    def from_config(cls, cfg: dict) -> "Corpus":
        return cls(CorpusConfig.from_dict(cfg))

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def class_names(self) -> list[str]:
        return list(self.classes)

    @property
    def has_val_pool(self) -> bool:
        """Whether validation scenes have objects of their own: corpus.val_fraction > 0 and every class has
        at least one val instance (a class of 2 instances has none: its instances go to train and test)."""
        return all(self._by_split["val"][name] for name in self.classes)

    def _check_split(self, split: str) -> None:
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")

    def instances(self, split: str, cls: str | None = None) -> list[CorpusInstance]:
        """The split's instances, class by class in config order (or of one class)."""
        self._check_split(split)
        if cls is not None:
            if cls not in self.classes:
                raise ValueError(f"unknown class {cls!r}; corpus classes: {self.class_names}")
            return list(self._by_split[split][cls])
        return [inst for name in self.classes for inst in self._by_split[split][name]]

    def instance(self, instance_id: str) -> CorpusInstance:
        if instance_id not in self._by_id:
            raise ValueError(f"unknown instance id {instance_id!r} in corpus {self.name!r}")
        return self._by_id[instance_id]

    def _resolve(self, instance: CorpusInstance | str) -> CorpusInstance:
        return self.instance(instance if isinstance(instance, str) else instance.id)

    def mesh_arrays(self, instance: CorpusInstance | str) -> tuple[np.ndarray, np.ndarray]:
        """(vertices float32 [V, 3], faces int32 [F, 3]) in the object frame; cached and read-only."""
        inst = self._resolve(instance)
        if inst.id not in self._arrays:
            vertices, faces = self.classes[inst.cls].arrays(inst.id)
            vertices = np.array(vertices, dtype=np.float32)
            faces = np.array(faces, dtype=np.int32)
            vertices.flags.writeable = False
            faces.flags.writeable = False
            self._arrays[inst.id] = (vertices, faces)
        return self._arrays[inst.id]

    def mesh(self, instance: CorpusInstance | str) -> trimesh.Trimesh:
        """A fresh Trimesh (safe to mutate) of the cached arrays; vertices are float32 values."""
        inst = self._resolve(instance)
        vertices, faces = self.mesh_arrays(inst)
        return trimesh.Trimesh(vertices.astype(np.float64), faces.copy(), process=False,
                               metadata={"name": inst.id, "class": inst.cls})

    def sample(self, split: str, n: int, rng: np.random.Generator) -> list[CorpusInstance]:
        """n instances with replacement: a uniform class, then a uniform instance of it in the split."""
        self._check_split(split)
        if n < 0:
            raise ValueError(f"sample size must be >= 0, got {n}")
        names = self.class_names
        class_index = rng.integers(len(names), size=n)
        unit = rng.random(n)  # batched draw; scaled per class below
        out = []
        for c, u in zip(class_index, unit):
            pool = self._by_split[split][names[c]]
            if not pool:
                raise ValueError(f"corpus {self.name!r}: class {names[c]!r} has no {split!r} instances "
                                 f"(corpus.instances_per_class / corpus.val_fraction / corpus.test_fraction)")
            out.append(pool[min(int(u * len(pool)), len(pool) - 1)])
        return out
