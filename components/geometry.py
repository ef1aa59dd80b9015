"""Batched rigid transforms and the contract's grasp-frame formula (numpy, float64)."""
from __future__ import annotations

import numpy as np


def transform_points(transform: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to points [N, 3] -> [N, 3]."""
    return points @ transform[:3, :3].T + transform[:3, 3]


def invert_transform(transform: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms [..., 4, 4]."""
    rot = transform[..., :3, :3]
    out = np.zeros_like(transform)
    out[..., :3, :3] = np.swapaxes(rot, -1, -2)
    out[..., :3, 3] = -np.einsum("...ji,...j->...i", rot, transform[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def rotation_z(angle: float) -> np.ndarray:
    """4x4 rotation about z."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.eye(4)
    out[:2, :2] = [[c, -s], [s, c]]
    return out


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """world_from_camera for an OpenCV camera (+x right, +y down, +z forward) at `eye` looking at `target`."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError(f"camera look_at: up vector {up.tolist()} is parallel to the viewing direction")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    out = np.eye(4)
    out[:3, 0], out[:3, 1], out[:3, 2], out[:3, 3] = x, y, z, eye
    return out


def grasp_frames_camera(points: np.ndarray, normals: np.ndarray, theta: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """The contract's TCP frames in the camera frame.

    points: [m, 3] surface points (camera frame); normals: [m, 3] unit, out of the surface;
    theta: [m] roll about the approach axis; sigma: [m] offset along the normal.
    Returns camera_from_tcp [m, 4, 4] with columns (c x a, c, a) and origin p + sigma * n,
    where a = -n and c = camera x projected onto the plane normal to a (camera y when degenerate),
    rotated by theta about a.
    """
    points = np.asarray(points, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    theta = np.asarray(theta, dtype=np.float64)
    sigma = np.asarray(sigma, dtype=np.float64)
    m = points.shape[0]
    approach = -normals / np.linalg.norm(normals, axis=1, keepdims=True)  # [m, 3]

    def project(axis: np.ndarray) -> np.ndarray:
        return axis[None, :] - (approach @ axis)[:, None] * approach

    closing = project(np.array([1.0, 0.0, 0.0]))
    length = np.linalg.norm(closing, axis=1)
    degenerate = length < 1e-6
    if degenerate.any():
        closing[degenerate] = project(np.array([0.0, 1.0, 0.0]))[degenerate]
        length = np.linalg.norm(closing, axis=1)
    closing /= length[:, None]
    # Rodrigues about the approach axis; closing is orthogonal to it, so the (a . c) term vanishes.
    cos_t, sin_t = np.cos(theta)[:, None], np.sin(theta)[:, None]
    closing = cos_t * closing + sin_t * np.cross(approach, closing)
    frames = np.zeros((m, 4, 4))
    frames[:, :3, 0] = np.cross(closing, approach)
    frames[:, :3, 1] = closing
    frames[:, :3, 2] = approach
    frames[:, :3, 3] = points + sigma[:, None] * normals
    frames[:, 3, 3] = 1.0
    return frames
