"""The seed's figures for a finished run: `python -m pipeline.viz <run dir with manifest.json> [--out DIR]`.

Writes PNGs into the run directory (or --out):
- fig2_robot_grasp.png: the robot at a reachable grasp (plan_check reason 0) in its scene, fingers open;
- fig3_depth_labels.png: the render's depth beside the per-pixel label map (yellow reachable, blue
  unreachable, purple no proposal);
- fig6_box_scene.png: a scene whose environment is "box", from outside and through the sensor camera
  (skipped, with a message, when the run has none).

Artifacts are read through the manifest (its tasks' `path`s) and Zarr alone, as the contract has them."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

FIG2, FIG3, FIG6 = "fig2_robot_grasp.png", "fig3_depth_labels.png", "fig6_box_scene.png"


class RunArtifacts:
    """The run's per-scene artifacts by (stage, split, scene index), opened read-only from their paths."""

    def __init__(self, run_dir: Path):
        manifest_path = Path(run_dir) / "manifest.json"
        if not manifest_path.is_file():
            raise FileNotFoundError(f"{manifest_path}: no manifest.json (is this a run directory?)")
        self.manifest = json.loads(manifest_path.read_text())
        self.paths = {(t["stage"], t["split"], t["scene"]): t["path"] for t in self.manifest["tasks"]}
        self.scenes = [(t["split"], t["scene"]) for t in self.manifest["tasks"] if t["stage"] == "scene"]
        self._open = {}

    def group(self, stage: str, where: tuple):
        import zarr

        key = (stage, *where)
        if key not in self.paths:
            raise KeyError(f"the manifest has no {stage} artifact for {where[0]} scene {where[1]}")
        if key not in self._open:
            self._open[key] = zarr.open_group(self.paths[key], mode="r")
        return self._open[key]

    def array(self, stage: str, where: tuple, name: str) -> np.ndarray:
        return np.asarray(self.group(stage, where)[name][...])

    def has(self, stage: str, where: tuple) -> bool:
        return (stage, *where) in self.paths

    def meshes(self, where: tuple):
        from components.evaluate.figures import Mesh

        scene = self.group("scene", where)
        poses = self.array("scene", where, "object_poses")
        objects = [Mesh(self.array("scene", where, f"meshes/{i}/vertices"), self.array("scene", where, f"meshes/{i}/faces"),
                        poses[i]) for i in range(len(scene.attrs["objects"]))]
        obstacle = Mesh(self.array("scene", where, "obstacle/vertices"), self.array("scene", where, "obstacle/faces"),
                        np.eye(4))
        return objects, obstacle

    def reachable_grasp(self, where: tuple) -> int | None:
        """The reachable proposal (reason 0) with the best score (the first one if there are no scores)."""
        if not (self.has("plan_check", where) and self.has("ik", where)):
            return None
        reachable = np.flatnonzero(self.array("plan_check", where, "reason") == 0)
        if reachable.size == 0:
            return None
        grasps = self.group("grasps", where) if self.has("grasps", where) else None
        if grasps is not None and "score" in grasps:
            score = np.asarray(grasps["score"][...])
            return int(reachable[np.argmax(score[reachable])])
        return int(reachable[0])


def _describe(where: tuple) -> str:
    return f"{where[0]} scene {where[1]}"


def robot_figure(run: RunArtifacts, where: tuple, grasp: int | None, path: Path, title: str) -> Path:
    """The robot at q of `grasp` (q_start without one): an overview, a close-up of the hand (of the objects
    without a grasp) and the sensor camera's view."""
    from components.evaluate import figures as F

    scene = run.group("scene", where)
    robot = dict(scene.attrs["robot"])
    objects, obstacle = run.meshes(where)
    if grasp is None:
        q, target = np.asarray(robot["q_start"]), None
    else:
        q = run.array("ik", where, "q")[grasp]
        target = run.array("grasps", where, "pose")[grasp][:3, 3]
    colours = [F.OBJECT_RGBA[i % len(F.OBJECT_RGBA)] for i in range(len(objects))]
    if grasp is not None and run.has("grasps", where):
        grasped = int(run.array("grasps", where, "object_index")[grasp])
        colours = [(0.55, 0.55, 0.6, 1)] * len(objects)
        colours[grasped] = F.OBJECT_RGBA[0]  # the grasped object in red, the others grey
    base = np.asarray(robot["world_from_base"])[:3, 3]
    overview = F.overview_view(base, objects)
    panels = [(F.render_robot_scene(robot, q, objects, obstacle, overview, mesh_rgba=colours), "overview")]
    caption = "the hand at the grasp"
    if target is None:  # no grasp: a close-up of the objects instead
        target = np.mean([m.world_from_mesh[:3, :3] @ m.vertices.mean(0) + m.world_from_mesh[:3, 3] for m in objects]
                         or [base], axis=0)
        caption = "the objects"
    eye = np.asarray(overview["eye"])
    direction = (eye - target) / np.linalg.norm(eye - target)
    close = F.look_at_view(target + 0.55 * direction, target)
    panels.append((F.render_robot_scene(robot, q, objects, obstacle, close, mesh_rgba=colours), caption))
    sensor = F.render_robot_scene(robot, q, objects, obstacle, {}, mesh_rgba=colours, camera=scene.attrs["camera"])
    panels.append((F.upscale_nearest(sensor, 480), "sensor camera view"))
    return F.save_rgb_panels(path, panels, title)


def make_figures(run_dir: Path, out: Path | None = None, log=print) -> dict[str, Path | None]:
    from components.evaluate import figures as F

    run = RunArtifacts(run_dir)
    out = Path(out) if out is not None else Path(run_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not run.scenes:
        raise ValueError(f"{run_dir}: the manifest lists no scene tasks")
    written: dict[str, Path | None] = {}

    # Fig 2: the first scene (in the manifest's order) with a reachable grasp.
    fig2_where = next(((w, g) for w in run.scenes if (g := run.reachable_grasp(w)) is not None), None)
    if fig2_where is None:
        log("fig2: skipped (no reachable grasp in this run)")
        written["fig2"] = None
    else:
        where, grasp = fig2_where
        n_reach = int((run.array("plan_check", where, "reason") == 0).sum())
        env = run.group("scene", where).attrs["environment"]
        written["fig2"] = robot_figure(run, where, grasp, out / FIG2,
                                       f"{_describe(where)} ({env}): the robot at reachable grasp {grasp} "
                                       f"({n_reach} of {run.array('plan_check', where, 'reason').size} reachable)")

    # Fig 3: the Fig 2 scene (else the first one with an encoding).
    candidates = ([fig2_where[0]] if fig2_where else []) + run.scenes
    where = next((w for w in candidates if run.has("encode", w) and run.has("render", w)), None)
    if where is None:
        log("fig3: skipped (no render and encode artifacts in this run)")
        written["fig3"] = None
    else:
        render = run.group("render", where)
        noise = render.attrs.get("noise")
        label = "clean" if noise is None else f"noise={noise.get('name')}"
        written["fig3"] = F.save_depth_and_labels(
            out / FIG3, run.array("render", where, "depth"), run.array("encode", where, "y"),
            run.array("encode", where, "mask").astype(bool), title=f"{_describe(where)}: depth ({label}) and labels")

    # Fig 6: a box scene, if the run has one.
    boxes = [w for w in run.scenes if run.group("scene", w).attrs.get("environment") == "box"]
    if not boxes:
        log("fig6: skipped (no scene with environment 'box' in this run)")
        written["fig6"] = None
    else:
        where = next((w for w in boxes if run.reachable_grasp(w) is not None), boxes[0])
        grasp = run.reachable_grasp(where)
        what = f"the robot at reachable grasp {grasp}" if grasp is not None else "the robot at q_start"
        written["fig6"] = robot_figure(run, where, grasp, out / FIG6, f"{_describe(where)} (box): {what}")
    for name, path in written.items():
        if path is not None:
            log(f"{name}: {path}")
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pipeline.viz", description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", type=Path, help="a Hydra run directory holding manifest.json")
    parser.add_argument("--out", type=Path, default=None, help="where to write the PNGs (default: the run directory)")
    args = parser.parse_args(argv)
    try:
        make_figures(args.run_dir, args.out)
    except (FileNotFoundError, KeyError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
