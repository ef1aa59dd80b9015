"""Collision geometry of the robot's links for python-fcl, and the batched AABB broad phase.

Each link is represented by the convex hull of its collision mesh, as an fcl.Convex. The Panda's
collision meshes are convex already (hull volume / mesh volume >= 0.9997), and pybullet uses the same
hull for .obj collision shapes, so this is both exact for the geometry and what pybullet checks.
Why Convex and not a BVHModel: a BVH vs BVH test only finds intersecting triangles; Convex vs a mesh
runs GJK per triangle against the solid hull, so an environment triangle lying wholly inside a link
is found too. The remaining blind spot (a link wholly inside a closed environment mesh) is handled by
the checker (see RobotCollisionChecker).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import fcl
import numpy as np
import trimesh


def fcl_bvh(mesh: trimesh.Trimesh) -> fcl.BVHModel:
    """An OBBRSS BVH of a triangle mesh (exact on triangles)."""
    model = fcl.BVHModel()
    model.beginModel(len(mesh.vertices), len(mesh.faces))
    model.addSubModel(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int32))
    model.endModel()
    return model


def fcl_convex(hull: trimesh.Trimesh) -> fcl.Convex:
    """An fcl.Convex from a convex triangle mesh (its faces as a flat [3, a, b, c, 3, ...] list)."""
    faces = np.asarray(hull.faces, dtype=np.int64)
    flat = np.hstack([np.full((len(faces), 1), 3), faces]).ravel()
    return fcl.Convex(np.asarray(hull.vertices, dtype=np.float64), len(faces), flat)


@dataclass
class LinkGeometry:
    """One robot link: its convex collision hull, fcl object and a tight oriented box for the broad phase."""

    name: str
    hull: trimesh.Trimesh = field(repr=False)  # link frame
    convex: fcl.Convex = field(repr=False)  # the hull's shape (read-only: may be shared between objects)
    fcl_object: fcl.CollisionObject = field(repr=False)  # the shape at a pose (moved by setTransform)
    link_from_box: np.ndarray = field(repr=False)  # [4, 4] oriented bounding box of the hull
    box_half_extents: np.ndarray = field(repr=False)  # [3]
    probe_point: np.ndarray = field(repr=False)  # [3] a hull vertex, link frame (containment test)

    @classmethod
    def from_mesh(cls, name: str, mesh: trimesh.Trimesh) -> "LinkGeometry":
        hull = mesh.convex_hull
        obb = hull.bounding_box_oriented
        convex = fcl_convex(hull)
        return cls(
            name=name,
            hull=hull,
            convex=convex,
            fcl_object=fcl.CollisionObject(convex, fcl.Transform()),
            link_from_box=np.asarray(obb.primitive.transform, dtype=np.float64),
            box_half_extents=np.asarray(obb.primitive.extents, dtype=np.float64) / 2,
            probe_point=np.asarray(hull.vertices[0], dtype=np.float64),
        )


_LINK_GEOMETRY: dict[tuple, list[LinkGeometry]] = {}  # per robot


def robot_link_geometry(model) -> list[LinkGeometry]:
    """LinkGeometry of model.collision_links, in that order. The hulls, fcl.Convex shapes and boxes are
    computed once per robot and process (they cost ~0.2 s); each call gets its own fcl.CollisionObjects,
    since checkers move them (setTransform) and may run in different threads."""
    key = (model.urdf.sha256, model.spec.finger_opening, tuple(model.collision_links))
    if key not in _LINK_GEOMETRY:
        meshes = model.link_collision_meshes()
        _LINK_GEOMETRY[key] = [LinkGeometry.from_mesh(name, meshes[name]) for name in model.collision_links]
    return [replace(g, fcl_object=fcl.CollisionObject(g.convex, fcl.Transform())) for g in _LINK_GEOMETRY[key]]


def world_aabbs(world_from_link: np.ndarray, links: list[LinkGeometry]) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned boxes of the links' oriented boxes: poses [N, L, 4, 4] -> (lo, hi) each [N, L, 3].

    Exact AABB of each OBB: centre = pose @ box centre, half size = |R| @ half extents.
    """
    link_from_box = np.stack([g.link_from_box for g in links])  # [L, 4, 4]
    half = np.stack([g.box_half_extents for g in links])  # [L, 3]
    # matmul rather than einsum: numpy's einsum does not use BLAS for these small batched products.
    centre = (world_from_link[..., :3, :3] @ link_from_box[None, :, :3, 3:4])[..., 0] + world_from_link[..., :3, 3]
    rotation = world_from_link[..., :3, :3] @ link_from_box[None, :, :3, :3]
    radius = (np.abs(rotation) @ half[None, :, :, None])[..., 0]
    return centre - radius, centre + radius


def aabbs_overlap(lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray) -> np.ndarray:
    """Broadcasting overlap test of boxes (touching counts): [..., 3] x4 -> [...] bool."""
    return np.all((lo_a <= hi_b) & (lo_b <= hi_a), axis=-1)


def fcl_transform(pose: np.ndarray) -> fcl.Transform:
    return fcl.Transform(np.ascontiguousarray(pose[:3, :3], dtype=np.float64), np.ascontiguousarray(pose[:3, 3], dtype=np.float64))


def collide(a: fcl.CollisionObject, b: fcl.CollisionObject, request: fcl.CollisionRequest) -> bool:
    """Touching or penetrating (no margin)."""
    return fcl.collide(a, b, request, fcl.CollisionResult()) > 0
