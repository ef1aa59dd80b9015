"""The run's items: one per scene. Scenes come in two splits (train, test) and three roles (train, val, test),
each a group the aggregate stages collect (`encode@train`, `encode@val`, ...); a mixed environment
(`environment.parts`) is the union of its parts' scene sets. The engine (pipeline/engine) knows none of this.

Keys are computed by the engine's build_tasks, before anything runs, from params and input keys alone."""
from __future__ import annotations

from dataclasses import dataclass, field

from pipeline.engine.graph import Item, Task
from pipeline.engine.graph import build_tasks as build_engine_tasks
from pipeline.engine.stage import select

SPLITS = ("train", "test")
# Roles of scenes: validation scenes belong to the train split (indices after the training scenes, so they
# never overlap a training scene of the same run) but draw their objects from the corpus's own val pool.
ROLES = ("train", "val", "test")
# every manifest row names these (null for the aggregates): docs/data_format.md, the run manifest
TASK_LABELS = ("split", "scene", "environment", "role")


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

    def item(self) -> Item:
        """The engine's view: addressed by (split, position), collected by role."""
        return Item(address=(self.split, self.position), group=self.role, position=self.position,
                    config={"environment": self.environment},
                    identity={"split": self.split, "index": self.index, "role": self.role},
                    labels={"split": self.split, "scene": self.position, "environment": self.environment.get("name"),
                            "role": self.role},
                    artifact_attrs={"split": self.split, "scene_index": self.position},
                    name=f"{self.split} scene {self.position}")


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


def build_tasks(config: dict) -> list[Task]:
    """The run's tasks (the application's stages over its scenes), in a topological order."""
    from pipeline.stages import REGISTRY

    return build_engine_tasks(REGISTRY, config, [slot.item() for slot in scene_slots(config)],
                              aggregate_labels={name: None for name in TASK_LABELS})
