"""Regenerate the pictures of docs/worlds.md: `python docs/make_figures.py` (from the repository root).

Environments: one sampled scene each (tabletop, box), drawn from a viewpoint near the default camera,
beside the depth image the default camera sees (ray cast). Corpora: a grid of instances per corpus
(mugs_bowls_bottles, clutter33 one per class, and the loaders on tiny folders of pybullet_data meshes).
varied_tabletop: one scene in 3D and the head camera's depth images of five (`python docs/make_figures.py
varied` draws that picture alone).
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "components" / "corpus")]
OUT = ROOT / "docs" / "img"

from components.corpus import Corpus  # noqa: E402
from components.world import sample_scene, scene_seed  # noqa: E402
from pipeline.stages import camera_from_config  # noqa: E402
from tests.conftest import compose_config  # noqa: E402

LIGHT = np.array([0.4, -0.3, 0.85]) / np.linalg.norm([0.4, -0.3, 0.85])


def draw_mesh(ax, mesh: trimesh.Trimesh, color, alpha=1.0):
    tris = mesh.vertices[mesh.faces]
    shade = 0.35 + 0.65 * np.clip(mesh.face_normals @ LIGHT, 0, 1)
    colors = np.clip(np.asarray(color)[None, :3] * shade[:, None], 0, 1)
    ax.add_collection3d(Poly3DCollection(tris, facecolors=np.c_[colors, np.full(len(colors), alpha)], linewidths=0))


def set_equal(ax, lo, hi):
    center, half = (lo + hi) / 2, (hi - lo).max() / 2
    ax.set_xlim(center[0] - half, center[0] + half)
    ax.set_ylim(center[1] - half, center[1] + half)
    ax.set_zlim(center[2] - half, center[2] + half)
    ax.set_axis_off()


def depth_image(geometry, camera):
    meshes = geometry.object_meshes_world() + [geometry.obstacle_mesh()]
    scene = trimesh.util.concatenate(meshes)
    rays = camera.pixel_rays().reshape(-1, 3) @ camera.world_from_camera[:3, :3].T
    origins = np.broadcast_to(camera.world_from_camera[:3, 3], rays.shape)
    loc, ids, _ = scene.ray.intersects_location(origins, rays, multiple_hits=False)
    depth = np.zeros(len(rays))
    depth[ids] = ((loc - camera.world_from_camera[:3, 3]) @ camera.world_from_camera[:3, :3])[:, 2]
    return depth.reshape(camera.height, camera.width)


def environment_figure(experiment: str, out: Path, seed: int = 3):
    cfg = compose_config([f"+experiment={experiment}"])
    corpus = Corpus.from_config(cfg["corpus"])
    geometry = sample_scene(cfg["environment"], corpus, cfg["scene"]["n_objects"], "train", scene_seed(0, "train", seed))
    camera = camera_from_config(cfg["camera"])
    fig = plt.figure(figsize=(10, 4.2))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    obstacle = geometry.obstacle_mesh()
    draw_mesh(ax, obstacle, (0.75, 0.62, 0.45))
    palette = plt.get_cmap("tab10")
    for k, mesh in enumerate(geometry.object_meshes_world()):
        draw_mesh(ax, mesh, palette(k % 10))
    ax.scatter([0], [0], [0], color="k", s=30)
    ax.text(0, 0, 0.03, "robot base", fontsize=7)
    ax.view_init(elev=32, azim=-20)
    set_equal(ax, np.array([0.2, -0.4, -0.1]), np.array([1.0, 0.4, 0.4]))
    ax.set_title(f"{cfg['environment']['name']}: {experiment} (n = {cfg['scene']['n_objects']})", fontsize=9)
    ax2 = fig.add_subplot(1, 2, 2)
    depth = depth_image(geometry, camera)
    shown = np.where(depth > 0, depth, np.nan)
    im = ax2.imshow(shown, cmap="viridis")
    ax2.set_title(f"default camera depth ({camera.width}x{camera.height}), metres", fontsize=9)
    ax2.set_axis_off()
    fig.colorbar(im, ax=ax2, fraction=0.035)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def varied_figure(experiment: str, out: Path, seeds=(0, 1, 2, 3, 4)):
    """varied_tabletop: one scene in 3D (with the head camera's eye) and the depth images of several."""
    cfg = compose_config([f"+experiment={experiment}"])
    corpus = Corpus.from_config(cfg["corpus"])
    camera = camera_from_config(cfg["camera"])
    table = cfg["environment"]["table"]
    fig = plt.figure(figsize=(12, 6))
    for k, seed in enumerate(seeds):
        scene_rng_seed = scene_seed(0, "train", seed)
        geometry = sample_scene(cfg["environment"], corpus, cfg["scene"]["n_objects"], "train", scene_rng_seed)
        rng = np.random.default_rng(scene_rng_seed)  # the environment's first three draws: the table's pose
        near_x, top_z = rng.uniform(*table["near_x_range"]), rng.uniform(*table["top_z_range"])
        yaw = rng.uniform(*table["yaw_deg_range"])
        pose = f"near x {near_x:.2f}, top z {top_z:+.2f}, yaw {yaw:+.0f} deg"
        if k == 0:
            ax = fig.add_subplot(2, 3, 1, projection="3d")
            draw_mesh(ax, geometry.obstacle_mesh(), (0.75, 0.62, 0.45))
            for j, mesh in enumerate(geometry.object_meshes_world()):
                draw_mesh(ax, mesh, plt.get_cmap("tab10")(j % 10))
            ax.scatter([0], [0], [0], color="k", s=20)
            ax.text(0, 0, 0.03, "robot base", fontsize=7)
            ax.view_init(elev=35, azim=-30)
            set_equal(ax, np.array([0.0, -0.45, -0.2]), np.array([0.9, 0.45, 0.3]))
            ax.set_title(f"scene {seed}: {pose}", fontsize=8)
        ax = fig.add_subplot(2, 3, k + 2)
        depth = depth_image(geometry, camera)
        im = ax.imshow(np.where(depth > 0, depth, np.nan), cmap="viridis", vmin=0.8, vmax=1.9)
        ax.set_title(f"scene {seed}: {pose}", fontsize=8)
        ax.set_axis_off()
    fig.colorbar(im, ax=fig.axes[1:], fraction=0.02, label="depth (m)")
    fig.suptitle(f"{experiment}: head camera depth ({camera.width}x{camera.height}); targets are the mugs / "
                 "bowls, the tall shapes are distractor obstacles", fontsize=9)
    fig.savefig(out, dpi=100)
    plt.close(fig)


def corpus_grid(corpus: Corpus, instances, out: Path, title: str, cols: int = 6):
    rows = int(np.ceil(len(instances) / cols))
    fig = plt.figure(figsize=(1.8 * cols, 1.9 * rows))
    for k, inst in enumerate(instances):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        mesh = corpus.mesh(inst)
        draw_mesh(ax, mesh, plt.get_cmap("tab20")(k % 20))
        lo, hi = mesh.bounds
        set_equal(ax, lo, hi)
        ax.view_init(elev=25, azim=-60)
        ext = mesh.extents * 100
        ax.set_title(f"{inst.cls}\n{ext[0]:.0f}x{ext[1]:.0f}x{ext[2]:.0f} cm", fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    varied_figure("varied_tabletop", OUT / "env_varied_tabletop.png")
    if sys.argv[1:] == ["varied"]:  # `python docs/make_figures.py varied`: that picture alone
        return
    environment_figure("tabletop_mugs", OUT / "env_tabletop.png")
    environment_figure("box_mugs", OUT / "env_box.png")
    environment_figure("tabletop_3dnet", OUT / "env_tabletop_clutter33.png")

    bottles = Corpus.from_config(compose_config(["+experiment=tabletop_bottles"])["corpus"])
    corpus_grid(bottles, [i for c in bottles.class_names for i in bottles.instances("train", c)[:4]],
                OUT / "corpus_mugs_bowls_bottles.png", "mugs_bowls_bottles: four train instances per class", cols=4)
    clutter = Corpus.from_config(compose_config(["+experiment=tabletop_3dnet"])["corpus"])
    corpus_grid(clutter, [clutter.instances("train", c)[0] for c in clutter.class_names],
                OUT / "corpus_clutter33.png", "clutter33: one instance of each of the 33 classes", cols=7)

    from mesh_folders import make_3dnet, make_shapenet

    with tempfile.TemporaryDirectory() as tmp:
        for group, make in (("shapenet", make_shapenet), ("3dnet", make_3dnet)):
            root = make(Path(tmp) / group)
            corpus = Corpus.from_config({**compose_config([f"corpus={group}", f"corpus.root={root}"])["corpus"]})
            corpus_grid(corpus, corpus.instances("train") + corpus.instances("test"), OUT / f"corpus_{group}.png",
                        f"corpus={group} on a tiny folder of pybullet_data meshes (upright, scaled, centred)", cols=5)


if __name__ == "__main__":
    main()
