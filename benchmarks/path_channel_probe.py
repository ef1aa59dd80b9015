"""How much a setting of the path channels separates the labels, before any FCN is trained: a small per-proposal
MLP over [IK solution, proposal values, path channels of that setting], trained on a finished run's stored
training scenes and scored on its test scenes (overall, scene-dependent, and the scene-dependent reachable and path
collisions). A probe for choosing path settings (session 27: `samples`), not a model of the product.

    python benchmarks/path_channel_probe.py <run dir> <n train scenes> '<PathChannelParams JSON>' ['<JSON>' ...]
    # e.g. ... /work/runs/v600_labels 100 '{"clearance": true}' '{"clearance": true, "samples": 32}'
    # a setting's "sphere_protrusion" (metres; collision=fast's fit has 0.02) fits the robot's spheres tighter for it:
    # ... '{"clearance": true, "samples": 32, "sphere_protrusion": 0.01}'; "hand_protrusion": the gripper links' alone

The run must have path, plan_check and reference tasks (any run of the default model; `until=[encode,reference,
path]` is enough). Prints the path channels' seconds a scene (one thread) and, per setting, the probe's test
accuracies for two seeds. Writes nothing."""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dir")
    parser.add_argument("n_train", type=int)
    parser.add_argument("settings", nargs="+", help="PathChannelParams fields as JSON, one setting each")
    parser.add_argument("--epochs", type=int, default=30)
    args = parser.parse_args()
    import torch

    from benchmarks.stored_run import StoredRun
    from components.learn.path_channels import PathChannelParams, path_channel_values
    from components.planning.depth import DepthRobot
    from pipeline.stages import robot_model, scene_camera

    torch.set_num_threads(1)
    run = StoredRun(args.run_dir)
    if ((run.manifest.get("config") or {}).get("model") or {}).get("blank_depth"):
        raise SystemExit(f"{args.run_dir}: a depth-blanked run; the probe reads the rendered depth (give it a run of "
                         "the full model)")
    from components.collision.fast_params import FastParams

    parsed = [json.loads(s) for s in args.settings]
    # the robot's sphere fit, not channel settings: every link's, or the gripper links' alone
    protrusions = [(p.pop("sphere_protrusion", None), p.pop("hand_protrusion", None)) for p in parsed]
    settings = [PathChannelParams(**p) for p in parsed]
    robots: dict = {}  # one DepthRobot per sphere fit

    def fit(protrusion):
        return None if protrusion is None else FastParams.fit_to(protrusion)

    def robot_for(scene, protrusion):
        if protrusion not in robots:
            every, hand = protrusion
            robots[protrusion] = DepthRobot(robot_model(scene), fit(every), fit(hand))
            name = "collision=fast default" if protrusion == (None, None) else \
                (f"{every}" if hand is None else f"{every or 'default'}, hand {hand}")
            print(f"sphere fit {name}: {len(robots[protrusion].sphere_links)} spheres", flush=True)
        return robots[protrusion]
    seconds = np.zeros(len(settings))

    def features(role: str, limit: int | None):
        channels, base = [[] for _ in settings], []
        for row in run.rows("path", role, limit):
            task = run.open(row)
            scene, grasps, ik, render = (task.inputs[k] for k in ("scene", "grasps", "ik", "render"))
            depth = np.array(render["depth"], dtype=np.float32)
            q, ok, uv = np.asarray(ik["q"]), np.asarray(ik["ok"]), np.asarray(grasps["uv"])
            for i, params in enumerate(settings):
                robot = robot_for(scene, protrusions[i])  # its sphere fit once, before the timing: not a scene's cost
                started = time.perf_counter()
                channels[i].append(path_channel_values(depth, scene_camera(scene), robot, scene.attrs["robot"]["q_start"],
                                                       uv, q, ok, params))
                seconds[i] += time.perf_counter() - started
            base.append(np.concatenate([np.where(ok[:, None], q, 0), ok[:, None], np.asarray(grasps["theta"])[:, None],
                                        np.asarray(grasps["sigma"])[:, None], np.asarray(grasps["normal"]),
                                        uv / np.array(depth.shape[::-1])], axis=1))
        return [np.concatenate(c) for c in channels], np.concatenate(base)

    def labels(role: str, limit: int | None):
        labelled = [run.open(r).artifact for r in run.rows("plan_check", role, limit)]
        y = np.concatenate([np.asarray(a["reachable"]) for a in labelled]).astype(bool)
        return y, np.concatenate([np.asarray(a["reason"]) for a in labelled])

    train_channels, train_base = features("train", args.n_train)
    test_channels, test_base = features("test", None)
    y_train, _ = labels("train", args.n_train)
    y_test, reason = labels("test", None)
    reference = np.concatenate([np.asarray(run.open(r).artifact["reachable"]) for r in run.rows("reference", "test")])
    dependent = reference.astype(bool) != y_test
    n_scenes = len(run.rows("path", "train", args.n_train)) + len(run.rows("path", "test"))
    print(f"path channel seconds a scene (one thread): {', '.join(f'{s / n_scenes:.3f}' for s in seconds)}")
    for i, params in enumerate(settings):
        x_train = np.concatenate([train_base, train_channels[i]], axis=1).astype(np.float32)
        x_test = np.concatenate([test_base, test_channels[i]], axis=1).astype(np.float32)
        mean, std = x_train.mean(0), x_train.std(0) + 1e-6
        xt, xe = torch.tensor((x_train - mean) / std), torch.tensor((x_test - mean) / std)
        yt = torch.tensor(y_train, dtype=torch.float32)
        scores = []
        for seed in range(2):
            torch.manual_seed(seed)
            net = torch.nn.Sequential(torch.nn.Linear(xt.shape[1], 128), torch.nn.ReLU(), torch.nn.Linear(128, 128),
                                      torch.nn.ReLU(), torch.nn.Linear(128, 1))
            optimiser = torch.optim.Adam(net.parameters(), 2e-3)
            for _ in range(args.epochs):
                order = torch.randperm(len(xt))
                for begin in range(0, len(xt), 512):
                    batch = order[begin:begin + 512]
                    loss = torch.nn.functional.binary_cross_entropy_with_logits(net(xt[batch])[:, 0], yt[batch])
                    optimiser.zero_grad()
                    loss.backward()
                    optimiser.step()
            with torch.no_grad():
                right = (torch.sigmoid(net(xe)[:, 0]).numpy() >= 0.5) == y_test
            scores.append([100 * right[w].mean() for w in (np.ones_like(dependent), dependent,
                                                           dependent & (reason == 0), dependent & (reason == 3))])
        cells = " | ".join("/".join(f"{v:.1f}" for v in s) for s in scores)
        print(f"{json.dumps(json.loads(args.settings[i]))}: test accuracy all / scene-dep. / scene-dep. reachable / "
              f"scene-dep. path, seeds 0 | 1: {cells}", flush=True)


if __name__ == "__main__":
    main()
