"""All embree use (trimesh's ray queries and `contains`) behind one process-wide lock.

Why: two threads committing embree scenes at once crashed the process (a segfault in libembree4 during
an `executor=threads` sweep, two plan_check tasks building distance fields side by side); embree's own
task scheduler is the fragile part (see RenderKit/embree#560). Every scene is built, queried and
released inside the lock, so no two embree calls overlap. The calls are milliseconds, so the lock costs
little next to the tasks around it."""
from __future__ import annotations

import threading

import numpy as np
import trimesh

EMBREE_LOCK = threading.RLock()


def _intersector(mesh: trimesh.Trimesh):
    from trimesh.ray.ray_pyembree import RayMeshIntersector

    return RayMeshIntersector(mesh)


def contains(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """[n] bool: points strictly inside the closed mesh (trimesh's ray test), serialised."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0 or len(mesh.faces) == 0:
        return np.zeros(len(points), dtype=bool)
    with EMBREE_LOCK:
        intersector = _intersector(mesh)
        inside = np.asarray(intersector.contains_points(points), dtype=bool)
        del intersector  # released inside the lock
    return inside


def first_hit_faces(mesh: trimesh.Trimesh, origins: np.ndarray, directions: np.ndarray, max_rays: int) -> np.ndarray:
    """[n] int64: the first face each ray hits, -1 on a miss (directions unit), serialised."""
    faces = np.full(len(origins), -1, dtype=np.int64)
    if len(origins) == 0 or len(mesh.faces) == 0:
        return faces
    with EMBREE_LOCK:
        intersector = _intersector(mesh)
        for start in range(0, len(origins), max_rays):
            stop = min(len(origins), start + max_rays)
            faces[start:stop] = intersector.intersects_first(origins[start:stop], directions[start:stop])
        del intersector
    return faces


def hits(mesh: trimesh.Trimesh, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(faces, ray indices, locations) of the first hit of every ray that hits, serialised."""
    with EMBREE_LOCK:
        intersector = _intersector(mesh)
        out = intersector.intersects_id(origins, directions, multiple_hits=False, return_locations=True)
        del intersector
    return out
