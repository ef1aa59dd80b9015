"""Synthetic depth scenes for the tests of the depth-image readers (depth_snap, the path channels)."""
import numpy as np

from components.world.camera import Camera


def camera_looking_at(point) -> Camera:
    """A 64x48 camera 0.9 m in front of `point` (+x) and 0.3 m above it, looking at it."""
    from components.geometry import look_at

    eye = np.asarray(point) + np.array([0.9, 0.0, 0.3])
    return Camera(64, 48, 60.0, 60.0, 32.0, 24.0, look_at(eye, point, (0.0, 0.0, 1.0)))


def wall_depth(camera: Camera, point, radius: float = 0.03) -> np.ndarray:
    """A depth image [H, W] float32: a disc facing the camera through `point` (nothing else returns)."""
    rays = camera.pixel_rays()  # [H, W, 3], z = 1
    cam_point = np.linalg.inv(camera.world_from_camera) @ np.append(point, 1.0)
    z = cam_point[2]
    hit = rays * z
    inside = np.linalg.norm(hit[..., :2] - cam_point[:2], axis=-1) < radius
    return np.where(inside, z, 0.0).astype(np.float32)
