"""The predictor's time per scene beside the labeller's, on the same scene and proposals.

    python benchmarks/bench_predictor.py [--checkpoint STORE/train/<key>] [--width 160 --height 120
        --model-width 0.25] [--device cpu|cuda] [--repeat 5] [--json out.json]

The standard scene (train scene `--seed` of the default config) at the given image size: depth from
pybullet, every grasp proposal the sampler makes there (capped at --target). Times
`ReachabilityPredictor.predict(depth, proposals, camera, robot)` (encode the 8-channel image; for a model
with the IK and path channels, the default since session 15, solve each grasp pose's IK and compute the path
channels; one forward pass, read p at the proposals' pixels; best of --repeat after one warm-up call) and the labeller on the same
proposals: ik + prune + plan_check (snap) plus the scene's checker setup, with collision=fast and
collision=exact (best of --repeat each). Prints both per scene and the ratios, beside the seed's
189.4 s per scene. Without --checkpoint the network has fresh weights of the same architecture (the
time does not depend on the weights); with one, its `model` attrs fix the architecture and the image
must match the size it was trained at."""
from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
SEED_SECONDS_PER_SCENE = 189.4


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--checkpoint", type=Path, default=None)
    parser.add_argument("--width", type=int, default=160)
    parser.add_argument("--height", type=int, default=120)
    parser.add_argument("--model-width", type=float, default=0.25)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--target", type=int, default=4000)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    from bench_labels import best_of, label, standard_scene
    from components.learn.predictor import Proposals, ReachabilityPredictor
    from components.render.depth import render_depth
    from components.robot.model import RobotModel, RobotSpec

    geometry, camera, grasps, cfg = standard_scene(args.width, args.height, args.seed, args.target)
    depth = render_depth(geometry, camera, cfg["render"]["backend"], cfg["render"]["near"], cfg["render"]["far"])
    # the grasp poses too: a model with the IK channels (the default) solves their IK in the predictor, and the
    # path channels read the camera and the robot (as `python -m pipeline.predict --scene` gives them)
    proposals = Proposals(grasps.uv, grasps.theta, grasps.sigma, grasps.normal, pose=grasps.pose)
    robot_attrs = RobotSpec.from_config(cfg["robot"]).to_attrs()
    if args.checkpoint is not None:
        predictor = ReachabilityPredictor.from_checkpoint(args.checkpoint, device=args.device)
    else:
        from components.learn.train import build_model

        model_config = {"in_channels": 8, "width": args.model_width}
        predictor = ReachabilityPredictor(build_model(model_config).state_dict(), model_config, device=args.device)

    def predict():
        p = predictor.predict(depth, proposals, camera, robot_attrs)
        if args.device.startswith("cuda"):
            torch.cuda.synchronize()
        return p

    predict()  # warm-up: first-call allocations
    predict_seconds, p = best_of(args.repeat, predict)
    assert p.shape == (len(proposals),) and np.isfinite(p).all()

    meshes = [geometry.obstacle_mesh()] + geometry.object_meshes_world()
    model = RobotModel(RobotSpec.from_config(cfg["robot"]), device=args.device)
    from components.robot.ik import IKParams, solve_ik

    solve_ik(model, grasps.pose[:64], IKParams())  # warm-up
    from components.collision.fast import FastCollisionChecker

    FastCollisionChecker(model, [])  # warm-up: the per-process robot geometry, pairs and tables (not per scene)
    labels = {}
    for kind in ("fast", "exact"):
        r = label(kind, model, meshes, grasps.pose, cfg, args.repeat)
        labels[kind] = r["setup"] + sum(r["seconds"].values())
    device = torch.cuda.get_device_name() if args.device.startswith("cuda") else (platform.processor() or platform.machine())
    print(f"standard scene (train scene {args.seed}) at {args.width}x{args.height}: {len(proposals)} proposals; "
          f"{device}, {torch.get_num_threads()} torch threads; network width {predictor.model_config.get('width')}")
    print(f"  predictor (encode + forward + gather)   {predict_seconds * 1000:9.1f} ms per scene")
    for kind, seconds in labels.items():
        print(f"  labeller collision={kind:<5} (with setup)   {seconds * 1000:9.1f} ms per scene   "
              f"predictor {seconds / predict_seconds:7.1f}x faster")
    print(f"  the seed's planner                      {SEED_SECONDS_PER_SCENE * 1000:9.0f} ms per scene   "
          f"predictor {SEED_SECONDS_PER_SCENE / predict_seconds:7.0f}x faster")
    if args.json:
        args.json.write_text(json.dumps({
            "image": f"{args.width}x{args.height}", "proposals": len(proposals), "device": device,
            "threads": torch.get_num_threads(), "network_width": predictor.model_config.get("width"),
            "checkpoint": str(args.checkpoint) if args.checkpoint else None,
            "predictor_seconds": predict_seconds, "labeller_seconds": labels,
            "speedup_vs_seed": SEED_SECONDS_PER_SCENE / predict_seconds,
            "speedup_vs_labeller": {k: v / predict_seconds for k, v in labels.items()}}, indent=1))


if __name__ == "__main__":
    main()
