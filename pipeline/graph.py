"""From a resolved config to the task list: one task per (per-scene stage, scene), plus the aggregates.

Keys are computed here, before anything runs, from params and input keys alone."""
from __future__ import annotations

from dataclasses import dataclass, field

from pipeline.keys import content_key
from pipeline.stage import STAGES, Stage, select

SPLITS = ("train", "test")
# Roles of scenes: validation scenes belong to the train split (indices after the training scenes, so they
# never overlap a training scene of the same run) but draw their objects from the corpus's own val pool.
ROLES = ("train", "val", "test")


@dataclass(frozen=True)
class Task:
    stage: str
    key: str
    params: dict = field(hash=False, compare=False)
    inputs: dict = field(hash=False, compare=False)  # input name -> (stage, key)
    split: str | None = None
    scene: int | None = None
    environment: str | None = None  # the scene's environment name (a mixed dataset has several)
    role: str | None = None  # "train" | "val" | "test" for per-scene tasks

    @property
    def id(self) -> str:
        return f"{self.stage}-{self.key}"


def stage_params(stage: Stage, config: dict) -> dict:
    params = {path: select(config, path) for path in stage.reads}
    return stage.key_params(params) if stage.key_params is not None else params


def scene_counts(config: dict) -> dict[str, int]:
    """Scenes per role and environment part."""
    scene = select(config, "scene")
    return {"train": int(scene["n_train"]), "val": int(scene.get("n_val") or 0), "test": int(scene["n_test"])}


@dataclass(frozen=True)
class SceneSlot:
    """One scene of the dataset: its split, its index within its environment, its position in the split."""

    split: str
    index: int
    position: int
    environment: dict = field(hash=False, compare=False)
    role: str = "train"


def scene_slots(config: dict) -> list[SceneSlot]:
    """Scenes per split. A mixed environment (`environment.parts`) is the union of its parts' scene sets,
    each part's scenes keyed exactly as in a single-environment run, so they are shared, not recomputed."""
    counts = scene_counts(config)
    environment = select(config, "environment")
    parts = environment.get("parts") if isinstance(environment, dict) else None
    part_configs = [parts[name] for name in parts] if parts else [environment]
    slots = []
    position = {split: 0 for split in SPLITS}
    for role in ROLES:
        split = "test" if role == "test" else "train"
        first = counts["train"] if role == "val" else 0
        for part in part_configs:
            for index in range(first, first + counts[role]):
                slots.append(SceneSlot(split, index, position[split], part, role))
                position[split] += 1
    return slots


def per_scene_order(stages: list[Stage]) -> list[Stage]:
    """Per-scene stages in registration order, except that a stage comes after every stage it may read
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


def build_tasks(config: dict) -> list[Task]:
    """Tasks in a topological order (inputs before the tasks that read them)."""
    per_scene = per_scene_order([s for s in STAGES.values() if s.per_scene])
    aggregates = [s for s in STAGES.values() if not s.per_scene]
    tasks: list[Task] = []
    by_scene: dict[tuple[str, str, int], Task] = {}
    slots = scene_slots(config)
    for slot in slots:
        slot_config = {**config, "environment": slot.environment}
        for stage in per_scene:  # a topological order (registration order unless optional inputs say otherwise)
            if stage.roles is not None and slot.role not in stage.roles:
                continue
            params = stage_params(stage, slot_config)
            if not stage.inputs:  # a root stage: the scene's identity is part of its params
                params = {**params, "split": slot.split, "index": slot.index, "role": slot.role}
            inputs = {}
            for name in stage.active_inputs(params):
                if (name, slot.split, slot.position) not in by_scene:
                    raise ValueError(f"stage {stage.name!r} reads {name!r}, which is not registered before it")
                dep = by_scene[(name, slot.split, slot.position)]
                inputs[name] = (dep.stage, dep.key)
            key = content_key(stage.name, stage.version, params, {n: k for n, (_, k) in inputs.items()})
            task = Task(stage.name, key, params, inputs, slot.split, slot.position, slot.environment.get("name"),
                        slot.role)
            by_scene[(stage.name, slot.split, slot.position)] = task
            tasks.append(task)
    by_role = {role: [s for s in slots if s.role == role] for role in ROLES}
    by_aggregate: dict[str, Task] = {}
    for stage in aggregates:
        params = stage_params(stage, config)
        inputs = {}
        for name in stage.inputs:
            if "@" in name:
                source, role = name.split("@")
                for slot in by_role[role]:
                    if (source, slot.split, slot.position) not in by_scene:
                        raise ValueError(f"stage {stage.name!r} reads {name!r}, but {source!r} does not run for "
                                         f"{role} scenes")
                    dep = by_scene[(source, slot.split, slot.position)]
                    inputs[f"{source}@{role}/{slot.position:05d}"] = (dep.stage, dep.key)
            else:
                dep = by_aggregate[name]
                inputs[name] = (dep.stage, dep.key)
        key = content_key(stage.name, stage.version, params, {n: k for n, (_, k) in inputs.items()})
        task = Task(stage.name, key, params, inputs)
        by_aggregate[stage.name] = task
        tasks.append(task)
    return tasks
