"""The straight joint path as the depth image sees it: input channels for `model.path_channels`.

The errors left at 2,400 varied_tabletop scenes lie between "reachable" and "the straight joint path
collides" on goals IK solves. The path's sweep is a function of the goal's IK solution and the robot (a
fixed start), and whether it meets something is a question about the depth image along that sweep: an
FCN has to learn forward kinematics, the camera projection and the comparison with depth at once. These
channels hand it the raw comparison, no threshold and no collision decision: the robot's spheres (the
same conservative fit as collision=fast and depth_snap) at `samples` configurations evenly along the
path (the start excluded, the goal included), each sphere's centre projected into the image, and there

    gap   = depth at its pixel - centre's depth - radius  (> 0: the sphere lies in front of the surface)
    shell = 1 if the sphere overlaps [surface, surface + shell_depth] along the ray, else 0

(no return, behind the camera or outside the view: gap = +clip, shell = 0). Per quarter of the path:
the smallest gap over its samples and spheres (clipped to +-clip, divided by clip) and the largest share
of the spheres in a shell at one of its samples;
so 2 x `segments` channels at each solved proposal's pixel, 0 elsewhere and for unsolved goals. Only
the depth image, the camera, the robot and the IK solution go in: what the predictor has at deployment,
no meshes and no planner. A blanked depth image gives every solved proposal gap 1, shell 0."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass(frozen=True)
class PathChannelParams:
    samples: int = 8  # configurations along the path (start excluded, goal included)
    segments: int = 4  # path parts with their own channels (samples must be a multiple)
    clip: float = 0.2  # metres: gaps beyond +-clip are clipped
    shell_depth: float = 0.05  # metres behind a visible surface counted as its solid shell

    def __post_init__(self):
        if self.samples < 1 or self.segments < 1 or self.samples % self.segments:
            raise ValueError(f"path channels: samples ({self.samples}) must be a positive multiple of segments "
                             f"({self.segments})")
        if self.clip <= 0 or self.shell_depth <= 0:
            raise ValueError(f"path channels: clip and shell_depth must be positive, got {self.clip}, {self.shell_depth}")

    @property
    def n_channels(self) -> int:
        return 2 * self.segments


def path_channels(depth: np.ndarray, camera, robot, q_start, uv, q, ok,
                  params: PathChannelParams | None = None) -> np.ndarray:
    """[2 * segments, H, W] float32 (see the module doc). depth [H, W] metres (0 = no return); camera: its
    intrinsics and world_from_camera; robot: a components.planning.depth.DepthRobot (spheres and model);
    q_start [J]; uv [m, 2] int (column, row) inside the image; q [m, J] rad; ok [m] bool."""
    params = params or PathChannelParams()
    depth = np.asarray(depth, dtype=np.float32)
    h, w = depth.shape
    uv = np.asarray(uv, dtype=np.int64).reshape(-1, 2)
    q = np.asarray(q, dtype=np.float32)
    ok = np.asarray(ok, dtype=bool)
    if q.ndim != 2 or len(q) != len(uv) or ok.shape != (len(uv),):
        raise ValueError(f"path channels: q {q.shape} and ok {ok.shape} must have one row per proposal ({len(uv)})")
    if len(uv) and (uv[:, 0].min() < 0 or uv[:, 0].max() >= w or uv[:, 1].min() < 0 or uv[:, 1].max() >= h):
        raise ValueError(f"path channels: uv lies outside the {w}x{h} image")
    out = np.zeros((params.n_channels, h, w), dtype=np.float32)
    solved = np.flatnonzero(ok)
    if not solved.size:
        return out
    if not np.isfinite(q[solved]).all():
        raise ValueError("path channels: q contains NaN or inf for a solved goal")
    model = robot.model
    dtype = model.dtype
    with torch.no_grad():
        fractions = torch.arange(1, params.samples + 1, dtype=torch.float64) / params.samples  # [K]
        start = torch.as_tensor(np.asarray(q_start, dtype=np.float64).reshape(1, 1, -1))
        goal = torch.as_tensor(q[solved].astype(np.float64))[:, None]  # [n, 1, J]
        configs = (start + fractions[None, :, None] * (goal - start)).reshape(-1, q.shape[1])  # [n K, J]
        centers = model.points_on_links(configs.to(device=model.device, dtype=dtype), robot.groups)  # [n K, S, 3]
        world_from_camera = torch.as_tensor(np.asarray(camera.world_from_camera), dtype=dtype, device=model.device)
        rot, origin = world_from_camera[:3, :3], world_from_camera[:3, 3]
        cam = (centers - origin) @ rot  # camera frame: R^T (p - t), row vectors
        z = cam[..., 2]
        front = z > 1e-3
        zs = torch.where(front, z, torch.ones_like(z))
        u = torch.floor(cam[..., 0] / zs * camera.fx + camera.cx).long()
        v = torch.floor(cam[..., 1] / zs * camera.fy + camera.cy).long()
        inside = front & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        image = torch.as_tensor(depth, device=model.device, dtype=dtype)
        surface = torch.zeros_like(z)
        surface[inside] = image[v[inside], u[inside]]
        seen = inside & (surface > 0)
        radius = robot.radii.to(dtype)[None]  # [1, S]
        gap = torch.where(seen, surface - z - radius, torch.full_like(z, params.clip))
        shell = seen & (z + radius >= surface) & (z - radius <= surface + params.shell_depth)
        n, per = len(solved), params.samples // params.segments
        gap = gap.reshape(n, params.segments, per * gap.shape[-1])
        shell = shell.reshape(n, params.segments, per, shell.shape[-1])
        gap_min = (gap.amin(dim=2).clamp(-params.clip, params.clip) / params.clip).cpu().numpy()  # [n, segments]
        shell_share = shell.to(dtype).mean(dim=3).amax(dim=2).cpu().numpy()  # the worst sample's share of spheres
    rows, cols = uv[solved, 1], uv[solved, 0]
    out[: params.segments, rows, cols] = gap_min.T
    out[params.segments:, rows, cols] = shell_share.T
    return out
