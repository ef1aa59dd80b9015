"""The seed's figures from plain arrays: the robot at a grasp in its scene (Fig 2, Fig 6) rendered with
pybullet's TinyRenderer, and a depth image beside its per-pixel label map (Fig 3).

Nothing here knows of Zarr or the pipeline: callers pass arrays and the scene's attribute dicts
(see pipeline/viz.py)."""
from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# Fig 3's label colours (viridis at 0, 1/3 and 1, as in the seed's figure): exact RGB, so a reader can count them.
NO_PROPOSAL_RGB = (68, 1, 84)  # purple
UNREACHABLE_RGB = (49, 104, 142)  # blue
REACHABLE_RGB = (253, 231, 37)  # yellow
OBJECT_RGBA = [(0.89, 0.10, 0.11, 1), (0.22, 0.49, 0.72, 1), (0.30, 0.69, 0.29, 1), (1.0, 0.50, 0.0, 1),
               (0.60, 0.31, 0.64, 1), (0.65, 0.34, 0.16, 1), (0.97, 0.51, 0.75, 1), (0.0, 0.75, 0.75, 1)]
OBSTACLE_RGBA = (0.80, 0.72, 0.58, 1)


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh in its own frame and its world pose."""
    vertices: np.ndarray  # [V, 3]
    faces: np.ndarray  # [F, 3]
    world_from_mesh: np.ndarray  # [4, 4]


def label_map(y: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """[H, W, 3] uint8: yellow reachable, blue unreachable, purple no proposal."""
    out = np.empty(y.shape + (3,), dtype=np.uint8)
    out[...] = NO_PROPOSAL_RGB
    out[mask & (y == 0)] = UNREACHABLE_RGB
    out[mask & (y != 0)] = REACHABLE_RGB
    return out


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


class _PixelFigure:
    """A matplotlib figure laid out in pixels (boxes from the top left), saved at 1 figure pixel per pixel."""

    dpi = 100

    def __init__(self, width: int, height: int):
        self.plt = _pyplot()
        self.width, self.height = width, height
        self.fig = self.plt.figure(figsize=(width / self.dpi, height / self.dpi), dpi=self.dpi)

    def axes(self, x0: float, y0: float, width: float, height: float):
        return self.fig.add_axes([x0 / self.width, 1 - (y0 + height) / self.height, width / self.width, height / self.height])

    def title(self, text: str, y0: float) -> None:
        if text:
            self.fig.text(0.5, 1 - y0 / self.height, text, ha="center", va="top", fontsize=9)

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        self.fig.savefig(path, dpi=self.dpi)
        self.plt.close(self.fig)
        return path


def save_depth_and_labels(path: str | Path, depth: np.ndarray, y: np.ndarray, mask: np.ndarray,
                          title: str = "", scale: int | None = None) -> Path:
    """Fig 3: the depth image beside the label map, each an exact integer upscale of the images (every image
    pixel is scale x scale figure pixels, no interpolation), so the label colours can be counted."""
    h, w = depth.shape
    scale = scale or max(1, int(np.ceil(320 / w)))
    pw, ph = w * scale, h * scale
    margin, gap, top, bottom, bar = 20, 90, 40, 50, 14  # pixels
    figure = _PixelFigure(margin + pw + gap + pw + margin, top + ph + bottom)
    plt = figure.plt

    returns = depth[depth > 0]
    vmin, vmax = (float(returns.min()), float(returns.max())) if returns.size else (0.0, 1.0)
    ax = figure.axes(margin, top, pw, ph)
    shown = np.ma.masked_where(depth <= 0, depth)
    cmap = plt.get_cmap("gray").copy()
    cmap.set_bad("black")
    image = ax.imshow(shown, cmap=cmap, vmin=vmin, vmax=vmax, interpolation="nearest", aspect="auto")
    ax.set_axis_off()
    ax.set_title("depth (m; black: no return)", fontsize=9)
    cax = figure.axes(margin + pw + 8, top, bar, ph)
    figure.fig.colorbar(image, cax=cax)
    cax.tick_params(labelsize=7)

    ax = figure.axes(margin + pw + gap, top, pw, ph)
    ax.imshow(label_map(y, mask), interpolation="nearest", aspect="auto")
    ax.set_axis_off()
    ax.set_title("labels", fontsize=9)
    n_reach, n_prop = int((mask & (y != 0)).sum()), int(mask.sum())
    # The legend is text only: the label colours appear nowhere but in the map.
    figure.fig.text(0.5, 10 / figure.height, f"yellow: reachable ({n_reach})   blue: unreachable ({n_prop - n_reach})   "
                    f"purple: no proposal ({h * w - n_prop})", ha="center", va="bottom", fontsize=8)
    figure.title(title, 8)
    return figure.save(path)


# ---------------------------------------------------------------- robot scenes (TinyRenderer RGB)


def look_at_view(eye, target, up=(0.0, 0.0, 1.0)) -> dict:
    return {"eye": [float(v) for v in eye], "target": [float(v) for v in target], "up": [float(v) for v in up]}


def overview_view(robot_base: np.ndarray, meshes: list[Mesh], azimuth_deg: float = -60.0,
                  elevation_deg: float = 35.0, distance_scale: float = 1.0) -> dict:
    """A viewpoint that frames the robot base and the objects: it looks at their middle from the side
    (azimuth about world z, 0 = from +x), far enough to hold both."""
    centres = [m.world_from_mesh[:3, :3] @ np.asarray(m.vertices, np.float64).mean(0) + m.world_from_mesh[:3, 3]
               for m in meshes] or [robot_base + np.array([0.5, 0, 0])]
    objects = np.mean(centres, axis=0)
    base = np.asarray(robot_base, np.float64) + np.array([0, 0, 0.4])  # the arm's middle, not its foot
    target = (objects + base) / 2
    span = max(np.linalg.norm(objects - base), 0.4)
    distance = distance_scale * (0.8 + 1.3 * span)
    az, el = np.deg2rad(azimuth_deg), np.deg2rad(elevation_deg)
    eye = target + distance * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return look_at_view(eye, target)


def _urdf_path(urdf: str) -> str:
    if os.path.isabs(urdf):
        return urdf
    import pybullet_data

    return os.path.join(pybullet_data.getDataPath(), urdf)


def _quat_xyzw(matrix: np.ndarray) -> list[float]:
    from scipy.spatial.transform import Rotation

    return [float(v) for v in Rotation.from_matrix(np.asarray(matrix, np.float64)[:3, :3]).as_quat()]


def render_robot_scene(robot: dict | None, q, meshes: list[Mesh], obstacle: Mesh | None, view: dict,
                       width: int = 640, height: int = 480, fov_deg: float = 45.0,
                       mesh_rgba: list | None = None, camera: dict | None = None) -> np.ndarray:
    """RGB [H, W, 3] uint8 of the robot (URDF from the scene's `robot` attrs, joints at q, fingers at
    finger_opening) among the meshes, from a look-at view (or, with `camera`, the scene camera's own
    intrinsics and pose at its resolution). robot=None leaves the robot out."""
    import pybullet
    import trimesh

    from components.render.depth import GL_FROM_CV, TINY_RENDERER_PIXEL_OFFSET, projection_matrix
    from components.world.camera import Camera

    if camera is not None:
        cam = Camera.from_dict(camera)
        width, height = cam.width, cam.height
        view_matrix = (GL_FROM_CV @ np.linalg.inv(cam.world_from_camera)).T.reshape(-1).tolist()
        proj_matrix = projection_matrix(cam, 0.05, 10.0, TINY_RENDERER_PIXEL_OFFSET).T.reshape(-1).tolist()
    else:
        view_matrix = pybullet.computeViewMatrix(view["eye"], view["target"], view.get("up", [0, 0, 1]))
        proj_matrix = pybullet.computeProjectionMatrixFOV(fov_deg, width / height, 0.05, 20.0)
    colours = mesh_rgba or [OBJECT_RGBA[i % len(OBJECT_RGBA)] for i in range(len(meshes))]
    client = pybullet.connect(pybullet.DIRECT)
    try:
        with tempfile.TemporaryDirectory(prefix="reachfcn-fig-") as tmp:
            bodies = [(m, c) for m, c in zip(meshes, colours)]
            if obstacle is not None:
                bodies.append((obstacle, OBSTACLE_RGBA))
            for i, (mesh, rgba) in enumerate(bodies):
                path = os.path.join(tmp, f"mesh{i}.obj")
                trimesh.Trimesh(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces), process=False).export(
                    path, file_type="obj", include_normals=False, include_color=False, include_texture=False)
                shape = pybullet.createVisualShape(pybullet.GEOM_MESH, fileName=path, rgbaColor=list(rgba),
                                                   physicsClientId=client)
                pose = np.asarray(mesh.world_from_mesh, np.float64)
                pybullet.createMultiBody(baseMass=0, baseVisualShapeIndex=shape, basePosition=pose[:3, 3].tolist(),
                                         baseOrientation=_quat_xyzw(pose), physicsClientId=client)
            if robot is not None:
                base = np.asarray(robot["world_from_base"], np.float64)
                body = pybullet.loadURDF(_urdf_path(robot["urdf"]), base[:3, 3].tolist(), _quat_xyzw(base),
                                         useFixedBase=True, physicsClientId=client)
                index = {pybullet.getJointInfo(body, j, physicsClientId=client)[1].decode(): j
                         for j in range(pybullet.getNumJoints(body, physicsClientId=client))}
                for name, value in zip(robot["joint_names"], np.asarray(q, np.float64)):
                    pybullet.resetJointState(body, index[name], float(value), physicsClientId=client)
                for name in robot.get("finger_joints", []):
                    pybullet.resetJointState(body, index[name], float(robot["finger_opening"]) / 2,
                                             physicsClientId=client)
            _, _, rgba, _, _ = pybullet.getCameraImage(
                width, height, viewMatrix=view_matrix, projectionMatrix=proj_matrix,
                renderer=pybullet.ER_TINY_RENDERER, lightDirection=[0.6, -0.4, 1.0], shadow=1,
                flags=pybullet.ER_NO_SEGMENTATION_MASK, physicsClientId=client)
    finally:
        pybullet.disconnect(client)
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3].copy()


def save_rgb_panels(path: str | Path, panels: list[tuple[np.ndarray, str]], title: str = "") -> Path:
    """Images side by side (each at its own pixel size, no resampling beyond matplotlib's placement)."""
    heights = max(p[0].shape[0] for p in panels)
    widths = sum(p[0].shape[1] for p in panels)
    margin, gap, top = 10, 10, 40
    figure = _PixelFigure(2 * margin + widths + gap * (len(panels) - 1), top + heights + margin)
    x = margin
    for image, caption in panels:
        h, w = image.shape[:2]
        ax = figure.axes(x, top, w, h)
        ax.imshow(image, interpolation="nearest", aspect="auto")
        ax.set_axis_off()
        ax.set_title(caption, fontsize=8)
        x += w + gap
    figure.title(title, 6)
    return figure.save(path)


def upscale_nearest(image: np.ndarray, target_height: int) -> np.ndarray:
    """Integer nearest-neighbour upscale so a small sensor image stays legible beside an overview."""
    s = max(1, target_height // image.shape[0])
    return np.repeat(np.repeat(image, s, axis=0), s, axis=1)
