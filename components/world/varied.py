"""The `varied_tabletop` environment: a table whose height, distance and yaw change per scene, with
distractor obstacles (tall boxes, cylinders, bottles) standing between the robot and the targets.

Why: on `tabletop` the table never moves and nothing but the targets stands on it, so a proposal's
own values (pixel, normal, theta, sigma) fix ~97% of the labels. Here the depth image is the only
place that says where the table is and what blocks the arm (the camera must be rigid in the robot's
frame, e.g. conf/camera/head.yaml, so the pixel says nothing about the table either).

World: z up; the robot base at the origin facing +x. The table frame T: origin at the middle of the
table top's near edge, (near_x, 0, top_z), turned by yaw about the vertical axis; the top spans
x' in [0, table.depth] (away from the robot), y' in [-table.width / 2, table.width / 2]. Per scene,
from the scene's rng and in this order: near_x, top_z and yaw (uniform in their ranges), the corpus
objects, their placement, then the distractors. Config (the Hydra `environment` subtree):
    {"name": "varied_tabletop",
     "table": {"depth": 0.8, "width": 1.0, "thickness": 0.05, "near_x_range": [0.22, 0.38],
               "top_z_range": [-0.15, 0.15], "yaw_deg_range": [-25, 25]},
     "placement": {"x_range": [0.06, 0.5], "y_range": [-0.3, 0.3]},     # table frame
     "obstacles": {"count_range": [2, 4], "shapes": ["box", "cylinder", "bottle"],
                   "width_range": [0.04, 0.10], "height_range": [0.12, 0.30], "max_top_z": 0.45,
                   "front_share": 0.6, "front_spread_deg": 20, "gap_range": [0.01, 0.06]},
     "workspace": {"center": [0.0, 0.0, 0.333], "radius": 0.8},
     "clearance": 0.005, "max_attempts": 200, "restarts": 10}
Targets (the corpus objects, the scene's `objects`) are placed exactly as on `tabletop`, in the table
frame: origins in `placement`, footprints inside the top, a vertex inside the workspace ball, FCL
clearance between them. Then count ~ uniform integers in count_range distractors, each anchored at a
target drawn uniformly: with probability front_share it stands in front of it (on the side of the
robot, its direction within +-front_spread_deg of the line to the robot), otherwise beside it (left or
right of that line), its bounding disc gap_range away from the target's. Distractors keep `clearance`
from every target and from each other (FCL) and stand inside the top. Their tops stay below max_top_z
(world z; the Panda's fingertips are at z 0.478 in q_start, so the start is never in collision).
Distractors are part of the obstacle mesh (world frame; the table and each distractor one closed mesh,
concatenated, each distractor reaching 1 mm into the table): rendered and collision-checked, never
grasp targets.

The reference obstacle (SceneGeometry.reference_obstacle_*) is the table at the middle of each range
with no distractors: the environment a scene-blind labeller would assume.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import manifold3d
import numpy as np

from components.corpus import Corpus
from components.geometry import invert_transform, rotation_z
from components.world.environment import check_environment_dict, check_n_objects, integer_setting, placement_settings, register_environment
from components.world.placement import PlacedObject, Rect, Workspace, fcl_mesh_object, place_upright, too_close
from components.world.scene import SceneGeometry, SceneObject

SHAPES = ("box", "cylinder", "bottle")
CIRCLE_SEGMENTS = 24  # cylinders and bottles: enough for a 160x120 depth image, few triangles for FCL
SINK = 1e-3  # distractors reach this far into the table: an overlap, not a coplanar touch, for the union


def _number(d: Mapping, name: str, key: str, default=None, positive: bool = False) -> float:
    value = d.get(name, default)
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{key}.{name} must be a number, got {value!r}") from None
    if isinstance(value, bool) or not np.isfinite(number) or (positive and not number > 0):
        raise ValueError(f"{key}.{name} must be a {'positive' if positive else 'finite'} number, got {value!r}")
    return number


def _pair(d: Mapping, name: str, key: str, default=None, minimum: float | None = None) -> tuple[float, float]:
    value = d.get(name, default)
    try:
        lo, hi = (float(v) for v in value)
        if any(isinstance(v, bool) for v in value):
            raise TypeError
    except (TypeError, ValueError):
        raise ValueError(f"{key}.{name} must be a pair [min, max] of numbers, got {value!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise ValueError(f"{key}.{name} must be finite, got {value!r}")
    if lo > hi:
        raise ValueError(f"{key}.{name} must have min <= max, got {value!r}")
    if minimum is not None and lo < minimum:
        raise ValueError(f"{key}.{name} must be >= {minimum}, got {value!r}")
    return lo, hi


def _middle(pair: tuple[float, float]) -> float:
    return 0.5 * (pair[0] + pair[1])


@dataclass(frozen=True)
class VariedTableConfig:
    depth: float  # along the table frame's x' (away from the robot)
    width: float  # along y'
    thickness: float
    near_x_range: tuple[float, float]  # world x of the near edge's middle
    top_z_range: tuple[float, float]
    yaw_deg_range: tuple[float, float]

    @classmethod
    def from_dict(cls, d: Mapping, key: str = "environment.table") -> "VariedTableConfig":
        if not isinstance(d, Mapping):
            raise ValueError(f"{key} must be a mapping, got {d!r}")
        yaw = _pair(d, "yaw_deg_range", key, [0.0, 0.0])
        if not (-90.0 < yaw[0] and yaw[1] < 90.0):
            raise ValueError(f"{key}.yaw_deg_range must lie inside (-90, 90) degrees, got {d.get('yaw_deg_range')!r}")
        return cls(_number(d, "depth", key, 0.8, positive=True), _number(d, "width", key, 1.0, positive=True),
                   _number(d, "thickness", key, 0.05, positive=True), _pair(d, "near_x_range", key),
                   _pair(d, "top_z_range", key, [0.0, 0.0]), yaw)

    def top(self) -> Rect:
        """The table top in the table frame."""
        return Rect((0.0, self.depth), (-self.width / 2, self.width / 2))

    def nominal(self) -> tuple[float, float, float]:
        """(near_x, top_z, yaw radians) at the middle of each range."""
        return _middle(self.near_x_range), _middle(self.top_z_range), np.deg2rad(_middle(self.yaw_deg_range))


@dataclass(frozen=True)
class ObstaclesConfig:
    count_range: tuple[int, int]
    shapes: tuple[str, ...]
    width_range: tuple[float, float]  # box sides / cylinder and bottle diameters
    height_range: tuple[float, float]
    max_top_z: float  # world z no distractor top exceeds
    front_share: float
    front_spread_deg: float
    gap_range: tuple[float, float]  # between the bounding discs of a distractor and its anchor target

    @classmethod
    def from_dict(cls, d: Mapping, key: str = "environment.obstacles") -> "ObstaclesConfig":
        if not isinstance(d, Mapping):
            raise ValueError(f"{key} must be a mapping, got {d!r}")
        counts = d.get("count_range", [1, 3])
        if (not isinstance(counts, (list, tuple)) or len(counts) != 2
                or not all(isinstance(c, (int, np.integer)) and not isinstance(c, bool) for c in counts)):
            raise ValueError(f"{key}.count_range must be a pair [min, max] of integers, got {counts!r}")
        if counts[0] < 0 or counts[0] > counts[1]:
            raise ValueError(f"{key}.count_range must have 0 <= min <= max, got {counts!r}")
        shapes = d.get("shapes", list(SHAPES))
        if isinstance(shapes, str) or not isinstance(shapes, (list, tuple)) or not shapes or any(s not in SHAPES for s in shapes):
            raise ValueError(f"{key}.shapes must be a non-empty list of {list(SHAPES)}, got {shapes!r}")
        width = _pair(d, "width_range", key, [0.04, 0.10])
        height = _pair(d, "height_range", key, [0.12, 0.30])
        if width[0] <= 0 or height[0] <= 0:
            raise ValueError(f"{key}: width_range {list(width)} and height_range {list(height)} must be positive")
        share = _number(d, "front_share", key, 0.6)
        if not 0.0 <= share <= 1.0:
            raise ValueError(f"{key}.front_share must be in [0, 1], got {d.get('front_share')!r}")
        spread = _number(d, "front_spread_deg", key, 20.0)
        if not 0.0 <= spread <= 90.0:
            raise ValueError(f"{key}.front_spread_deg must be in [0, 90], got {d.get('front_spread_deg')!r}")
        return cls((int(counts[0]), int(counts[1])), tuple(shapes), width, height,
                   _number(d, "max_top_z", key, 0.45), share, spread, _pair(d, "gap_range", key, [0.01, 0.06], 0.0))

    def footprint_radius(self, width: float) -> float:
        """The largest bounding-disc radius of a distractor `width` wide (a square box's half diagonal)."""
        return width / np.sqrt(2.0) if "box" in self.shapes else width / 2


@dataclass(frozen=True)
class VariedTabletopConfig:
    table: VariedTableConfig
    placement: Rect  # target origins, table frame
    obstacles: ObstaclesConfig
    workspace: Workspace
    clearance: float
    max_attempts: int
    restarts: int
    name: str = "varied_tabletop"

    @classmethod
    def from_dict(cls, d: dict) -> "VariedTabletopConfig":
        d = check_environment_dict(d, "varied_tabletop", ("table", "placement", "obstacles", "workspace"))
        table = VariedTableConfig.from_dict(d["table"])
        placement = Rect.from_dict(d["placement"], "environment.placement")
        top = table.top()
        if not top.contains_rect(placement):
            raise ValueError(f"environment.placement (x {placement.x_range}, y {placement.y_range}, table frame) must "
                             f"lie on the table top (x {top.x_range}, y {top.y_range}: environment.table.depth="
                             f"{table.depth}, environment.table.width={table.width})")
        obstacles = ObstaclesConfig.from_dict(d["obstacles"])
        if 2 * obstacles.footprint_radius(obstacles.width_range[1]) > min(table.depth, table.width):
            raise ValueError(f"environment.obstacles.width_range={list(obstacles.width_range)}: the widest distractor "
                             f"does not fit on the table top ({table.depth} x {table.width})")
        if table.top_z_range[1] + obstacles.height_range[0] > obstacles.max_top_z:
            raise ValueError(f"environment.obstacles.max_top_z={obstacles.max_top_z} is below the highest table top "
                             f"(environment.table.top_z_range={list(table.top_z_range)}) plus the lowest distractor "
                             f"(environment.obstacles.height_range={list(obstacles.height_range)})")
        workspace = Workspace.from_dict(d["workspace"], "environment.workspace")
        clearance, max_attempts = placement_settings(d, default_attempts=200)
        return cls(table, placement, obstacles, workspace, clearance, max_attempts, integer_setting(d, "restarts", 10, 0))


def _table_frame(near_x: float, top_z: float, yaw: float) -> np.ndarray:
    world_from_table = rotation_z(yaw)
    world_from_table[:3, 3] = (near_x, 0.0, top_z)
    return world_from_table


def _solid_arrays(solid: manifold3d.Manifold) -> tuple[np.ndarray, np.ndarray]:
    mesh = solid.to_mesh()
    return (np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3].copy(),
            np.asarray(mesh.tri_verts, dtype=np.int32).copy())


def _affine(transform: np.ndarray) -> list[list[float]]:
    return np.asarray(transform, dtype=np.float64)[:3, :4].tolist()


def _table_solid(table: VariedTableConfig, world_from_table: np.ndarray) -> manifold3d.Manifold:
    slab = manifold3d.Manifold.cube((table.depth, table.width, table.thickness))
    slab = slab.translate((0.0, -table.width / 2, -table.thickness))
    return slab.transform(_affine(world_from_table))


def _distractor_solid(shape: str, width: tuple[float, float], height: float) -> manifold3d.Manifold:
    """A distractor in its own frame: z up, bottom at z = -SINK, centred on the z axis."""
    if shape == "box":
        solid = manifold3d.Manifold.cube((width[0], width[1], height + SINK)).translate((-width[0] / 2, -width[1] / 2, 0.0))
    elif shape == "cylinder":
        solid = manifold3d.Manifold.cylinder(height + SINK, width[0] / 2, width[0] / 2, CIRCLE_SEGMENTS)
    else:  # bottle: body 65%, a conical shoulder 15% to a neck of 40% of the diameter, the neck 20%
        r = width[0] / 2
        body = 0.65 * height + SINK
        shoulder = 0.15 * height
        parts = [manifold3d.Manifold.cylinder(body, r, r, CIRCLE_SEGMENTS),
                 manifold3d.Manifold.cylinder(shoulder, r, 0.4 * r, CIRCLE_SEGMENTS).translate((0.0, 0.0, body - 1e-4)),
                 manifold3d.Manifold.cylinder(0.2 * height + 2e-4, 0.4 * r, 0.4 * r, CIRCLE_SEGMENTS)
                 .translate((0.0, 0.0, body + shoulder - 2e-4))]
        solid = manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add)
    return solid.translate((0.0, 0.0, -SINK))


@dataclass
class Distractor:
    shape: str
    solid: manifold3d.Manifold  # table frame
    xy: np.ndarray  # table frame
    radius: float  # bounding disc


class VariedTabletop:
    name = "varied_tabletop"

    def __init__(self, config: VariedTabletopConfig):
        self.config = config

    @classmethod
    def from_dict(cls, d: dict) -> "VariedTabletop":
        return cls(VariedTabletopConfig.from_dict(d))

    def reference_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The nominal environment (the table at the middle of each range, no distractors), world frame."""
        vertices, faces = _solid_arrays(_table_solid(self.config.table, _table_frame(*self.config.table.nominal())))
        return vertices.astype(np.float32), faces

    def obstacle_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """No scene: the nominal environment (a scene's own obstacle is in its SceneGeometry)."""
        return self.reference_arrays()

    def _what(self, split: str) -> str:
        return f"environment {self.name!r} (split {split!r})"

    def sample_scene(self, corpus: Corpus, n_objects: int, split: str, rng: np.random.Generator) -> SceneGeometry:
        n_objects = check_n_objects(n_objects)
        cfg = self.config
        table = cfg.table
        near_x = rng.uniform(*table.near_x_range)
        top_z = rng.uniform(*table.top_z_range)
        yaw = np.deg2rad(rng.uniform(*table.yaw_deg_range))
        world_from_table = _table_frame(near_x, top_z, yaw)
        table_from_world = invert_transform(world_from_table)
        instances = corpus.sample(split, n_objects, rng)
        objects = [PlacedObject(*corpus.mesh_arrays(inst)) for inst in instances]
        # Placed in the table frame, where the top and the placement region are axis-aligned; the
        # workspace is a ball, so moving its centre into that frame is all it takes.
        center = table_from_world[:3, :3] @ np.asarray(cfg.workspace.center) + table_from_world[:3, 3]
        workspace = Workspace(tuple(float(c) for c in center), cfg.workspace.radius)
        robot_xy = table_from_world[:2, 3].copy()  # the robot base (world origin) in the table frame
        what = self._what(split)
        # One uniform draw whatever the range (rng.integers draws nothing for a single value), so
        # obstacles.count_range=[0, 0] keeps every table and target of the default: a clean ablation.
        lo, hi = cfg.obstacles.count_range
        count = lo + min(int(rng.uniform() * (hi - lo + 1)), hi - lo)
        for restart in range(cfg.restarts + 1):
            try:
                place_upright(objects, support_z=0.0, sample_region=cfg.placement, footprint_region=table.top(),
                              workspace=workspace, clearance=cfg.clearance, max_attempts=cfg.max_attempts, rng=rng,
                              obstacle=None, what=what)
                distractors = self._place_distractors(objects, count, robot_xy, top_z, rng, what)
                break
            except RuntimeError as err:
                for obj in objects:
                    obj.world_from_object = None
                if restart == cfg.restarts:
                    raise RuntimeError(f"{err} ({cfg.restarts} restarts; loosen environment.placement.x_range / "
                                       "y_range, environment.obstacles.count_range / width_range / gap_range or "
                                       "environment.clearance, or raise environment.max_attempts / "
                                       "environment.restarts)") from None
        # One closed mesh per solid, concatenated, not their boolean union: the collision checker's
        # distance field takes a cheap exact-side bound for each convex part (the table, boxes,
        # cylinders), while a non-convex union costs ~5 s of surface sampling per scene
        # (SceneGeometry.obstacle_parts() splits them again). The distractors reach SINK into the table.
        parts = [_solid_arrays(_table_solid(table, world_from_table))]
        parts += [_solid_arrays(d.solid.transform(_affine(world_from_table))) for d in distractors]
        offsets = np.cumsum([0] + [len(v) for v, _ in parts[:-1]])
        obstacle_vertices = np.concatenate([v for v, _ in parts])
        obstacle_faces = np.concatenate([f + o for (_, f), o in zip(parts, offsets)]).astype(np.int32)
        reference_vertices, reference_faces = self.reference_arrays()
        scene_objects = [SceneObject(id=inst.id, cls=inst.cls, split=inst.split,
                                     vertices=np.array(obj.vertices, dtype=np.float32),
                                     faces=np.array(obj.faces, dtype=np.int32),
                                     world_from_object=world_from_table @ obj.world_from_object)
                         for inst, obj in zip(instances, objects)]
        return SceneGeometry(environment=self.name, objects=scene_objects,
                             obstacle_vertices=obstacle_vertices.astype(np.float32), obstacle_faces=obstacle_faces,
                             reference_obstacle_vertices=reference_vertices, reference_obstacle_faces=reference_faces)

    def _place_distractors(self, objects: list[PlacedObject], count: int, robot_xy: np.ndarray, top_z: float,
                           rng: np.random.Generator, what: str) -> list[Distractor]:
        """`count` distractors around the placed targets (table frame), each anchored at one target."""
        cfg = self.config
        obs, top = cfg.obstacles, cfg.table.top()
        targets = [(obj.world_from_object[:2, 3].copy(), obj.xy_radius, obj.collision_object(obj.world_from_object))
                   for obj in objects]
        placed: list[tuple[Distractor, object]] = []
        for k in range(count):
            for _ in range(cfg.max_attempts):
                shape = obs.shapes[int(rng.integers(len(obs.shapes)))]
                width = (rng.uniform(*obs.width_range), rng.uniform(*obs.width_range))
                if shape != "box":
                    width = (width[0], width[0])
                height = min(rng.uniform(*obs.height_range), obs.max_top_z - top_z)
                anchor_xy, anchor_radius, _ = targets[int(rng.integers(len(targets)))]
                to_robot = robot_xy - anchor_xy
                heading = np.arctan2(to_robot[1], to_robot[0])
                if rng.uniform() < obs.front_share:
                    heading += np.deg2rad(rng.uniform(-obs.front_spread_deg, obs.front_spread_deg))
                else:  # beside: left or right of the line to the robot
                    heading += np.pi / 2 * (1 if rng.uniform() < 0.5 else -1)
                radius = float(np.hypot(*width)) / 2
                xy = anchor_xy + (anchor_radius + radius + rng.uniform(*obs.gap_range)) * np.array([np.cos(heading), np.sin(heading)])
                spin = rng.uniform(0.0, 2.0 * np.pi)
                table_from_distractor = rotation_z(spin)
                table_from_distractor[:3, 3] = (xy[0], xy[1], 0.0)
                solid = _distractor_solid(shape, width, height).transform(_affine(table_from_distractor))
                vertices, faces = _solid_arrays(solid)
                if not top.contains_points(vertices[:, :2]):
                    continue
                candidate = fcl_mesh_object(vertices, faces)
                # The table is not an fcl obstacle here: each distractor reaches SINK into it on purpose.
                if any(np.hypot(*(xy - t_xy)) <= radius + t_radius + cfg.clearance and too_close(candidate, t_fcl, cfg.clearance)
                       for t_xy, t_radius, t_fcl in targets):
                    continue
                if any(np.hypot(*(xy - other.xy)) <= radius + other.radius + cfg.clearance
                       and too_close(candidate, other_fcl, cfg.clearance) for other, other_fcl in placed):
                    continue
                placed.append((Distractor(shape, solid, xy, radius), candidate))
                break
            else:
                raise RuntimeError(f"{what}: could not place distractor {k + 1} of {count} after "
                                   f"environment.max_attempts={cfg.max_attempts} tries")
        return [d for d, _ in placed]


register_environment("varied_tabletop", VariedTabletop.from_dict)
