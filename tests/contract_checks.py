"""An independent reading of a finished store through ../shared/CONTRACT.md alone.

Nothing here imports `pipeline` or `components`: arrays come from Zarr, geometry from trimesh/fcl/pybullet."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import trimesh
import zarr


def load_manifest(run_dir: Path) -> dict:
    return json.loads((Path(run_dir) / "manifest.json").read_text())


def artifacts(manifest: dict, stage: str) -> list[dict]:
    return [t for t in manifest["tasks"] if t["stage"] == stage]


def open_group(path: str):
    return zarr.open_group(path, mode="r")


def by_scene(manifest: dict, stage: str) -> dict:
    return {(t["split"], t["scene"]): open_group(t["path"]) for t in artifacts(manifest, stage)}


def world_meshes(scene) -> tuple[list[trimesh.Trimesh], trimesh.Trimesh]:
    poses = np.asarray(scene["object_poses"][...])
    objects = []
    for i in range(poses.shape[0]):
        mesh = trimesh.Trimesh(np.asarray(scene[f"meshes/{i}/vertices"][...], np.float64),
                               np.asarray(scene[f"meshes/{i}/faces"][...]), process=False)
        mesh.apply_transform(poses[i])
        objects.append(mesh)
    obstacle = trimesh.Trimesh(np.asarray(scene["obstacle/vertices"][...], np.float64),
                               np.asarray(scene["obstacle/faces"][...]), process=False)
    return objects, obstacle


def check_scene_physics(scene) -> None:
    """Objects neither interpenetrate nor float: pairwise free, bottoms on the support top."""
    import fcl

    objects, obstacle = world_meshes(scene)
    support_top = obstacle.vertices[:, 2].max() if scene.attrs["environment"] == "tabletop" else None

    def fcl_object(mesh):
        bvh = fcl.BVHModel()
        bvh.beginModel(len(mesh.vertices), len(mesh.faces))
        bvh.addSubModel(mesh.vertices, mesh.faces)
        bvh.endModel()
        return fcl.CollisionObject(bvh, fcl.Transform())

    handles = [fcl_object(m) for m in objects]
    for i in range(len(handles)):
        for j in range(i + 1, len(handles)):
            result = fcl.CollisionResult()
            assert fcl.collide(handles[i], handles[j], fcl.CollisionRequest(), result) == 0, f"objects {i},{j} touch"
        assert objects[i].is_watertight, f"object {i} is not watertight"
        if support_top is not None:
            assert abs(objects[i].vertices[:, 2].min() - support_top) < 1e-4, f"object {i} floats or sinks"


def camera_rays(camera: dict) -> tuple[np.ndarray, np.ndarray]:
    w, h = camera["width"], camera["height"]
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    dirs = np.stack([(u + 0.5 - camera["cx"]) / camera["fx"], (v + 0.5 - camera["cy"]) / camera["fy"],
                     np.ones_like(u, dtype=np.float64)], axis=-1)
    return dirs, np.asarray(camera["world_from_camera"])


def raycast_depth(scene) -> tuple[np.ndarray, np.ndarray]:
    """Depth [H, W] and the first-hit points in the camera frame [H, W, 3] of the stored meshes."""
    objects, obstacle = world_meshes(scene)
    camera = scene.attrs["camera"]
    dirs, world_from_camera = camera_rays(camera)
    combined = trimesh.util.concatenate(objects + [obstacle])
    world_dirs = dirs.reshape(-1, 3) @ world_from_camera[:3, :3].T
    origins = np.broadcast_to(world_from_camera[:3, 3], world_dirs.shape)
    locations, ray_ids, _ = combined.ray.intersects_location(origins, world_dirs, multiple_hits=False)
    depth = np.zeros(len(world_dirs))
    cam_points = np.zeros((len(world_dirs), 3))
    local = (locations - world_from_camera[:3, 3]) @ world_from_camera[:3, :3]
    depth[ray_ids] = local[:, 2]
    cam_points[ray_ids] = local
    return depth.reshape(camera["height"], camera["width"]), cam_points.reshape(camera["height"], camera["width"], 3)


def contract_pose(point, normal, theta, sigma, world_from_camera) -> np.ndarray:
    """The contract's TCP frame, written from its text."""
    a = -normal
    c = np.array([1.0, 0, 0]) - a * a[0]
    if np.linalg.norm(c) < 1e-6:
        c = np.array([0, 1.0, 0]) - a * a[1]
    c /= np.linalg.norm(c)
    c = c * np.cos(theta) + np.cross(a, c) * np.sin(theta) + a * np.dot(a, c) * (1 - np.cos(theta))
    frame = np.eye(4)
    frame[:3, 0], frame[:3, 1], frame[:3, 2] = np.cross(c, a), c, a
    frame[:3, 3] = point + sigma * normal
    return world_from_camera @ frame


class PybulletRobot:
    """The robot as pybullet sees it: FK and contact queries independent of our kinematics and FCL."""

    def __init__(self, robot: dict, objects: list[trimesh.Trimesh], obstacle: trimesh.Trimesh, tmp: Path):
        import pybullet
        import pybullet_data

        self.p = pybullet
        self.client = pybullet.connect(pybullet.DIRECT)
        urdf = robot["urdf"]
        if not Path(urdf).is_absolute():
            urdf = str(Path(pybullet_data.getDataPath()) / urdf)
        base = np.asarray(robot["world_from_base"])
        quat = trimesh.transformations.quaternion_from_matrix(base)  # w, x, y, z
        self.body = pybullet.loadURDF(urdf, base[:3, 3].tolist(), [quat[1], quat[2], quat[3], quat[0]],
                                      useFixedBase=True, physicsClientId=self.client)
        self.joint_index, self.link_index = {}, {}
        for j in range(pybullet.getNumJoints(self.body, physicsClientId=self.client)):
            info = pybullet.getJointInfo(self.body, j, physicsClientId=self.client)
            self.joint_index[info[1].decode()] = j
            self.link_index[info[12].decode()] = j
        for name in robot["finger_joints"]:
            pybullet.resetJointState(self.body, self.joint_index[name], robot["finger_opening"] / 2,
                                     physicsClientId=self.client)
        self.joints = [self.joint_index[n] for n in robot["joint_names"]]
        self.limits = np.array([pybullet.getJointInfo(self.body, j, physicsClientId=self.client)[8:10]
                                for j in self.joints])
        self.tcp = self.link_index[robot["tcp_link"]]
        self.hand_from_tcp = np.asarray(robot["hand_from_tcp"])
        self.world = []
        # pybullet caches loaded files by name (across clients): without this, the next scene's world{i}.obj
        # would load the previous scene's meshes.
        pybullet.setPhysicsEngineParameter(enableFileCaching=0, physicsClientId=self.client)
        for i, mesh in enumerate(objects + [obstacle]):
            path = tmp / f"world{i}.obj"
            mesh.export(path)
            # Concave, static meshes: pybullet keeps the triangles when the body is static.
            shape = pybullet.createCollisionShape(pybullet.GEOM_MESH, fileName=str(path),
                                                  flags=pybullet.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=self.client)
            self.world.append(pybullet.createMultiBody(0, shape, physicsClientId=self.client))

    def set_q(self, q):
        for j, value in zip(self.joints, q):
            self.p.resetJointState(self.body, j, float(value), physicsClientId=self.client)

    def tcp_pose(self, q) -> np.ndarray:
        self.set_q(q)
        state = self.p.getLinkState(self.body, self.tcp, computeForwardKinematics=True, physicsClientId=self.client)
        pos, quat = state[4], state[5]
        pose = np.eye(4)
        pose[:3, :3] = np.asarray(self.p.getMatrixFromQuaternion(quat)).reshape(3, 3)
        pose[:3, 3] = pos
        return pose @ self.hand_from_tcp

    def touches_world(self, q) -> bool:
        self.set_q(q)
        self.p.performCollisionDetection(physicsClientId=self.client)
        return any(self.p.getClosestPoints(self.body, body, 0.0, physicsClientId=self.client) for body in self.world)

    def close(self):
        self.p.disconnect(self.client)


def check_box_scene(scene, clearance: float = 0.0) -> None:
    """A `box` scene: every object inside the box's interior, on its floor, free of its walls and of each other.

    The box's geometry comes from the artifact's own `params` (the environment config it was built from);
    the walls are rebuilt here as trimesh boxes, distances measured with fcl, the floor found by a ray cast
    into the stored obstacle mesh."""
    import fcl

    assert scene.attrs["environment"] == "box"
    env = scene.attrs["params"]["environment"]
    b, z0 = env["box"], env["table"]["top_z"]
    (x0, x1), (y0, y1), t = b["x_range"], b["y_range"], b["wall_thickness"]
    floor_top = z0 + b["floor_thickness"]

    def slab(lo, hi):
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        return trimesh.creation.box(extents=hi - lo, transform=trimesh.transformations.translation_matrix((lo + hi) / 2))

    def fcl_object(mesh):
        bvh = fcl.BVHModel()
        bvh.beginModel(len(mesh.vertices), len(mesh.faces))
        bvh.addSubModel(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64))
        bvh.endModel()
        return fcl.CollisionObject(bvh, fcl.Transform())

    walls = [slab((x0, y0, z0), (x1, y0 + t, z0 + b["wall_height"])),
             slab((x0, y1 - t, z0), (x1, y1, z0 + b["wall_height"])),
             slab((x1 - t, y0, z0), (x1, y1, z0 + b["back_wall_height"]))]
    objects, obstacle = world_meshes(scene)
    # the stored obstacle holds the walls and the floor
    assert obstacle.contains(np.array([w.centroid for w in walls] + [[(x0 + x1) / 2, 0.0, (z0 + floor_top) / 2]])).all()
    wall_handles = [fcl_object(w) for w in walls]
    handles = [fcl_object(m) for m in objects]
    for i, (mesh, handle) in enumerate(zip(objects, handles)):
        v = np.asarray(mesh.vertices)
        assert v[:, 0].min() >= x0 - 1e-5 and v[:, 0].max() <= x1 - t + 1e-5, f"object {i} sticks out in x"
        assert v[:, 1].min() >= y0 + t - 1e-5 and v[:, 1].max() <= y1 - t + 1e-5, f"object {i} sticks out in y"
        assert abs(v[:, 2].min() - floor_top) < 1e-4, f"object {i} floats or sinks"
        low = v[np.argmin(v[:, 2])]
        hit, _, _ = obstacle.ray.intersects_location([low + [0, 0, 0.05]], [[0, 0, -1.0]], multiple_hits=False)
        assert len(hit) == 1 and abs(hit[0, 2] - floor_top) < 1e-4, f"object {i} is not on the floor"
        for w in wall_handles:
            assert fcl.collide(handle, w, fcl.CollisionRequest(), fcl.CollisionResult()) == 0, f"object {i} hits a wall"
            assert fcl.distance(handle, w, fcl.DistanceRequest(), fcl.DistanceResult()) >= clearance - 1e-6
        for j in range(i):
            assert fcl.collide(handle, handles[j], fcl.CollisionRequest(), fcl.CollisionResult()) == 0, \
                f"objects {j},{i} touch"
