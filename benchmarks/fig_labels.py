"""Figure: snap vs ik_any_free labels on the same bottle scene (the seed's Fig 7 question: how noisy
are snap labels on bottles?), with the label-noise measure of each.

    python benchmarks/fig_labels.py [--corpus mugs_bowls_bottles --scene 0 --width 320 --height 240
        --k 8 --out docs/img/labels_snap_vs_ik_any_free.png]

Takes the first train scene from --scene on whose objects include a bottle (any scene if the corpus has
none), labels every proposal with both planners (collision=fast, identical to exact) and draws each
proposal's pixel over the depth image: green reachable, red path or goal in collision (reason 3),
orange gripper in collision (2), blue no IK (1). Titles carry reason counts and label_noise."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--corpus", default="mugs_bowls_bottles")
    parser.add_argument("--scene", type=int, default=0)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--k", type=int, default=8, help="IK solutions per grasp for ik_any_free")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "docs/img/labels_snap_vs_ik_any_free.png")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pipeline.schema import compose_config

    from components.collision.fast import FastCollisionChecker, FastParams
    from components.corpus import Corpus
    from components.grasps import GraspParams, propose_grasps
    from components.planning import (candidate_solutions, ik_any_free_plan_check, label_noise, prune_gripper,
                                     snap_plan_check)
    from components.render.depth import render_depth
    from components.robot.ik import IKParams, solve_ik, solve_ik_multi
    from components.robot.model import RobotModel, RobotSpec
    from components.world import sample_scene, scene_seed
    from pipeline.stages import camera_from_config

    cfg = compose_config([f"corpus={args.corpus}", f"camera.width={args.width}",
                          f"camera.height={args.height}", "store.root=/tmp/unused"])
    corpus = Corpus.from_config(cfg["corpus"])
    for index in range(args.scene, args.scene + 50):
        geometry = sample_scene(cfg["environment"], corpus, 3, "train", scene_seed(cfg["seed"], "train", index))
        if any(o.cls == "bottle" for o in geometry.objects):
            break
    camera = camera_from_config(cfg["camera"])
    proposals = propose_grasps(geometry, camera, GraspParams.from_dict(cfg["grasps"]), seed=0)
    depth = render_depth(geometry, camera, cfg["render"]["backend"], cfg["render"]["near"], cfg["render"]["far"])
    model = RobotModel(RobotSpec.from_config(cfg["robot"]))
    meshes = [geometry.obstacle_mesh()] + geometry.object_meshes_world()
    checker = FastCollisionChecker(model, meshes, FastParams())
    ik_params = IKParams.from_dict({**cfg["ik"], "seed": 0})
    ik = solve_ik(model, proposals.pose, ik_params)
    pruned = prune_gripper(checker, proposals.pose)
    snap = snap_plan_check(checker, model.q_start.numpy(), ik.q, ik.ok, pruned)
    multi = solve_ik_multi(model, proposals.pose, args.k, ik_params)
    q_cands, ok_cands = candidate_solutions(ik.q, ik.ok, multi.q, multi.ok)
    any_free = ik_any_free_plan_check(checker, q_cands, ok_cands, pruned)
    positions = proposals.pose[:, :3, 3]
    colours = np.array([[0.2, 0.75, 0.2], [0.25, 0.45, 1.0], [1.0, 0.6, 0.0], [0.85, 0.1, 0.1]])
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    classes = ", ".join(o.cls for o in geometry.objects)
    for ax, (name, result) in zip(axes, [("snap", snap), (f"ik_any_free (k={args.k})", any_free)]):
        ax.imshow(np.where(depth > 0, depth, np.nan), cmap="gray_r")
        ax.scatter(proposals.uv[:, 0], proposals.uv[:, 1], c=colours[result.reason], s=3, marker="s", linewidths=0)
        counts = np.bincount(result.reason, minlength=4)
        noise = label_noise(positions, result.reachable)
        ax.set_title(f"{name}: reachable {counts[0]}, no IK {counts[1]}, gripper {counts[2]}, collision {counts[3]}\n"
                     f"label_noise {noise:.3f} (k=8 nearest proposals in 3D)", fontsize=9)
        ax.set_axis_off()
    fig.suptitle(f"train scene {index} of {args.corpus} ({classes}), {len(proposals.uv)} proposals, "
                 f"{args.width}x{args.height}: green reachable, red collision, orange gripper, blue no IK", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}: scene {index} ({classes}), {len(proposals.uv)} proposals; "
          f"snap reachable {int(snap.reachable.sum())}, ik_any_free reachable {int(any_free.reachable.sum())}; "
          f"label_noise snap {label_noise(positions, snap.reachable):.3f}, ik_any_free {label_noise(positions, any_free.reachable):.3f}")


if __name__ == "__main__":
    main()
