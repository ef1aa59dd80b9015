"""Collision geometry of the robot's links for python-fcl, and the batched AABB broad phase.

Each link is represented by the convex hull of its collision mesh, as an fcl.Convex. The Panda's
collision meshes are convex already (hull volume / mesh volume >= 0.9997), and pybullet uses the same
hull for .obj collision shapes, so this is both exact for the geometry and what pybullet checks.
Why Convex and not a BVHModel: a BVH vs BVH test only finds intersecting triangles; Convex vs a mesh
runs GJK per triangle against the solid hull, so an environment triangle lying wholly inside a link
is found too. The remaining blind spot (a link wholly inside a closed environment mesh) is handled by
the checker (see RobotCollisionChecker).

Distances are another matter. GJK's distance between two fcl.Convex shapes can exceed the true distance
(python-fcl 0.7: 4% of the Panda's self pairs by more than 1e-6 m, up to centimetres; a Convex against a
triangle BVH by up to 3e-4 m in the proof's own queries near contact: benchmarks/fcl_distance_accuracy.py),
while the continuous-time proof and the self-pair tables need lower bounds. So distances are taken between the
links' surfaces (each hull also as a triangle BVH: exact triangle-triangle distances) against obstacles,
and between two links as the hulls' support gap along GJK's witness direction (a lower bound whatever
the direction), with the surfaces' distance where that gap falls short of GJK's value
(hull_pair_distances). Two BVHs' distance is exact: triangle-triangle distances in closed form, and the
traversal prunes a node only where its bound is no nearer than the best found (no tolerance). Surface
distances suffice for proofs that start from configurations found free by the solid test above: along a
segment proven from a free waypoint the surfaces' distance stays positive, so no solid can have entered
the other.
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
    bvh: fcl.BVHModel = field(repr=False)  # the hull's triangles (read-only, shared): its surface, for distances
    bvh_object: fcl.CollisionObject = field(repr=False)  # the triangles at a pose (moved by setTransform)
    link_from_box: np.ndarray = field(repr=False)  # [4, 4] oriented bounding box of the hull
    box_half_extents: np.ndarray = field(repr=False)  # [3]
    probe_point: np.ndarray = field(repr=False)  # [3] a hull vertex, link frame (containment test)
    hull_vertices: np.ndarray = field(repr=False)  # [V, 3] float64, link frame (support gaps)

    @classmethod
    def from_mesh(cls, name: str, mesh: trimesh.Trimesh) -> "LinkGeometry":
        hull = mesh.convex_hull
        obb = hull.bounding_box_oriented
        convex, bvh = fcl_convex(hull), fcl_bvh(hull)
        return cls(
            name=name,
            hull=hull,
            convex=convex,
            fcl_object=fcl.CollisionObject(convex, fcl.Transform()),
            bvh=bvh,
            bvh_object=fcl.CollisionObject(bvh, fcl.Transform()),
            link_from_box=np.asarray(obb.primitive.transform, dtype=np.float64),
            box_half_extents=np.asarray(obb.primitive.extents, dtype=np.float64) / 2,
            probe_point=np.asarray(hull.vertices[0], dtype=np.float64),
            hull_vertices=np.ascontiguousarray(hull.vertices, dtype=np.float64),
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
    return [replace(g, fcl_object=fcl.CollisionObject(g.convex, fcl.Transform()),
                    bvh_object=fcl.CollisionObject(g.bvh, fcl.Transform())) for g in _LINK_GEOMETRY[key]]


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


WITNESS_REQUEST = fcl.DistanceRequest(enable_nearest_points=True)
_SOLID_REQUEST = fcl.CollisionRequest()
# A support gap below GJK's distance by more than the larger of these sends the pair to its surfaces' distance
# (a looser gap is still a lower bound: the share keeps far pairs, which proofs rarely need tight, off the BVHs)
WITNESS_TRUST = 1e-6  # metres
WITNESS_TRUST_SHARE = 0.01  # of GJK's distance


def hull_pair_distances(geometry: list[LinkGeometry], a: np.ndarray, b: np.ndarray, poses_a: np.ndarray,
                        poses_b: np.ndarray) -> np.ndarray:
    """Lower bounds of the distance between link hulls geometry[a[i]] and geometry[b[i]] at world poses
    poses_a[i], poses_b[i] ([n, 4, 4] float64) -> [n], a value <= 0 where GJK finds them touching (the
    caller's collide() decides). For any unit n, min over b's vertices of n . v - max over a's of n . v is
    at most the hulls' distance, and equals it along the nearest points' direction: so GJK's witness
    direction gives the bound, exact wherever GJK was right. Where the gap falls short of GJK's distance by
    more than max(WITNESS_TRUST, WITNESS_TRUST_SHARE x it) (GJK's answer doubtful), the hulls' surface distance
    (triangle BVHs) is used, or 0 where the solids touch after all. Computed in a's frame (b at its pose
    relative to a); moves the links' fcl objects."""
    a, b = np.asarray(a, dtype=np.int64).reshape(-1), np.asarray(b, dtype=np.int64).reshape(-1)
    n_rows = len(a)
    relative = np.linalg.inv(poses_a) @ poses_b  # [n, 4, 4] b in a's frame
    distance, witness = np.empty(n_rows), np.zeros((n_rows, 3))
    origin, transforms = fcl.Transform(), []
    for i in range(n_rows):
        ga, gb = geometry[a[i]], geometry[b[i]]
        transform = fcl_transform(relative[i])
        transforms.append(transform)
        ga.fcl_object.setTransform(origin)
        gb.fcl_object.setTransform(transform)
        result = fcl.DistanceResult()
        distance[i] = fcl.distance(ga.fcl_object, gb.fcl_object, WITNESS_REQUEST, result)
        if distance[i] > 0:
            p, q = result.nearest_points
            witness[i] = q - p
    length = np.linalg.norm(witness, axis=1)
    rows = np.nonzero((distance > 0) & (length > 0))[0]
    gap = np.full(n_rows, -np.inf)
    if rows.size:
        unit = witness[rows] / length[rows, None]  # [k, 3] in a's frame
        local_b = np.einsum("kji,kj->ki", relative[rows, :3, :3], unit)  # the direction in b's frame
        reach_a, reach_b = np.empty(len(rows)), np.empty(len(rows))
        for link in np.unique(a[rows]):
            sel = a[rows] == link
            reach_a[sel] = (geometry[link].hull_vertices @ unit[sel].T).max(axis=0)
        for link in np.unique(b[rows]):
            sel = b[rows] == link
            reach_b[sel] = (geometry[link].hull_vertices @ local_b[sel].T).min(axis=0)
        gap[rows] = reach_b + np.einsum("ki,ki->k", relative[rows, :3, 3], unit) - reach_a
    out = np.where(distance > 0, np.minimum(gap, distance), distance)
    trusted = gap >= distance - np.maximum(WITNESS_TRUST, WITNESS_TRUST_SHARE * distance)
    for i in np.nonzero((distance > 0) & ~trusted)[0]:
        ga, gb = geometry[a[i]], geometry[b[i]]
        ga.fcl_object.setTransform(origin)
        gb.fcl_object.setTransform(transforms[i])
        if collide(ga.fcl_object, gb.fcl_object, _SOLID_REQUEST):
            out[i] = 0.0  # touching after all (or one hull inside the other, which surfaces alone would not see)
            continue
        ga.bvh_object.setTransform(origin)
        gb.bvh_object.setTransform(transforms[i])
        out[i] = max(gap[i], fcl.distance(ga.bvh_object, gb.bvh_object, fcl.DistanceRequest(), fcl.DistanceResult()))
    return out
