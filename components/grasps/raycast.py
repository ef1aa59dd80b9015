"""Batched first-hit ray casting with embree, with the hit distances recomputed exactly in float64.

Embree works in float32 and trimesh's wrapper only reports which triangle a ray hits first; the
distance along the ray comes from intersecting that triangle's plane in float64, so hit points lie on
the mesh to double precision."""
from __future__ import annotations

import numpy as np
import trimesh

import contextlib

from components.embree import KeptIntersector, first_hit_faces

MAX_RAYS_PER_CALL = 1 << 20  # bounds the temporaries of one embree call (~100 MB)


class MeshRaycaster:
    """First hits of rays against one triangle mesh."""

    def __init__(self, mesh: trimesh.Trimesh):
        self.mesh = mesh
        self.face_normals = np.asarray(mesh.face_normals, dtype=np.float64)  # [F, 3], zero rows for degenerate faces
        self.face_origins = np.asarray(mesh.triangles[:, 0], dtype=np.float64)  # [F, 3]
        self.face_centroids = np.asarray(mesh.triangles_center, dtype=np.float64)  # [F, 3]
        self._kept: KeptIntersector | None = None

    @contextlib.contextmanager
    def kept(self):
        """Inside: every query of this caster uses one embree scene, built once (else one per query)."""
        self._kept = KeptIntersector(self.mesh)
        try:
            yield self
        finally:
            self._kept.release()
            self._kept = None

    def first_hits(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """origins, directions: [n, 3] (directions need not be unit).

        Returns (faces [n] int64, -1 on a miss; distances [n] float64 along the unit direction, inf on a miss)."""
        origins = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        directions = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        n = origins.shape[0]
        faces = np.full(n, -1, dtype=np.int64)
        distances = np.full(n, np.inf)
        if len(self.mesh.faces) == 0 or n == 0:
            return faces, distances
        units = directions / np.linalg.norm(directions, axis=1, keepdims=True)
        faces = first_hit_faces(self.mesh, origins, units, MAX_RAYS_PER_CALL, kept=self._kept)
        hit = np.flatnonzero(faces >= 0)
        distances[hit] = self._plane_distances(faces[hit], origins[hit], units[hit])
        return faces, distances

    def _plane_distances(self, faces: np.ndarray, origins: np.ndarray, units: np.ndarray) -> np.ndarray:
        normals = self.face_normals[faces]  # [h, 3]
        along = np.einsum("ij,ij->i", normals, units)  # [h]
        offset = np.einsum("ij,ij->i", normals, self.face_origins[faces] - origins)
        grazing = np.abs(along) < 1e-9  # the plane is useless there: project the face centre on the ray
        safe = np.where(grazing, 1.0, along)
        out = np.where(grazing, np.einsum("ij,ij->i", self.face_centroids[faces] - origins, units), offset / safe)
        return np.maximum(out, 0.0)


def concatenate_meshes(meshes: list[trimesh.Trimesh], owners: list[int]) -> tuple[trimesh.Trimesh, np.ndarray]:
    """One mesh of all `meshes` and the owner label of each of its faces [F] int64."""
    vertices, faces, face_owner = [], [], []
    offset = 0
    for mesh, owner in zip(meshes, owners):
        vertices.append(np.asarray(mesh.vertices, dtype=np.float64))
        faces.append(np.asarray(mesh.faces, dtype=np.int64) + offset)
        face_owner.append(np.full(len(mesh.faces), owner, dtype=np.int64))
        offset += len(mesh.vertices)
    if not meshes:
        return trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), process=False), np.zeros(0, np.int64)
    combined = trimesh.Trimesh(np.concatenate(vertices), np.concatenate(faces), process=False)
    return combined, np.concatenate(face_owner)
