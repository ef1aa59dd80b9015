"""The `tabletop` environment: a table beside the robot, objects standing upright on it.

World: z up; the robot base is at the origin facing +x. The table is a box with its top surface at
z = table.top_z over table.x_range x table.y_range, table.thickness thick. Config (the Hydra
`environment` subtree):
    {"name": "tabletop",
     "table": {"x_range": [0.25, 1.05], "y_range": [-0.5, 0.5], "top_z": 0.0, "thickness": 0.05},
     "placement": {"x_range": [0.3, 0.8], "y_range": [-0.3, 0.3]},
     "workspace": {"center": [0.0, 0.0, 0.333], "radius": 0.8},
     "clearance": 0.005, "max_attempts": 200}
`placement` bounds the objects' origins (their vertical axes) and must lie on the table; every
object's whole footprint must also lie on the table. `clearance` (metres, >= 0) is the smallest gap
kept between objects; `max_attempts` bounds the tries per object.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import trimesh

from components.corpus import Corpus
from components.world.environment import check_environment_dict, check_n_objects, placement_settings, register_environment, sample_scene, scene_seed
from components.world.placement import PlacedObject, Rect, Workspace, place_upright
from components.world.scene import SceneGeometry, SceneObject

__all__ = ["TableConfig", "TabletopConfig", "Tabletop", "sample_scene", "scene_seed", "box_arrays"]


@dataclass(frozen=True)
class TableConfig:
    top: Rect
    top_z: float
    thickness: float

    @classmethod
    def from_dict(cls, d: dict, key: str = "environment.table") -> "TableConfig":
        if not isinstance(d, Mapping):
            raise ValueError(f"{key} must be a mapping, got {d!r}")
        top = Rect.from_dict(d, key)
        if top.x_range[0] == top.x_range[1] or top.y_range[0] == top.y_range[1]:
            raise ValueError(f"{key}: the table top must have a positive area, got x {top.x_range}, y {top.y_range}")
        thickness = float(d.get("thickness", 0.05))
        if not thickness > 0:
            raise ValueError(f"{key}.thickness must be positive, got {d.get('thickness')!r}")
        return cls(top, float(d.get("top_z", 0.0)), thickness)


@dataclass(frozen=True)
class TabletopConfig:
    table: TableConfig
    placement: Rect
    workspace: Workspace
    clearance: float
    max_attempts: int
    name: str = "tabletop"

    @classmethod
    def from_dict(cls, d: dict) -> "TabletopConfig":
        d = check_environment_dict(d, "tabletop", ("table", "placement", "workspace"))
        table = TableConfig.from_dict(d["table"])
        placement = Rect.from_dict(d["placement"], "environment.placement")
        if not table.top.contains_rect(placement):
            raise ValueError(f"environment.placement (x {placement.x_range}, y {placement.y_range}) must lie on "
                             f"the table top (x {table.top.x_range}, y {table.top.y_range})")
        workspace = Workspace.from_dict(d["workspace"], "environment.workspace")
        clearance, max_attempts = placement_settings(d, default_attempts=200)
        return cls(table, placement, workspace, clearance, max_attempts)


def box_arrays(x_range, y_range, z_range) -> tuple[np.ndarray, np.ndarray]:
    """Closed axis-aligned box (vertices float32 [8, 3], faces int32 [12, 3], outward winding)."""
    lo = np.array([x_range[0], y_range[0], z_range[0]], dtype=np.float64)
    hi = np.array([x_range[1], y_range[1], z_range[1]], dtype=np.float64)
    box = trimesh.creation.box(extents=hi - lo, transform=trimesh.transformations.translation_matrix((lo + hi) / 2))
    vertices = np.asarray(box.vertices)
    # Snap to the exact bounds: the centre +- half-extent round trip can be off by an ulp.
    vertices = np.where(vertices < (lo + hi) / 2, lo, hi)
    return vertices.astype(np.float32), np.asarray(box.faces, dtype=np.int32)


class Tabletop:
    name = "tabletop"

    def __init__(self, config: TabletopConfig):
        self.config = config

    @classmethod
    def from_dict(cls, d: dict) -> "Tabletop":
        return cls(TabletopConfig.from_dict(d))

    def obstacle_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        table = self.config.table
        return box_arrays(table.top.x_range, table.top.y_range, (table.top_z - table.thickness, table.top_z))

    def sample_scene(self, corpus: Corpus, n_objects: int, split: str, rng: np.random.Generator) -> SceneGeometry:
        n_objects = check_n_objects(n_objects)
        cfg = self.config
        instances = corpus.sample(split, n_objects, rng)
        objects = [PlacedObject(*corpus.mesh_arrays(inst)) for inst in instances]
        # The table itself is not checked with fcl: every object's bottom lies exactly on its top
        # (that contact is intended) and its footprint is kept inside the top.
        place_upright(objects, support_z=cfg.table.top_z, sample_region=cfg.placement,
                      footprint_region=cfg.table.top, workspace=cfg.workspace, clearance=cfg.clearance,
                      max_attempts=cfg.max_attempts, rng=rng, obstacle=None,
                      what=f"environment {self.name!r} (split {split!r})")
        obstacle_vertices, obstacle_faces = self.obstacle_arrays()
        scene_objects = [SceneObject(id=inst.id, cls=inst.cls, split=inst.split,
                                     vertices=np.array(obj.vertices, dtype=np.float32),
                                     faces=np.array(obj.faces, dtype=np.int32),
                                     world_from_object=obj.world_from_object)
                         for inst, obj in zip(instances, objects)]
        return SceneGeometry(environment=self.name, objects=scene_objects,
                             obstacle_vertices=obstacle_vertices, obstacle_faces=obstacle_faces)


register_environment("tabletop", Tabletop.from_dict)
