"""A quick tabletop test scene: a table box (top at z = 0) and a few cylinders on it (world frame)."""
import numpy as np
import trimesh


def tabletop_scene() -> list[trimesh.Trimesh]:
    table = trimesh.creation.box((0.8, 1.2, 0.05))
    table.apply_translation([0.65, 0.0, -0.025])  # x 0.25 .. 1.05, top at z = 0
    meshes = [table]
    for x, y, r in [(0.5, -0.15, 0.04), (0.5, 0.1, 0.05), (0.6, 0.3, 0.035)]:
        cylinder = trimesh.creation.cylinder(radius=r, height=0.1, sections=32)
        cylinder.apply_translation([x, y, 0.05])  # z 0 .. 0.1
        meshes.append(cylinder)
    return meshes


def top_down_grasps(n: int, seed: int = 0) -> np.ndarray:
    """[n, 4, 4] world_from_tcp around the cylinders: approach (tcp z) mostly downwards, random yaw and tilt."""
    rng = np.random.default_rng(seed)
    poses = np.zeros((n, 4, 4))
    for i in range(n):
        approach = np.array([0.0, 0.0, -1.0]) + rng.normal(0, 0.5, 3)
        approach /= np.linalg.norm(approach)
        helper = np.array([1.0, 0.0, 0.0]) if abs(approach[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        closing = np.cross(approach, helper)
        closing /= np.linalg.norm(closing)
        yaw = rng.uniform(-np.pi, np.pi)
        closing = np.cos(yaw) * closing + np.sin(yaw) * np.cross(approach, closing)
        poses[i, :3, 0], poses[i, :3, 1], poses[i, :3, 2] = np.cross(closing, approach), closing, approach
        poses[i, :3, 3] = [rng.uniform(0.35, 0.75), rng.uniform(-0.35, 0.45), rng.uniform(0.0, 0.2)]
        poses[i, 3, 3] = 1.0
    return poses
