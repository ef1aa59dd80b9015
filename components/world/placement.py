"""Rejection sampling of upright, pairwise collision-free object poses on a horizontal support.

Shared by environments (tabletop; later a box whose walls are passed as `obstacle`). Objects are in
the corpus frame (z up, bottom at z = 0, axis at x = y = 0), so an upright pose is a yaw plus the
translation (x, y, support_z): the bottom rests exactly on the support, never below it or above it.
"""
from __future__ import annotations

from dataclasses import dataclass

import fcl
import numpy as np

from components.geometry import rotation_z


@dataclass(frozen=True)
class Rect:
    """Axis-aligned rectangle in the world xy plane."""
    x_range: tuple[float, float]
    y_range: tuple[float, float]

    @classmethod
    def from_dict(cls, d: dict, key: str) -> "Rect":
        return cls(_range(d, "x_range", key), _range(d, "y_range", key))

    def contains_points(self, xy: np.ndarray) -> bool:
        """True when every point [N, 2] lies in the closed rectangle."""
        return bool(np.all((xy[:, 0] >= self.x_range[0]) & (xy[:, 0] <= self.x_range[1])
                           & (xy[:, 1] >= self.y_range[0]) & (xy[:, 1] <= self.y_range[1])))

    def contains_rect(self, other: "Rect") -> bool:
        return (self.x_range[0] <= other.x_range[0] and other.x_range[1] <= self.x_range[1]
                and self.y_range[0] <= other.y_range[0] and other.y_range[1] <= self.y_range[1])


def _range(d: dict, name: str, key: str) -> tuple[float, float]:
    value = d.get(name)
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{key}.{name} must be a pair [lo, hi], got {value!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
        raise ValueError(f"{key}.{name} must be finite with lo <= hi, got {value!r}")
    return lo, hi


@dataclass(frozen=True)
class Workspace:
    """The robot's reachable ball; an object must have at least one vertex inside it."""
    center: tuple[float, float, float]
    radius: float

    @classmethod
    def from_dict(cls, d: dict, key: str = "workspace") -> "Workspace":
        center = d.get("center")
        try:
            center = tuple(float(v) for v in center)
        except (TypeError, ValueError):
            raise ValueError(f"{key}.center must be [x, y, z], got {center!r}") from None
        if len(center) != 3:
            raise ValueError(f"{key}.center must be [x, y, z], got {d.get('center')!r}")
        radius = float(d.get("radius", np.nan))
        if not radius > 0:
            raise ValueError(f"{key}.radius must be positive, got {d.get('radius')!r}")
        return cls(center, radius)

    def touches(self, points: np.ndarray) -> bool:
        return bool(np.min(np.sum((points - np.asarray(self.center)) ** 2, axis=1)) <= self.radius ** 2)


@dataclass
class PlacedObject:
    """One object to place: its object-frame mesh and, once placed, its pose."""
    vertices: np.ndarray  # [V, 3] float32, object frame
    faces: np.ndarray  # [F, 3] int32
    world_from_object: np.ndarray | None = None

    def __post_init__(self):
        self.xy_radius = float(np.max(np.linalg.norm(self.vertices[:, :2].astype(np.float64), axis=1)))
        self._bvh: fcl.BVHModel | None = None

    @property
    def bvh(self) -> fcl.BVHModel:
        """The mesh's FCL model, built on first use: placement asks for it only where bounding discs overlap
        or an obstacle is near (~15 ms a mug mesh, most of a tabletop scene's sampling before)."""
        if self._bvh is None:  # the object's own BVH, kept per process across scenes (components/collision/objects)
            from components.collision.objects import object_model

            self._bvh = object_model(self.vertices, self.faces).bvh
        return self._bvh

    def collision_object(self, world_from_object: np.ndarray) -> fcl.CollisionObject:
        return fcl.CollisionObject(self.bvh, fcl.Transform(world_from_object[:3, :3], world_from_object[:3, 3]))


def fcl_mesh_object(vertices: np.ndarray, faces: np.ndarray) -> fcl.CollisionObject:
    """A static fcl object for a world-frame mesh (an environment obstacle)."""
    bvh = fcl.BVHModel()
    bvh.beginModel(len(vertices), len(faces))
    bvh.addSubModel(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64))
    bvh.endModel()
    return fcl.CollisionObject(bvh, fcl.Transform())


def too_close(a: fcl.CollisionObject, b: fcl.CollisionObject, clearance: float) -> bool:
    """True when a and b touch, penetrate, or are nearer than `clearance`."""
    if fcl.collide(a, b, fcl.CollisionRequest(), fcl.CollisionResult()) > 0:
        return True
    if clearance <= 0.0:
        return False
    result = fcl.DistanceResult()
    return fcl.distance(a, b, fcl.DistanceRequest(), result) < clearance


def place_upright(objects: list[PlacedObject], *, support_z: float, sample_region: Rect, footprint_region: Rect,
                  workspace: Workspace, clearance: float, max_attempts: int, rng: np.random.Generator,
                  obstacle: fcl.CollisionObject | None = None, what: str = "scene", restarts: int = 0) -> None:
    """Sets each object's world_from_object, one object after the other.

    Each try draws (x, y) uniform in sample_region and a yaw uniform in [0, 2 pi); it is kept when the
    whole footprint lies in footprint_region, some vertex lies in the workspace ball, and the object
    keeps `clearance` from the obstacle (if any) and from every object placed before it. Raises
    RuntimeError naming `what` when an object finds no pose within max_attempts tries, after `restarts`
    fresh starts (all objects re-drawn from the same rng stream: still deterministic) have failed too.
    """
    for restart in range(restarts + 1):
        try:
            return _place_once(objects, support_z=support_z, sample_region=sample_region,
                               footprint_region=footprint_region, workspace=workspace, clearance=clearance,
                               max_attempts=max_attempts, rng=rng, obstacle=obstacle, what=what)
        except RuntimeError as err:
            for obj in objects:
                obj.world_from_object = None
            if restart == restarts:
                if restarts:
                    raise RuntimeError(f"{err} ({restarts} restarts)") from None
                raise


def _place_once(objects: list[PlacedObject], *, support_z: float, sample_region: Rect, footprint_region: Rect,
                workspace: Workspace, clearance: float, max_attempts: int, rng: np.random.Generator,
                obstacle: fcl.CollisionObject | None, what: str) -> None:
    # (object, its FCL object at its pose or None until a narrow phase needs it, its xy)
    placed: list[list] = []
    for k, obj in enumerate(objects):
        vertices = obj.vertices.astype(np.float64)
        for _ in range(max_attempts):
            x, y = rng.uniform(*sample_region.x_range), rng.uniform(*sample_region.y_range)
            yaw = rng.uniform(0.0, 2.0 * np.pi)
            world_from_object = rotation_z(yaw)
            world_from_object[:3, 3] = (x, y, support_z)
            world_vertices = vertices @ world_from_object[:3, :3].T + world_from_object[:3, 3]
            if not footprint_region.contains_points(world_vertices[:, :2]):
                continue
            if not workspace.touches(world_vertices):
                continue
            candidate = obj.collision_object(world_from_object) if obstacle is not None else None
            if obstacle is not None and too_close(candidate, obstacle, clearance):
                continue
            # Broad phase: upright objects whose bounding discs are apart by clearance cannot be closer; the
            # FCL objects (and their meshes' BVHs) are built only for the pairs that reach the narrow phase.
            rejected = False
            for entry in placed:
                other, other_fcl, xy = entry
                if np.hypot(x - xy[0], y - xy[1]) > obj.xy_radius + other.xy_radius + clearance:
                    continue
                if candidate is None:
                    candidate = obj.collision_object(world_from_object)
                if other_fcl is None:
                    other_fcl = entry[1] = other.collision_object(other.world_from_object)
                if too_close(candidate, other_fcl, clearance):
                    rejected = True
                    break
            if rejected:
                continue
            obj.world_from_object = world_from_object
            placed.append([obj, candidate, np.array([x, y])])
            break
        else:
            raise RuntimeError(f"{what}: could not place object {k + 1} of scene.n_objects={len(objects)} "
                               f"after max_attempts={max_attempts} tries (region x {sample_region.x_range}, "
                               f"y {sample_region.y_range}, clearance {clearance})")
