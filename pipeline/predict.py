"""Predict reachability for proposals on a depth image with a trained model.

    python -m pipeline.predict --checkpoint STORE/train/KEY --depth depth.npy --proposals grasps.csv \
        [--out p.csv] [--trajectory INDEX --scene STORE/scene/KEY]

--trajectory also writes the snap path (q_start -> q_goal waypoints) of one proposal, for execution;
it needs the camera and robot, taken from a scene artifact."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pipeline.predict", description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", required=True, type=Path, help="a train artifact folder")
    parser.add_argument("--depth", required=True, type=Path, help=".npy in metres or .png in millimetres")
    parser.add_argument("--proposals", required=True, type=Path, help=".parquet or .csv: u, v, theta, sigma, nx, ny, nz")
    parser.add_argument("--out", type=Path, default=None, help="CSV of the proposals with a column p (default: stdout)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--trajectory", type=int, default=None, help="row index of a proposal to plan for")
    parser.add_argument("--scene", type=Path, default=None, help="scene artifact with camera and robot (for --trajectory)")
    parser.add_argument("--max-joint-step", type=float, default=0.05)
    args = parser.parse_args(argv)

    from components.learn.predictor import ReachabilityPredictor, load_depth, load_proposals

    try:
        predictor = ReachabilityPredictor.from_checkpoint(args.checkpoint, device=args.device)
        depth = load_depth(args.depth)
        proposals = load_proposals(args.proposals)
        started = time.perf_counter()
        p = predictor.predict(depth, proposals)
        seconds = time.perf_counter() - started
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    import pandas as pd

    table = pd.DataFrame({"u": proposals.uv[:, 0], "v": proposals.uv[:, 1], "theta": proposals.theta,
                          "sigma": proposals.sigma, "nx": proposals.normal[:, 0], "ny": proposals.normal[:, 1],
                          "nz": proposals.normal[:, 2], "p": p})
    if args.out:
        table.to_csv(args.out, index=False)
    else:
        table.to_csv(sys.stdout, index=False)
    print(f"{len(p)} proposals, {int((p >= 0.5).sum())} predicted reachable, {seconds * 1000:.1f} ms",
          file=sys.stderr)
    if args.trajectory is not None:
        return _trajectory(args, depth, proposals)
    return 0


def _trajectory(args, depth, proposals) -> int:
    import zarr

    from components.planning.trajectory import proposal_pose, snap_trajectory
    from components.robot.ik import IKParams
    from components.robot.model import RobotModel, RobotSpec
    from components.world.camera import Camera

    if args.scene is None:
        print("error: --trajectory needs --scene (a scene artifact with the camera and the robot)", file=sys.stderr)
        return 2
    if not 0 <= args.trajectory < len(proposals):
        print(f"error: --trajectory {args.trajectory} is not a row of {args.proposals} ({len(proposals)} rows)",
              file=sys.stderr)
        return 2
    attrs = zarr.open_group(str(args.scene), mode="r").attrs
    camera = Camera.from_dict(attrs["camera"])
    model = RobotModel(RobotSpec.from_config(attrs["robot"]))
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
