"""Time propose_grasps on a small tabletop scene: `python -m components.grasps.benchmark [WxH ...]`."""
from __future__ import annotations

import argparse
import time

import numpy as np
import trimesh

from components.grasps.params import GraspParams
from components.grasps.sampler import propose_grasps
from components.world.camera import Camera
from components.world.scene import SceneGeometry, SceneObject


def tabletop_scene() -> SceneGeometry:
    """Two cylinders and a box standing on a 1 m x 1 m table whose top is z = 0."""
    shapes = [
        (trimesh.creation.cylinder(radius=0.03, height=0.12, sections=64), (0.0, 0.0)),
        (trimesh.creation.cylinder(radius=0.045, height=0.08, sections=64), (0.1, 0.12)),
        (trimesh.creation.box((0.05, 0.12, 0.07)), (-0.08, -0.1)),
    ]
    objects = []
    for i, (mesh, (x, y)) in enumerate(shapes):
        world_from_object = np.eye(4)
        world_from_object[:3, 3] = (x, y, -mesh.bounds[0, 2])  # resting on the table
        objects.append(SceneObject(f"bench{i}", "bench", "train", mesh.vertices.astype(np.float32),
                                   mesh.faces.astype(np.int32), world_from_object))
    table = trimesh.creation.box((1.0, 1.0, 0.05))
    table.apply_translation((0.0, 0.0, -0.025))
    return SceneGeometry("tabletop", objects, table.vertices.astype(np.float32), table.faces.astype(np.int32))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("sizes", nargs="*", default=["160x120", "640x480"])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    scene = tabletop_scene()
    params = GraspParams()
    for size in args.sizes:
        width, height = (int(s) for s in size.split("x"))
        camera = Camera.from_fov(width, height, 45.0, eye=(0.45, 0.0, 0.45), target=(0.0, 0.0, 0.04))
        seconds = []
        for _ in range(args.repeat):
            start = time.perf_counter()
            proposals = propose_grasps(scene, camera, params, seed=0)
            seconds.append(time.perf_counter() - start)
        print(f"{size}: {len(proposals)} proposals, best of {args.repeat}: {min(seconds):.3f} s "
              f"(all: {', '.join(f'{s:.3f}' for s in seconds)})")


if __name__ == "__main__":
    main()
