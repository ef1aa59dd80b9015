"""All embree use (trimesh's ray queries and `contains`) behind one process-wide lock.

Why: long sweeps segfaulted twice in libembree4 while building a scene (a NULL read inside the
TriangleMesh construction of trimesh's wrapper), once with executor=threads and once with executor=sync,
after thousands of scenes; neither scene crashed on its own. trimesh's wrapper creates a new embree
*device* (thread pool, allocator) per scene, so a sweep creates and destroys tens of thousands of them.
Here every scene is built on one device per process, and every scene is built, queried and released
inside one lock, so no two embree calls overlap (embree's task scheduler is fragile under concurrent
commits too: RenderKit/embree#560). The calls take milliseconds; the lock costs little next to the tasks."""
from __future__ import annotations

import functools
import threading

import numpy as np
import trimesh

EMBREE_LOCK = threading.RLock()


_DEVICE = None


def _device():
    """The process's one embree device (created on first use, inside the lock)."""
    global _DEVICE
    if _DEVICE is None:
        from embreex import rtcore

        _DEVICE = rtcore.EmbreeDevice()
    return _DEVICE


@functools.lru_cache(maxsize=None)
def _intersector_class():
    """trimesh's RayMeshIntersector with its scene built on the shared device."""
    from embreex import rtcore_scene
    from trimesh import caching
    from trimesh.ray import ray_pyembree

    class SharedDeviceScene(ray_pyembree._EmbreeWrap):
        def __init__(self, vertices, faces, scale):  # trimesh's _EmbreeWrap.__init__, on _device()
            scaled = np.array(vertices, dtype=np.float64)
            self.origin = scaled.min(axis=0)
            self.scale = float(scale)
            scaled = (scaled - self.origin) * self.scale
            self.scene = rtcore_scene.EmbreeScene(_device())
            ray_pyembree.TriangleMesh(scene=self.scene, vertices=scaled.astype(ray_pyembree._embree_dtype),
                                      indices=np.asarray(faces).astype(np.int32))

    class SharedDeviceIntersector(ray_pyembree.RayMeshIntersector):
        @caching.cache_decorator
        def _scene(self):
            return SharedDeviceScene(vertices=self.mesh.vertices, faces=self.mesh.faces, scale=self._scale)

    return SharedDeviceIntersector


def _query(mesh: trimesh.Trimesh, query):
    """query(intersector) for a fresh intersector of `mesh`, which is built, used and released inside the
    lock (released: the only reference is dropped before the lock is)."""
    with EMBREE_LOCK:
        intersector = _intersector_class()(mesh)
        result = query(intersector)
        del intersector
    return result


class KeptIntersector:
    """One mesh's embree scene kept for many queries: built on the first query and released by `release()`,
    both inside the lock, as `_query` does for a single query. Rebuilding the scene per query was a third of
    the grasp sampler's time (tens of queries per object)."""

    def __init__(self, mesh: trimesh.Trimesh):
        self.mesh = mesh
        self._intersector = None

    def query(self, query):
        with EMBREE_LOCK:
            if self._intersector is None:
                self._intersector = _intersector_class()(self.mesh)
            return query(self._intersector)

    def release(self) -> None:
        with EMBREE_LOCK:
            self._intersector = None  # the only reference: the scene goes inside the lock


def contains(mesh: trimesh.Trimesh, points: np.ndarray, kept: KeptIntersector | None = None) -> np.ndarray:
    """[n] bool: points strictly inside the closed mesh (trimesh's ray test), serialised. `kept`: the mesh's
    kept scene (else one is built for this query and released)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0 or len(mesh.faces) == 0:
        return np.zeros(len(points), dtype=bool)

    def query(intersector):
        return np.asarray(intersector.contains_points(points), dtype=bool)

    return kept.query(query) if kept is not None else _query(mesh, query)


def first_hit_faces(mesh: trimesh.Trimesh, origins: np.ndarray, directions: np.ndarray, max_rays: int,
                    kept: KeptIntersector | None = None) -> np.ndarray:
    """[n] int64: the first face each ray hits, -1 on a miss (directions unit), serialised. `kept`: the mesh's
    kept scene (else one is built for this query and released)."""
    faces = np.full(len(origins), -1, dtype=np.int64)
    if len(origins) == 0 or len(mesh.faces) == 0:
        return faces

    def query(intersector):
        for start in range(0, len(origins), max_rays):
            stop = min(len(origins), start + max_rays)
            faces[start:stop] = intersector.intersects_first(origins[start:stop], directions[start:stop])

    if kept is not None:
        kept.query(query)
    else:
        _query(mesh, query)
    return faces


def hits(mesh: trimesh.Trimesh, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(faces, ray indices, locations) of the first hit of every ray that hits, serialised."""
    return _query(mesh, lambda intersector: intersector.intersects_id(origins, directions, multiple_hits=False,
                                                                        return_locations=True))
