"""Environment objects in their own frames, their collision structures built once per process.

A scene's objects are corpus instances at a pose (components/world/scene.SceneObject: object-frame vertices and
world_from_object). What the checkers need of an object's shape - FCL's BVH, whether it is closed or convex, its
surface samples for the distance field, an embree scene for inside tests - depends on the shape alone, so it is
built in the object's frame once per process and posed in each scene the object appears in (tabletop_mugs: 100
objects in 340 scenes; a 2,400-face mug's BVH costs 10-15 ms, its samples' KD-tree ~8 ms). The checkers then
compute in the object's frame (FCL composes the pose; the distance field takes its nodes into that frame): the
same geometry, with distances that differ from the world-frame copy's in their last bits."""
from __future__ import annotations

import functools
import hashlib
import threading
from dataclasses import dataclass, field

import fcl
import numpy as np
import trimesh

from components.collision.geometry import fcl_bvh, fcl_transform


def mesh_key(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """A digest of a mesh's bytes (vertices as float64, faces as int32, and their shapes)."""
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int32)
    return hashlib.blake2b(np.asarray(vertices.shape + faces.shape, dtype=np.int64).tobytes() + vertices.tobytes()
                           + faces.tobytes(), digest_size=20).digest()


class ObjectModel:
    """One shape's structures in its own frame, each built on first use: `mesh` (trimesh, unprocessed),
    `closed`, `convex`, `bvh` (FCL OBBRSS), `intersector` (a kept embree scene) and `surface_tree(eps)` (a
    KD-tree of its dense surface samples). Read-only once built: FCL's queries do not modify a BVH."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        self.mesh = trimesh.Trimesh(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64),
                                    process=False)
        self.lock = threading.Lock()
        self._bvh = self._closed = self._convex = self._intersector = None
        self._trees: dict[float, object] = {}

    def _once(self, name: str, build):
        with self.lock:
            if getattr(self, name) is None:
                setattr(self, name, build())
            return getattr(self, name)

    @property
    def bvh(self) -> fcl.BVHModel:
        return self._once("_bvh", lambda: fcl_bvh(self.mesh))

    @property
    def closed(self) -> bool:
        return self._once("_closed", lambda: bool(self.mesh.is_watertight))

    @property
    def convex(self) -> bool:
        return self._once("_convex", lambda: bool(self.mesh.is_convex))

    @property
    def intersector(self):
        from components.embree import KeptIntersector

        return self._once("_intersector", lambda: KeptIntersector(self.mesh))

    def surface_tree(self, eps: float):
        """cKDTree of sdf.dense_samples(mesh, eps): every surface point within eps of a sample."""
        from scipy.spatial import cKDTree

        from components.collision.sdf import dense_samples

        with self.lock:
            tree = self._trees.get(float(eps))
            if tree is None:
                # unbalanced, uncompacted, leaves of 64: the fastest to build and query on surface samples
                tree = self._trees[float(eps)] = cKDTree(dense_samples(self.mesh, eps), leafsize=64,
                                                         balanced_tree=False, compact_nodes=False)
            return tree

    def release(self) -> None:
        """Drop the kept embree scene (inside embree's lock); the rest goes with the object."""
        if self._intersector is not None:
            self._intersector.release()


# per process: a corpus's objects (tabletop_mugs: 100) with room to spare; ~2 MB each for a procedural mug (its
# surface samples' KD-tree most of it), so at most ~0.5 GB a worker
OBJECT_MODELS_KEPT = 256


def object_model(vertices: np.ndarray, faces: np.ndarray) -> ObjectModel:
    """The shape's ObjectModel, built once per process (components.resources: kind "object-models", by mesh_key)."""
    from components.resources import RESOURCES

    memo = RESOURCES.memo("object-models", OBJECT_MODELS_KEPT, on_drop=ObjectModel.release)
    return memo.get_or_build(mesh_key(vertices, faces), lambda: ObjectModel(vertices, faces))


def nonempty_with_frames(meshes: list, frames: list | None) -> tuple[list, list]:
    """(meshes, frames) without the meshes that have no faces; frames: None (every mesh in the world frame) or one
    entry per mesh (None or its ObjectFrame), kept aligned with the meshes."""
    if frames is not None and len(frames) != len(meshes):
        raise ValueError(f"frames: {len(frames)} entries for {len(meshes)} meshes")
    kept = [i for i, m in enumerate(meshes) if len(m.faces) > 0]
    return [meshes[i] for i in kept], [None if frames is None else frames[i] for i in kept]


@dataclass(frozen=True)
class ObjectFrame:
    """An environment mesh in its own frame: vertices [V, 3] and faces [F, 3] there, and world_from_object [4, 4]
    (the world-frame mesh is these vertices posed)."""

    vertices: np.ndarray = field(repr=False)
    faces: np.ndarray = field(repr=False)
    world_from_object: np.ndarray = field(repr=False)

    @functools.cached_property  # one digest of the mesh per frame (a frozen dataclass's __dict__ takes it)
    def model(self) -> ObjectModel:
        return object_model(self.vertices, self.faces)

    @property
    def rigid(self) -> bool:
        """Whether the pose is a rotation and a translation (what FCL's transform and to_object assume)."""
        pose = np.asarray(self.world_from_object, dtype=np.float64)
        rot = pose[:3, :3]
        return (pose.shape == (4, 4) and np.allclose(pose[3], [0.0, 0.0, 0.0, 1.0], rtol=0, atol=1e-12)
                and np.allclose(rot.T @ rot, np.eye(3), rtol=0, atol=1e-9) and np.linalg.det(rot) > 0)

    def collision_object(self) -> fcl.CollisionObject:
        return fcl.CollisionObject(self.model.bvh, fcl_transform(np.asarray(self.world_from_object, dtype=np.float64)))

    def to_object(self, points: np.ndarray) -> np.ndarray:
        """[N, 3] world -> [N, 3] object frame: R^T (x - t), row vectors."""
        pose = np.asarray(self.world_from_object, dtype=np.float64)
        return (np.asarray(points, dtype=np.float64) - pose[:3, 3]) @ pose[:3, :3]
