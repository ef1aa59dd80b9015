"""Predict reachability for proposals on a depth image with a trained model.

    python -m pipeline.predict --checkpoint STORE/train/KEY --depth depth.npy --proposals grasps.csv \
        [--threshold calibrated|P] [--evaluate STORE/evaluate/KEY] [--out p.csv]
        [--trajectory INDEX --scene STORE/scene/KEY]

The column `reachable` is p >= the threshold: by default the calibrated one that evaluate chose on the
validation scenes for this model (its target safety, e.g. 0.95), found in the same store or given with
--evaluate; `--threshold 0.5` (or any other number) sets it by hand.

--trajectory also writes the snap path (q_start -> q_goal waypoints) of one proposal, for execution;
it needs the camera and robot, taken from a scene artifact (--scene), as a model trained with
model.path_channels does (each goal's straight path against the depth image; the default model), and the
IK of proposals given by their grasp poses (columns x, y, z, qx, qy, qz, qw) rather than their IK solutions."""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pipeline.predict", description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", required=True, type=Path, help="a train artifact folder")
    parser.add_argument("--depth", required=True, type=Path, help=".npy in metres or .png in millimetres")
    parser.add_argument("--proposals", required=True, type=Path, help=".parquet or .csv: u, v, theta, sigma, nx, ny, nz (and, for a model trained with "
                        "model.ik_channels, the default, each goal's IK solution q0..q{J-1}, ik_ok, or its pose x, y, z, "
                        "qx, qy, qz, qw (world_from_tcp), whose IK the predictor solves given --scene)")
    parser.add_argument("--out", type=Path, default=None, help="CSV of the proposals with a column p (default: stdout)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threshold", default="calibrated",
                        help="'calibrated' (default: evaluate's threshold for this model) or a number in (0, 1)")
    parser.add_argument("--evaluate", type=Path, default=None,
                        help="the evaluate artifact whose calibrated threshold to use (default: found in the store)")
    parser.add_argument("--trajectory", type=int, default=None, help="row index of a proposal to plan for")
    parser.add_argument("--scene", type=Path, default=None, help="scene artifact with camera and robot (for --trajectory, "
                        "and for a model trained with model.path_channels)")
    parser.add_argument("--max-joint-step", type=float, default=0.05)
    args = parser.parse_args(argv)

    from components.learn.predictor import ReachabilityPredictor, load_depth, load_proposals

    try:
        threshold, threshold_source = choose_threshold(args.threshold, args.checkpoint, args.evaluate)
        predictor = ReachabilityPredictor.from_checkpoint(args.checkpoint, device=args.device)
        depth = load_depth(args.depth)
        proposals = load_proposals(args.proposals)
        camera = robot = None
        if predictor.path_channels is not None and args.scene is None:  # each goal's path against the depth image
            raise ValueError("this model reads the path channels (trained with model.path_channels): pass --scene, "
                             "a scene artifact with the camera and the robot")
        if args.scene is not None:  # the camera and the robot: for the path channels and a grasp pose's IK
            camera, robot = _scene_camera_and_robot(args.scene)
        started = time.perf_counter()
        p = predictor.predict(depth, proposals, camera, robot)
        seconds = time.perf_counter() - started
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    import pandas as pd

    table = pd.DataFrame({"u": proposals.uv[:, 0], "v": proposals.uv[:, 1], "theta": proposals.theta,
                          "sigma": proposals.sigma, "nx": proposals.normal[:, 0], "ny": proposals.normal[:, 1],
                          "nz": proposals.normal[:, 2], "p": p, "reachable": p >= threshold})
    if args.out:
        table.to_csv(args.out, index=False)
    else:
        table.to_csv(sys.stdout, index=False)
    print(f"{len(p)} proposals, {int((p >= threshold).sum())} predicted reachable at p >= {threshold:.3f} "
          f"({threshold_source}), {seconds * 1000:.1f} ms", file=sys.stderr)
    if args.trajectory is not None:
        return _trajectory(args, depth, proposals)
    return 0


def choose_threshold(option: str, checkpoint: Path, evaluate: Path | None) -> tuple[float, str]:
    """The decision threshold and where it came from: a number given by hand, or the calibrated threshold
    of the evaluate artifact that evaluated this train artifact (its `inputs.train` is the checkpoint's key)."""
    if option != "calibrated":
        try:
            value = float(option)
        except ValueError:
            raise ValueError(f"--threshold {option!r}: must be 'calibrated' or a number in (0, 1)") from None
        if not 0 < value < 1:
            raise ValueError(f"--threshold {option}: must be in (0, 1)")
        return value, "--threshold"
    checkpoint = Path(checkpoint)
    key = checkpoint.name
    if evaluate is None:
        candidates = sorted((checkpoint.parent.parent / "evaluate").glob("*/zarr.json"))
        found = [c.parent for c in candidates if _attributes(c).get("inputs", {}).get("train") == key]
        if not found:
            raise ValueError(f"no evaluate artifact in {checkpoint.parent.parent / 'evaluate'} evaluated {checkpoint}: "
                             f"run the pipeline to its end, pass --evaluate, or --threshold 0.5")
        calibrated = {str(f): (_attributes(f / "zarr.json").get("metrics") or {}).get("calibrated") for f in found}
        thresholds = {f: (c or {}).get("threshold") for f, c in calibrated.items()}
        if len(set(thresholds.values())) > 1:
            raise ValueError(f"{len(found)} evaluate artifacts calibrated {checkpoint} differently "
                             f"({', '.join(f'{f}: {t}' for f, t in thresholds.items())}): pick one with --evaluate")
        evaluate = found[0]
    attrs = _attributes(Path(evaluate) / "zarr.json")
    if attrs.get("stage") != "evaluate":
        raise ValueError(f"--evaluate {evaluate}: not an evaluate artifact")
    if attrs.get("inputs", {}).get("train") != key:
        raise ValueError(f"--evaluate {evaluate} evaluated train artifact {attrs.get('inputs', {}).get('train')}, "
                         f"not {key}")
    calibrated = (attrs.get("metrics") or {}).get("calibrated") or {}
    if calibrated.get("threshold") is None:
        raise ValueError(f"{evaluate}: no threshold reached the target safety {calibrated.get('target_safety')} "
                         f"on the validation scenes: pass --threshold (e.g. 0.5) to decide by hand")
    return float(calibrated["threshold"]), (f"calibrated for safety {calibrated['target_safety']} on the "
                                           f"validation scenes, {Path(evaluate).name[:12]}")


def _attributes(zarr_json: Path) -> dict:
    import json

    try:
        return json.loads(Path(zarr_json).read_text()).get("attributes") or {}
    except (OSError, ValueError):
        return {}


def _scene_camera_and_robot(scene: Path):
    """The camera (a Camera) and the robot config of a scene artifact."""
    import zarr

    from components.world.camera import Camera

    if not (Path(scene) / "zarr.json").is_file():
        raise FileNotFoundError(f"--scene {scene}: not a scene artifact (no zarr.json)")
    attrs = zarr.open_group(str(scene), mode="r").attrs
    if "camera" not in attrs or "robot" not in attrs:
        raise ValueError(f"--scene {scene}: its attrs hold no camera or robot (not a scene artifact)")
    return Camera.from_dict(attrs["camera"]), json.loads(json.dumps(attrs["robot"]))


def _trajectory(args, depth, proposals) -> int:
    from components.planning.trajectory import proposal_pose, snap_trajectory
    from components.robot.ik import IKParams
    from components.robot.model import RobotModel, RobotSpec

    if args.scene is None:
        print("error: --trajectory needs --scene (a scene artifact with the camera and the robot)", file=sys.stderr)
        return 2
    if not 0 <= args.trajectory < len(proposals):
        print(f"error: --trajectory {args.trajectory} is not a row of {args.proposals} ({len(proposals)} rows)",
              file=sys.stderr)
        return 2
    camera, robot = _scene_camera_and_robot(args.scene)
    model = RobotModel(RobotSpec.from_config(robot))
    i = args.trajectory
    pose = proposal_pose(depth, camera, int(proposals.uv[i, 0]), int(proposals.uv[i, 1]), float(proposals.theta[i]),
                         float(proposals.sigma[i]), proposals.normal[i])
    trajectory = snap_trajectory(model, pose, IKParams(), args.max_joint_step)
    if trajectory.q_goal is None:
        print(f"proposal {i}: no IK solution, no trajectory", file=sys.stderr)
        return 1
    out = (args.out.with_suffix(".trajectory.npy") if args.out else Path(f"trajectory_{i}.npy"))
    np.save(out, trajectory.waypoints)
    print(f"proposal {i}: {len(trajectory.waypoints)} waypoints -> {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
