"""Depth images of a scene (environment and objects, never the robot) in metres along the camera z axis.

Two backends with one convention (the contract's pixel-centre rays): pybullet's TinyRenderer, and
embree ray casting through trimesh."""
from __future__ import annotations

import os
import tempfile
import threading

import numpy as np
import trimesh

from components.embree import hits as embree_hits
from components.world.camera import Camera
from components.world.scene import SceneGeometry

_PYBULLET_LOCK = threading.Lock()  # pybullet's C client is not safe to drive from several threads at once
TINY_RENDERER_PIXEL_OFFSET = (-0.5, 0.5)
GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])  # OpenGL looks down -z with +y up


def projection_matrix(camera: Camera, near: float, far: float, pixel_offset: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """OpenGL projection that maps pixel (u, v)'s centre ray onto the centre of pixel (u, v).

    pixel_offset shifts the principal point to undo a rasteriser's own sampling offset."""
    w, h = camera.width, camera.height
    cx, cy = camera.cx + pixel_offset[0], camera.cy + pixel_offset[1]
    return np.array([
        [2 * camera.fx / w, 0.0, 1 - 2 * cx / w, 0.0],
        [0.0, 2 * camera.fy / h, 2 * cy / h - 1, 0.0],
        [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
        [0.0, 0.0, -1.0, 0.0],
    ])


OBJ_HEADER = "# https://github.com/mikedh/trimesh"  # what trimesh's OBJ export writes first


def obj_text(mesh: trimesh.Trimesh) -> str:
    """The mesh as the OBJ text trimesh's export writes without normals, colours or texture (`v` lines with 8
    decimals, 1-based `f` lines, trimesh's header and object name), character for character, ~3x faster: trimesh
    formats numpy scalars one by one, this formats Python floats (the same '%.8f' / '{:.8f}' rounding)."""
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    lines = ["v " + (("%.8f %.8f %.8f\nv " * len(vertices)) % tuple(vertices.ravel().tolist()))[:-3],
             "f " + (("%d %d %d\nf " * len(faces)) % tuple((faces + 1).ravel().tolist()))[:-3]]  # "f " if none
    if "name" in mesh.metadata:
        lines.insert(0, "\no {}".format(mesh.metadata["name"]))
    return "\n".join([OBJ_HEADER, "\n".join(lines), "\n"])


def render_depths_pybullet(scene: SceneGeometry, cameras: list[Camera], near: float = 0.05,
                           far: float = 4.0) -> list[np.ndarray]:
    """TinyRenderer in a private DIRECT client: one depth image [H, W] float32 per camera, 0 where nothing is hit.
    The scene's meshes are written and loaded once (most of a small image's cost), each camera then rendered as
    it would be alone."""
    import pybullet

    meshes = [scene.obstacle_mesh()] + scene.object_meshes_world()
    buffers = []
    with _PYBULLET_LOCK, tempfile.TemporaryDirectory(prefix="reachfcn-render-") as tmp:
        client = pybullet.connect(pybullet.DIRECT)
        try:
            for i, mesh in enumerate(meshes):
                # Meshes go through .obj files: createVisualShape's inline vertex arrays are size-capped.
                path = os.path.join(tmp, f"mesh{i}.obj")
                with open(path, "w", encoding="utf-8", newline="") as f:
                    f.write(obj_text(mesh))
                shape = pybullet.createVisualShape(pybullet.GEOM_MESH, fileName=path, physicsClientId=client)
                pybullet.createMultiBody(baseMass=0, baseVisualShapeIndex=shape, physicsClientId=client)
            for camera in cameras:
                view = GL_FROM_CV @ np.linalg.inv(camera.world_from_camera)
                # TinyRenderer samples half a pixel off the contract's centres (measured against ray casting).
                proj = projection_matrix(camera, near, far, pixel_offset=TINY_RENDERER_PIXEL_OFFSET)
                _, _, _, depth_buffer, _ = pybullet.getCameraImage(
                    camera.width, camera.height, viewMatrix=view.T.reshape(-1).tolist(),
                    projectionMatrix=proj.T.reshape(-1).tolist(), renderer=pybullet.ER_TINY_RENDERER,
                    flags=pybullet.ER_NO_SEGMENTATION_MASK, physicsClientId=client)
                buffers.append(np.asarray(depth_buffer, dtype=np.float64).reshape(camera.height, camera.width))
        finally:
            pybullet.disconnect(client)
    out = []
    for buffer in buffers:
        depth = far * near / (far - (far - near) * buffer)
        # The cleared buffer reads 0.99999994, not 1: anything at the far plane is "no return".
        depth[buffer >= 1.0 - 1e-6] = 0.0
        out.append(depth.astype(np.float32))
    return out


def raycast_hits(meshes: list[trimesh.Trimesh], camera: Camera):
    """First hit of every pixel-centre ray against the meshes (world frame).

    Returns (t [H*W] distance along the unnormalised z=1 ray, mesh_index [H*W] (-1: miss),
    face_index [H*W], points_world [H*W, 3])."""
    rays_cam = camera.pixel_rays().reshape(-1, 3)
    rot, eye = camera.world_from_camera[:3, :3], camera.world_from_camera[:3, 3]
    directions = rays_cam @ rot.T
    n = directions.shape[0]
    best_t = np.full(n, np.inf)
    best_mesh = np.full(n, -1, dtype=np.int64)
    best_face = np.full(n, -1, dtype=np.int64)
    origins = np.broadcast_to(eye, directions.shape)
    for i, mesh in enumerate(meshes):
        faces, rays, points = embree_hits(mesh, origins, directions)
        if len(rays) == 0:
            continue
        # Distance in units of the z = 1 ray is exactly the camera-frame depth of the hit.
        t = (
            np.einsum("ij,ij->i", points - eye, directions[rays]) / np.einsum("ij,ij->i", directions[rays], directions[rays]))
        closer = t < best_t[rays]
        best_t[rays[closer]] = t[closer]
        best_mesh[rays[closer]] = i
        best_face[rays[closer]] = faces[closer]
    points_world = eye + directions * np.where(np.isfinite(best_t), best_t, 0.0)[:, None]
    return best_t, best_mesh, best_face, points_world


def render_depth_raycast(scene: SceneGeometry, camera: Camera, near: float = 0.05, far: float = 4.0) -> np.ndarray:
    meshes = [scene.obstacle_mesh()] + scene.object_meshes_world()
    t, _, _, _ = raycast_hits(meshes, camera)
    depth = np.where(np.isfinite(t) & (t >= near) & (t <= far), t, 0.0)
    return depth.reshape(camera.height, camera.width).astype(np.float32)


def render_depth(scene: SceneGeometry, camera: Camera, backend: str = "pybullet", near: float = 0.05,
                 far: float = 4.0) -> np.ndarray:
    return render_depths(scene, [camera], backend, near, far)[0]


def render_depths(scene: SceneGeometry, cameras: list[Camera], backend: str = "pybullet", near: float = 0.05,
                  far: float = 4.0) -> list[np.ndarray]:
    """render_depth for several cameras of one scene (the pybullet backend loads the scene once)."""
    if backend == "pybullet":
        return render_depths_pybullet(scene, cameras, near, far)
    if backend == "raycast":
        return [render_depth_raycast(scene, camera, near, far) for camera in cameras]
    raise ValueError(f"render.backend={backend!r}: must be 'pybullet' or 'raycast'")
