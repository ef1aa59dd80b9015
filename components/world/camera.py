"""Pinhole camera in the OpenCV convention (+x right, +y down, +z forward)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from components.geometry import look_at


@dataclass(frozen=True)
class Camera:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    world_from_camera: np.ndarray = field(repr=False)  # [4, 4]

    @classmethod
    def from_fov(cls, width: int, height: int, fov_y_deg: float, eye, target, up=(0.0, 0.0, 1.0)) -> "Camera":
        """Square pixels, principal point at the image centre, vertical field of view in degrees."""
        if width <= 0 or height <= 0:
            raise ValueError(f"camera.width and camera.height must be positive, got {width}x{height}")
        fy = 0.5 * height / np.tan(np.deg2rad(fov_y_deg) / 2.0)
        return cls(int(width), int(height), float(fy), float(fy), width / 2.0, height / 2.0, look_at(eye, target, up))

    @classmethod
    def from_dict(cls, d: dict) -> "Camera":
        return cls(int(d["width"]), int(d["height"]), float(d["fx"]), float(d["fy"]), float(d["cx"]), float(d["cy"]),
                   np.asarray(d["world_from_camera"], dtype=np.float64))

    def scaled(self, k: int) -> "Camera":
        """The same view with k x k pixels for each of this camera's (a sensor sampled finer): the pixels of
        block (v, u) cover exactly pixel (v, u) of this camera."""
        return Camera(self.width * k, self.height * k, self.fx * k, self.fy * k, self.cx * k, self.cy * k,
                      self.world_from_camera)

    def to_dict(self) -> dict:
        return {"width": self.width, "height": self.height, "fx": self.fx, "fy": self.fy, "cx": self.cx,
                "cy": self.cy, "world_from_camera": self.world_from_camera.tolist()}

    def pixel_rays(self) -> np.ndarray:
        """Unnormalised ray directions [H, W, 3] in the camera frame, z = 1 (the contract's pixel-centre rays)."""
        u = (np.arange(self.width) + 0.5 - self.cx) / self.fx
        v = (np.arange(self.height) + 0.5 - self.cy) / self.fy
        uu, vv = np.meshgrid(u, v)
        return np.stack([uu, vv, np.ones_like(uu)], axis=-1)
