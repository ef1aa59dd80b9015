"""The `box` environment: an open box standing on the table, objects standing upright on its floor.

World: z up; the robot base at the origin facing +x; the camera (conf/camera/default.yaml) at
(1.35, 0, 0.75) looks back at the robot. The box's outer footprint is box.x_range x box.y_range on the
table top; it has a floor (floor_thickness, its bottom on the table top), two side walls (at -y and
+y, wall_height above the table top) and a back wall (+x, the side away from the robot and towards the
camera, back_wall_height). It is open on the top and on the front (-x, the side facing the robot).
The back wall is kept low so the camera sees over it into the box: with the default geometry the
camera sees about 88% of the floor (the strip just behind the back wall is hidden; tested by ray
casting in tests/components/world/test_world_box.py). All walls are wall_thickness thick.
Config (the Hydra `environment` subtree):
    {"name": "box",
     "table": {"x_range": [0.25, 1.05], "y_range": [-0.5, 0.5], "top_z": 0.0, "thickness": 0.05},
     "box": {"x_range": [0.33, 0.69], "y_range": [-0.24, 0.24], "floor_thickness": 0.01,
             "wall_thickness": 0.01, "wall_height": 0.10, "back_wall_height": 0.05},
     "workspace": {"center": [0.0, 0.0, 0.333], "radius": 0.8},
     "clearance": 0.005, "max_attempts": 300, "restarts": 10}
Objects stand on the floor's top (z = top_z + floor_thickness) with their whole footprint inside the
interior (the floor minus the walls, shrunk by `clearance`), keep `clearance` from the walls (FCL
distance) and from each other; when an object finds no pose, placement starts over (`restarts` times)
before it fails with a RuntimeError naming the environment and the counts. The obstacle mesh is the union of table, floor and walls: one closed
manifold (manifold3d), world frame.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import manifold3d
import numpy as np

from components.corpus import Corpus
from components.world.environment import check_environment_dict, check_n_objects, integer_setting, placement_settings, register_environment
from components.world.placement import PlacedObject, Rect, Workspace, fcl_mesh_object, place_upright
from components.world.scene import SceneGeometry, SceneObject
from components.world.tabletop import TableConfig, box_arrays


def _positive(d: dict, name: str, default: float, key: str) -> float:
    value = d.get(name, default)
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{key}.{name} must be a positive number, got {value!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{key}.{name} must be a positive number, got {d.get(name)!r}")
    return value


@dataclass(frozen=True)
class BoxGeometry:
    outer: Rect  # outer footprint on the table top
    floor_thickness: float
    wall_thickness: float
    wall_height: float  # side walls, above the table top
    back_wall_height: float  # +x wall, above the table top

    @classmethod
    def from_dict(cls, d: dict, key: str = "environment.box") -> "BoxGeometry":
        if not isinstance(d, Mapping):
            raise ValueError(f"{key} must be a mapping, got {d!r}")
        outer = Rect.from_dict(d, key)
        floor = _positive(d, "floor_thickness", 0.01, key)
        wall = _positive(d, "wall_thickness", 0.01, key)
        height = _positive(d, "wall_height", 0.10, key)
        back = _positive(d, "back_wall_height", 0.05, key)
        for name, value in (("wall_height", height), ("back_wall_height", back)):
            if value <= floor:
                raise ValueError(f"{key}.{name}={value} must exceed floor_thickness={floor}")
        if outer.x_range[1] - outer.x_range[0] <= 2 * wall or outer.y_range[1] - outer.y_range[0] <= 3 * wall:
            raise ValueError(f"{key}: the box (x {outer.x_range}, y {outer.y_range}) is too small for "
                             f"wall_thickness={wall}")
        return cls(outer, floor, wall, height, back)

    def interior(self) -> Rect:
        """The floor's free top: between the side walls, from the open front to the back wall."""
        (x0, x1), (y0, y1), t = self.outer.x_range, self.outer.y_range, self.wall_thickness
        return Rect((x0, x1 - t), (y0 + t, y1 - t))

    def parts(self, top_z: float) -> dict[str, tuple[tuple, tuple, tuple]]:
        """Name -> (x_range, y_range, z_range) of the floor and the three walls."""
        (x0, x1), (y0, y1), t = self.outer.x_range, self.outer.y_range, self.wall_thickness
        return {"floor": ((x0, x1), (y0, y1), (top_z, top_z + self.floor_thickness)),
                "left_wall": ((x0, x1), (y0, y0 + t), (top_z, top_z + self.wall_height)),
                "right_wall": ((x0, x1), (y1 - t, y1), (top_z, top_z + self.wall_height)),
                "back_wall": ((x1 - t, x1), (y0, y1), (top_z, top_z + self.back_wall_height))}


@dataclass(frozen=True)
class BoxConfig:
    table: TableConfig
    box: BoxGeometry
    workspace: Workspace
    clearance: float
    max_attempts: int
    restarts: int
    name: str = "box"

    @classmethod
    def from_dict(cls, d: dict) -> "BoxConfig":
        d = check_environment_dict(d, "box", ("table", "box", "workspace"))
        table = TableConfig.from_dict(d["table"])
        box = BoxGeometry.from_dict(d["box"])
        if not table.top.contains_rect(box.outer):
            raise ValueError(f"environment.box (x {box.outer.x_range}, y {box.outer.y_range}) must stand on the "
                             f"table top (x {table.top.x_range}, y {table.top.y_range})")
        workspace = Workspace.from_dict(d["workspace"], "environment.workspace")
        clearance, max_attempts = placement_settings(d, default_attempts=300)
        restarts = integer_setting(d, "restarts", 10, 0)
        return cls(table, box, workspace, clearance, max_attempts, restarts)


def _union_arrays(ranges: list[tuple]) -> tuple[np.ndarray, np.ndarray]:
    """Boolean union of axis-aligned boxes: one closed manifold (vertices float32, faces int32)."""
    solids = []
    for x, y, z in ranges:
        lo = np.array([x[0], y[0], z[0]], dtype=np.float64)
        hi = np.array([x[1], y[1], z[1]], dtype=np.float64)
        solids.append(manifold3d.Manifold.cube(tuple(hi - lo)).translate(tuple(lo)))
    mesh = manifold3d.Manifold.batch_boolean(solids, manifold3d.OpType.Add).to_mesh()
    return (np.asarray(mesh.vert_properties, dtype=np.float32)[:, :3].copy(),
            np.asarray(mesh.tri_verts, dtype=np.int32).copy())


class Box:
    name = "box"

    def __init__(self, config: BoxConfig):
        self.config = config

    @classmethod
    def from_dict(cls, d: dict) -> "Box":
        return cls(BoxConfig.from_dict(d))

    @property
    def support_z(self) -> float:
        return self.config.table.top_z + self.config.box.floor_thickness

    def wall_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        parts = self.config.box.parts(self.config.table.top_z)
        return _union_arrays([parts[k] for k in ("left_wall", "right_wall", "back_wall")])

    def obstacle_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        table = self.config.table
        table_range = (table.top.x_range, table.top.y_range, (table.top_z - table.thickness, table.top_z))
        return _union_arrays([table_range, *self.config.box.parts(table.top_z).values()])

    def sample_scene(self, corpus: Corpus, n_objects: int, split: str, rng: np.random.Generator) -> SceneGeometry:
        n_objects = check_n_objects(n_objects)
        cfg = self.config
        instances = corpus.sample(split, n_objects, rng)
        objects = [PlacedObject(*corpus.mesh_arrays(inst)) for inst in instances]
        interior = cfg.box.interior()
        c = cfg.clearance
        footprint = Rect((interior.x_range[0], interior.x_range[1] - c), (interior.y_range[0] + c, interior.y_range[1] - c))
        # The floor is not checked with fcl (every bottom lies exactly on it, as intended); the walls are.
        walls = fcl_mesh_object(*self.wall_arrays())
        place_upright(objects, support_z=self.support_z, sample_region=footprint, footprint_region=footprint,
                      workspace=cfg.workspace, clearance=c, max_attempts=cfg.max_attempts, rng=rng, obstacle=walls,
                      what=f"environment {self.name!r} (split {split!r})", restarts=cfg.restarts)
        obstacle_vertices, obstacle_faces = self.obstacle_arrays()
        scene_objects = [SceneObject(id=inst.id, cls=inst.cls, split=inst.split,
                                     vertices=np.array(obj.vertices, dtype=np.float32),
                                     faces=np.array(obj.faces, dtype=np.int32),
                                     world_from_object=obj.world_from_object)
                         for inst, obj in zip(instances, objects)]
        return SceneGeometry(environment=self.name, objects=scene_objects,
                             obstacle_vertices=obstacle_vertices, obstacle_faces=obstacle_faces)


__all__ = ["Box", "BoxConfig", "BoxGeometry", "box_arrays"]

register_environment("box", Box.from_dict)
