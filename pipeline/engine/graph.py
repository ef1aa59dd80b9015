"""From a resolved config and the run's items to the task list: one task per (per-item stage, item), plus
the aggregates. What an item is the application says; here it is an address, a
group, a position in its group's collections, a config overlay and labels.

Keys are computed here, before anything runs, from params and input keys alone."""
from __future__ import annotations

from dataclasses import dataclass, field

from pipeline.engine.keys import content_key
from pipeline.engine.stage import Registry, Stage, select


@dataclass(frozen=True)
class Task:
    stage: str
    key: str
    params: dict = field(hash=False, compare=False)
    inputs: dict = field(hash=False, compare=False)  # input name -> (stage, key)
    labels: dict = field(default_factory=dict, hash=False, compare=False)  # copied into the task's record
    artifact_attrs: dict = field(default_factory=dict, hash=False, compare=False)  # written into its artifact
    item: str | None = None  # the item's name in messages; None for aggregates

    @property
    def id(self) -> str:
        return f"{self.stage}-{self.key}"


@dataclass(frozen=True)
class Item:
    """One thing the per-item stages run for.

    address: unique among the run's items (the tasks of one item find each other by it). group: what an
    aggregate input "<stage>@<group>" collects and what a stage's `groups` select. position: the item's
    place in those collections (input names "<stage>@<group>/<position:05d>"). config: merged over the run's
    config for this item's stages. identity: params of the item's root stages (those without inputs), which
    make their artifacts the item's own. labels / artifact_attrs: copied into the task records / artifacts.
    name: how messages name the item."""

    address: tuple
    group: str
    position: int
    config: dict = field(default_factory=dict, hash=False, compare=False)
    identity: dict = field(default_factory=dict, hash=False, compare=False)
    labels: dict = field(default_factory=dict, hash=False, compare=False)
    artifact_attrs: dict = field(default_factory=dict, hash=False, compare=False)
    name: str = ""


def stage_params(stage: Stage, config: dict) -> dict:
    params = {path: select(config, path) for path in stage.reads}
    return stage.key_params(params) if stage.key_params is not None else params


def per_item_order(stages: list[Stage]) -> list[Stage]:
    """Per-item stages in registration order, except that a stage comes after every stage it may read
    (declared or optional inputs): a stable topological order. Without optional inputs naming later
    stages this is the registration order itself."""
    names = {s.name for s in stages}
    order, placed, pending = [], set(), list(stages)
    while pending:
        ready = [s for s in pending if (set(s.inputs) | {n for n, _ in s.optional_inputs}) & names <= placed]
        stage = ready[0] if ready else pending[0]  # none ready: a missing input, which build_tasks names
        order.append(stage)
        placed.add(stage.name)
        pending.remove(stage)
    return order


def build_tasks(registry: Registry, config: dict, items: list[Item], aggregate_labels: dict | None = None) -> list[Task]:
    """Tasks in a topological order (inputs before the tasks that read them). `aggregate_labels`: the labels
    of the aggregate tasks' records (e.g. the item labels' keys, each None)."""
    per_item = per_item_order([s for s in registry.values() if s.per_item])
    aggregates = [s for s in registry.values() if not s.per_item]
    tasks: list[Task] = []
    by_item: dict[tuple, Task] = {}  # (stage, item address) -> task
    for item in items:
        item_config = {**config, **item.config}
        for stage in per_item:  # a topological order (registration order unless optional inputs say otherwise)
            if stage.groups is not None and item.group not in stage.groups:
                continue
            if stage.runs_when is not None and not stage.runs_when({path: select(item_config, path) for path in stage.reads}):
                continue
            params = stage_params(stage, item_config)
            if not stage.inputs:  # a root stage: the item's identity is part of its params
                params = {**params, **item.identity}
            inputs = {}
            for name in stage.active_inputs(params):
                if (name, item.address) not in by_item:
                    raise ValueError(f"stage {stage.name!r} reads {name!r}, which is not registered before it")
                dep = by_item[(name, item.address)]
                inputs[name] = (dep.stage, dep.key)
            key = content_key(stage.name, stage.version, params, {n: k for n, (_, k) in inputs.items()})
            task = Task(stage.name, key, params, inputs, dict(item.labels), dict(item.artifact_attrs), item.name or None)
            by_item[(stage.name, item.address)] = task
            tasks.append(task)
    by_group: dict[str, list[Item]] = {}
    for item in items:
        by_group.setdefault(item.group, []).append(item)
    by_aggregate: dict[str, Task] = {}
    for stage in aggregates:
        params = stage_params(stage, config)
        inputs = {}
        for name in stage.active_inputs(params):
            if "@" in name:
                source, group = name.split("@")
                for item in by_group.get(group, []):
                    if (source, item.address) not in by_item:
                        raise ValueError(f"stage {stage.name!r} reads {name!r}, but {source!r} does not run for "
                                         f"the {group} items")
                    dep = by_item[(source, item.address)]
                    inputs[f"{source}@{group}/{item.position:05d}"] = (dep.stage, dep.key)
            else:
                dep = by_aggregate[name]
                inputs[name] = (dep.stage, dep.key)
        key = content_key(stage.name, stage.version, params, {n: k for n, (_, k) in inputs.items()})
        task = Task(stage.name, key, params, inputs, dict(aggregate_labels or {}))
        by_aggregate[stage.name] = task
        tasks.append(task)
    return tasks


def upstream_of(tasks: list[Task], stages: set[str]) -> list[Task]:
    """The tasks of `stages` and every task they read, directly or not, in the list's order: a run cut
    short at those stages (e.g. the labels without training)."""
    by_id = {(t.stage, t.key): t for t in tasks}
    keep = {(t.stage, t.key) for t in tasks if t.stage in stages}
    frontier = list(keep)
    while frontier:
        for dep in by_id[frontier.pop()].inputs.values():
            if dep not in keep:
                keep.add(dep)
                frontier.append(dep)
    return [t for t in tasks if (t.stage, t.key) in keep]
