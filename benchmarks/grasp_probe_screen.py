"""How well the grasp sampler's probe screen (components/grasps/hand.hand_probe_screen) picks the hand probes a
colliding hand meets, on a finished run's stored scenes.

    python benchmarks/grasp_probe_screen.py <run dir> [--scenes 10]

The grasps stage runs again on the run's stored inputs (in process, one thread) with every hand test casting all
of its probes; prints the hands tested, the colliding ones, the share of those the screen's probes meet, and the
rays the screened test casts against casting every probe. Nothing is written to the store."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dir")
    parser.add_argument("--scenes", type=int, default=10)
    args = parser.parse_args()
    import torch

    import components.grasps.sampler as sampler
    from benchmarks.stored_run import StoredRun
    from components.grasps.hand import hand_probe_screen
    from pipeline.engine.stage import RunContext
    from pipeline.stages import STAGES

    torch.set_num_threads(1)
    tested: list[np.ndarray] = []  # per hand test: [g, S] which probes meet the mesh

    def every_probe(frames, caster, starts, ends, screen=None):
        meets = np.stack([sampler._probes_meet(frames, caster, starts[s:s + 1], ends[s:s + 1])
                          for s in range(len(starts))], axis=1)  # [g, S]
        tested.append(meets)
        return meets.any(axis=1)

    sampler._hand_collides = every_probe
    context = RunContext(device="cpu", num_threads=1, log_dir=None, work_dir=None)
    params = None
    for task in StoredRun(args.run_dir).tasks("grasps", limit=args.scenes):
        STAGES["grasps"].fn(task.params, task.inputs, context)
        params = task.params
    from components.grasps import GraspParams

    screen = hand_probe_screen(GraspParams.from_dict(params["grasps"]))
    meets = np.concatenate(tested)
    colliding = meets.any(axis=1)
    caught = meets[:, screen].any(axis=1)
    rays = screen.sum() * len(meets) + (~caught).sum() * (~screen).sum()
    print(f"{args.run_dir}: {len(meets)} hands tested, {colliding.sum()} colliding; the screen's {screen.sum()} of "
          f"{len(screen)} probes meet {caught.sum() / max(1, colliding.sum()):.1%} of those; rays cast "
          f"{rays / (len(meets) * len(screen)):.2f} of every probe's")


if __name__ == "__main__":
    main()
