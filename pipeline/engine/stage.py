"""Stage declarations: a stage is a pure function (params, inputs) -> StageOutput, registered in an
application's `Registry` with its name, code version, the config paths it reads and the names of the
artifacts it consumes. Per-item stages run once per item of the run (what an item is, the application
says, e.g. pipeline/layout.py); aggregate stages run once and collect per-item artifacts."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np


@dataclass
class StageOutput:
    """What a stage returns: arrays by path inside the artifact group (e.g. "meshes/0/vertices") and attrs."""

    arrays: dict[str, np.ndarray]
    attrs: dict[str, Any] = field(default_factory=dict)
    # dimension names by array path (xarray reads them); arrays without get "<leaf>_dim<i>"
    dims: dict[str, tuple[str, ...]] = field(default_factory=dict)


class ArtifactView(Mapping):
    """Read access to a finished artifact, the only way a stage sees its inputs."""

    def __init__(self, stage: str, key: str, attrs: dict, loader: Callable[[str], np.ndarray], names: list[str]):
        self.stage, self.key, self.attrs = stage, key, attrs
        self._loader, self._names, self._cache = loader, names, {}

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._cache:
            if name not in self._names:
                raise KeyError(f"artifact {self.stage}/{self.key} has no array {name!r}")
            self._cache[name] = self._loader(name)
        return self._cache[name]

    def release(self, *names: str) -> None:
        """Forget loaded arrays (all without names); a later read loads them again. For a stage that copies
        many inputs into one array of its own and would otherwise hold every input twice."""
        for name in names or list(self._cache):
            self._cache.pop(name, None)

    def __iter__(self):
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


@dataclass(frozen=True)
class Stage:
    name: str
    version: str
    reads: tuple[str, ...]  # dotted config paths whose resolved values form the stage's params
    inputs: tuple[str, ...]  # names of the input artifacts (the graph binds them to keys)
    fn: Callable[[dict, dict[str, ArtifactView], "RunContext"], StageOutput]
    per_item: bool = True  # once per item of the run; False: once per run (an aggregate)
    # (input name, predicate on the stage's params): inputs present only where the predicate holds, so
    # that e.g. one planner can read an artifact the others do not depend on (per-item stages only).
    optional_inputs: tuple[tuple[str, Callable[[dict], bool]], ...] = ()
    # modules the stage function imports lazily: imported once per worker before any task runs, so that
    # import time is not counted in (and does not skew) the first task's seconds
    imports: tuple[str, ...] = ()
    # per-item stages: the item groups it runs for (None: every item), e.g. a measurement that only
    # evaluation needs runs for the items of the evaluation groups alone
    groups: tuple[str, ...] | None = None
    # gets RunContext.work_dir: a folder kept for the task's key until its artifact is written
    resumable: bool = False
    # dimension names: (fnmatch pattern of an array path, names), the first match wins
    dims: tuple[tuple[str, tuple[str, ...]], ...] = ()
    # params -> the params that change the output (the key and the stage function see these): for a stage
    # whose reads depend on a choice inside them (a planner that does not use the collision checker)
    key_params: Callable[[dict], dict] | None = None
    # per-item stages: a predicate on the params read (before key_params) saying whether the stage runs at all
    # for this config (None: always), e.g. a model's own per-scene input that other models do not read
    runs_when: Callable[[dict], bool] | None = None

    def dimension_names(self, arrays) -> dict[str, tuple[str, ...]]:
        """The declared dimension names of each array whose rank they fit."""
        from fnmatch import fnmatchcase

        out = {}
        for name, array in arrays.items():
            for pattern, names in self.dims:
                if fnmatchcase(name, pattern):
                    if len(names) == np.ndim(array):
                        out[name] = tuple(names)
                    break
        return out

    def active_inputs(self, params: dict) -> tuple[str, ...]:
        """The inputs of a task with these params: the declared ones, then the optional ones that apply."""
        return self.inputs + tuple(name for name, applies in self.optional_inputs if applies(params))


@dataclass(frozen=True)
class RunContext:
    """Run-time facts that never enter a key: where logs go, which device and how many threads."""

    device: str = "cpu"
    num_threads: int = 1
    log_dir: str | None = None
    # A folder that outlives a killed run, kept for this task's key until its artifact is written: work a
    # stage may resume from (training checkpoints). None where the store cannot keep one.
    work_dir: str | None = None


class Registry:
    """An application's stages, by name, in registration order (the order of the per-item stages is their
    DAG order unless optional inputs say otherwise). The engine reaches it in worker processes through its
    import path (`Runtime.registry`, "module:attribute"); `thread_hook(n)`, when the application sets one,
    is called before each task with the task's thread count (e.g. to set a numerical library's)."""

    def __init__(self, thread_hook: Callable[[int], None] | None = None):
        self._stages: dict[str, Stage] = {}
        self.thread_hook = thread_hook

    # a read-only mapping of name -> Stage
    def __getitem__(self, name: str) -> Stage:
        return self._stages[name]

    def __contains__(self, name: object) -> bool:
        return name in self._stages

    def __iter__(self):
        return iter(self._stages)

    def __len__(self) -> int:
        return len(self._stages)

    def values(self):
        return self._stages.values()

    def items(self):
        return self._stages.items()

    def register(self, name: str, version: str, reads: tuple[str, ...], inputs: tuple[str, ...] = (),
                 per_item: bool = True, optional_inputs: dict[str, Callable[[dict], bool]] | None = None,
                 imports: tuple[str, ...] = (), groups: tuple[str, ...] | None = None, resumable: bool = False,
                 dims: dict[str, tuple[str, ...]] | None = None, key_params: Callable[[dict], dict] | None = None,
                 runs_when: Callable[[dict], bool] | None = None):
        """Decorator: declare `fn(params, inputs, context) -> StageOutput` as a stage.

        Per-item stages name other per-item stages as inputs (of the same item). Aggregate stages
        (per_item=False) name `"<stage>@<group>"` for the artifacts of a per-item stage over one group of
        items, or another aggregate stage. `optional_inputs` {name: predicate(params) -> bool}: an input that a
        task has only where the predicate holds for its params; it then enters the task's key like any input
        (a setting that is off leaves the key alone), and a per-item stage's may name a stage registered later
        (tasks are ordered by their dependencies). `imports`: modules the function imports lazily, preloaded by every worker before its
        first task (see `preload`). `groups` (per-item stages): the item groups the stage runs for; None
        runs it for every item. `resumable`: the task gets a work folder (RunContext.work_dir) that survives
        a killed run and goes once its artifact is written. `dims`: {array path pattern (fnmatch): dimension
        names}, stored with the arrays so that xarray opens the artifact (arrays matching no pattern get
        generic names). `key_params`: cuts the params read to those that change the output, so that a
        setting the stage does not use for this choice leaves its key alone. `runs_when` (per-item stages): a
        predicate on the params read, before key_params; where it is false the stage has no task for the item
        (and a stage that reads it must read it through an optional input with the same predicate)."""

        def wrap(fn):
            if name in self._stages:
                raise ValueError(f"stage {name!r} registered twice")
            if (groups is not None or runs_when is not None) and not per_item:
                raise ValueError(f"stage {name!r}: groups and runs_when are for per-item stages")
            self._stages[name] = Stage(name, version, tuple(reads), tuple(inputs), fn, per_item,
                                       tuple((optional_inputs or {}).items()), tuple(imports),
                                       None if groups is None else tuple(groups), bool(resumable),
                                       tuple((pattern, tuple(names)) for pattern, names in (dims or {}).items()),
                                       key_params, runs_when)
            return fn

        return wrap

    def preload(self, stage_names) -> float:
        """Import the modules the named stages declared (once per process); returns the seconds it took."""
        import importlib
        import time

        started = time.perf_counter()
        for module in dict.fromkeys(m for name in stage_names for m in self._stages[name].imports):
            importlib.import_module(module)
        return time.perf_counter() - started


_LOADED: dict[str, Registry] = {}


def load_registry(reference: str) -> Registry:
    """The Registry at "module:attribute" (imported once per process)."""
    if reference not in _LOADED:
        import importlib

        module, _, attribute = reference.partition(":")
        if not module or not attribute:
            raise ValueError(f"registry reference {reference!r} must be 'module:attribute'")
        registry = getattr(importlib.import_module(module), attribute)
        if not isinstance(registry, Registry):
            raise TypeError(f"{reference} is a {type(registry).__name__}, not a Registry")
        _LOADED[reference] = registry
    return _LOADED[reference]


def select(config: dict, path: str) -> Any:
    """The value at a dotted path of a plain config; a missing path names itself."""
    node: Any = config
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            raise KeyError(f"config key {path!r} is missing")
        node = node[part]
    return node
