"""Make docs/img/noise.png: one smoke scene's depth, clean and with each noise model.

    python docs/make_noise_figure.py [--out docs/img/noise.png]

The scene is the smoke experiment's train scene 0 (its config, composed with Hydra, through the same
components the pipeline runs), rendered at the smoke size (64x48) and at the cpu scale's 160x120.
Columns: clean, kinect (the default: the model at the sensor's 640 px, reduced to the image), kinect - clean,
kinect at the image's size (noise.sensor_width_px=0), its difference, dexnet, dexnet - clean. The dexnet seed is the first one that
draws the correlated noise, so the picture shows both of its parts."""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def smoke_scene():
    from pipeline.schema import compose_config

    from components.corpus import Corpus
    from components.world import sample_scene, scene_seed

    cfg = compose_config(["+experiment=smoke", "store.root=/tmp/unused"])
    corpus = Corpus.from_config(cfg["corpus"])
    geometry = sample_scene(cfg["environment"], corpus, cfg["scene"]["n_objects"], "train",
                            scene_seed(cfg["seed"], "train", 0))
    return geometry, cfg["camera"]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "img" / "noise.png")
    args = parser.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from components.render.depth import render_depth
    from components.render.noise import DexnetParams, apply_noise, dexnet_draws, sensor_factor
    from components.world.camera import Camera

    geometry, cam = smoke_scene()
    dexnet_seed = next(s for s in range(100) if dexnet_draws((1, 1), DexnetParams(), np.random.default_rng(s))[1]
                       is not None)
    sizes = [(64, 48), (160, 120)]
    fig, axes = plt.subplots(len(sizes), 7, figsize=(22, 2.9 * len(sizes)), constrained_layout=True)
    for row, (w, h) in enumerate(sizes):
        camera = Camera.from_fov(w, h, cam["fov_y_deg"], cam["eye"], cam["target"], cam["up"])
        clean = render_depth(geometry, camera)
        kinect_params = {"name": "kinect"}
        k = sensor_factor(kinect_params, w)
        kinect = apply_noise(clean, kinect_params, 0, sensor_depth=render_depth(geometry, camera.scaled(k)))
        kinect_image = apply_noise(clean, {"name": "kinect", "sensor_width_px": 0}, 0)
        dexnet = apply_noise(clean, {"name": "dexnet"}, dexnet_seed)
        valid = clean > 0
        vmin, vmax = float(clean[valid].min()), float(clean[valid].max())
        cmap = plt.get_cmap("viridis").copy()
        cmap.set_bad("black")

        def show(ax, image, title):
            im = ax.imshow(np.ma.masked_where(image <= 0, image), cmap=cmap, vmin=vmin, vmax=vmax,
                           interpolation="nearest")
            ax.set_title(title, fontsize=9)
            ax.set_axis_off()
            return im

        def diff(ax, noisy, title):
            d = np.where(valid & (noisy > 0), noisy - clean, np.nan)
            im = ax.imshow(np.ma.masked_invalid(d), cmap="RdBu_r", vmin=-0.03, vmax=0.03, interpolation="nearest")
            lost = (valid & (noisy == 0)).sum() / valid.sum()
            ax.set_title(f"{title} (lost {100 * lost:.1f}% of returns)", fontsize=9)
            ax.set_axis_off()
            return im

        im = show(axes[row, 0], clean, f"clean {w}x{h} (m; black: no return)")
        show(axes[row, 1], kinect, "kinect (640 px sensor, reduced)")
        diff(axes[row, 2], kinect, "kinect - clean")
        show(axes[row, 3], kinect_image, f"kinect at {w}x{h} (sensor_width_px=0)")
        diff(axes[row, 4], kinect_image, "its - clean")
        show(axes[row, 5], dexnet, f"dexnet (seed {dexnet_seed}: with correlated noise)")
        dim = diff(axes[row, 6], dexnet, "dexnet - clean")
        fig.colorbar(im, ax=axes[row, :2], shrink=0.8, label="depth (m)")
        fig.colorbar(dim, ax=axes[row, 6], shrink=0.8, label="noisy - clean (m)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=100)
    print(args.out)


if __name__ == "__main__":
    main()
