"""Plain data for one sampled scene (what the `scene` artifact stores)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh


@dataclass
class SceneObject:
    id: str  # corpus instance id
    cls: str  # object class
    split: str  # the corpus pool: "train" | "val" | "test"
    vertices: np.ndarray = field(repr=False)  # [V, 3] float32, object frame
    faces: np.ndarray = field(repr=False)  # [F, 3] int32
    world_from_object: np.ndarray = field(repr=False)  # [4, 4] float64

    def mesh_world(self) -> trimesh.Trimesh:
        mesh = trimesh.Trimesh(self.vertices.astype(np.float64), self.faces, process=False)
        mesh.apply_transform(self.world_from_object)
        return mesh


@dataclass
class SceneGeometry:
    environment: str
    objects: list[SceneObject]
    obstacle_vertices: np.ndarray = field(repr=False)  # [V, 3] float32, world frame
    obstacle_faces: np.ndarray = field(repr=False)  # [F, 3] int32
    # The environment at its nominal setting without distractor obstacles (world frame); None: the obstacle
    # itself (environments that never vary). Reference labels relabel each proposal against it.
    reference_obstacle_vertices: np.ndarray | None = field(default=None, repr=False)  # [V', 3] float32
    reference_obstacle_faces: np.ndarray | None = field(default=None, repr=False)  # [F', 3] int32

    def obstacle_mesh(self) -> trimesh.Trimesh:
        return trimesh.Trimesh(self.obstacle_vertices.astype(np.float64), self.obstacle_faces, process=False)

    def reference_obstacle_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        if self.reference_obstacle_vertices is None or self.reference_obstacle_faces is None:
            return self.obstacle_vertices, self.obstacle_faces
        return self.reference_obstacle_vertices, self.reference_obstacle_faces

    def obstacle_parts(self) -> list[trimesh.Trimesh]:
        """The obstacle as its connected parts (varied_tabletop: the table and each distractor) for the
        collision checker, whose distance field is cheap for convex parts; one part: the mesh itself."""
        return _parts(self.obstacle_mesh())

    def reference_obstacle_parts(self) -> list[trimesh.Trimesh]:
        return _parts(self.reference_obstacle_mesh())

    def reference_obstacle_mesh(self) -> trimesh.Trimesh:
        """The nominal environment's mesh; the obstacle's own where the scene has none apart."""
        if self.reference_obstacle_vertices is None or self.reference_obstacle_faces is None:
            return self.obstacle_mesh()
        return trimesh.Trimesh(self.reference_obstacle_vertices.astype(np.float64), self.reference_obstacle_faces,
                               process=False)

    def object_meshes_world(self) -> list[trimesh.Trimesh]:
        return [o.mesh_world() for o in self.objects]


def _parts(mesh: trimesh.Trimesh) -> list[trimesh.Trimesh]:
    parts = mesh.split(only_watertight=False) if len(mesh.faces) else []
    return [mesh] if len(parts) <= 1 else list(parts)
