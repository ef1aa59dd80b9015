"""Environment objects in their own frames (components/collision/objects.py): the structures are built once per
mesh and process, and checking against a posed object gives what the world-frame copy gives."""
import fcl
import numpy as np
import pytest
import torch
import trimesh

from components.collision.checker import RobotCollisionChecker
from components.collision.objects import OBJECT_MODELS_KEPT, ObjectFrame
from components.collision.sdf import SceneDistanceField, SDFParams
from components.corpus.procedural import mug_arrays
from components.robot.model import RobotModel, RobotSpec
from components.robot.presets import panda_config


@pytest.fixture(scope="module")
def model():
    return RobotModel(RobotSpec.from_config(panda_config()))


def _pose(yaw: float, xyz) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    pose = np.eye(4)
    pose[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    pose[:3, 3] = xyz
    return pose


def _posed_mug(instance: str, pose: np.ndarray) -> tuple[trimesh.Trimesh, ObjectFrame]:
    vertices, faces = mug_arrays(instance)
    world = trimesh.Trimesh(vertices.astype(np.float64), faces, process=False)
    world.apply_transform(pose)
    return world, ObjectFrame(vertices, faces, pose)


def test_an_object_is_built_once_per_mesh_whatever_its_pose():
    vertices, faces = mug_arrays("mug/objects-test-a")
    a = ObjectFrame(vertices, faces, _pose(0.3, (0.5, 0.0, 0.1)))
    b = ObjectFrame(vertices.copy(), faces.copy(), _pose(2.0, (0.4, 0.2, 0.1)))
    other = ObjectFrame(*mug_arrays("mug/objects-test-b"), np.eye(4))
    assert a.model is b.model and a.model is not other.model
    assert a.model.bvh is b.model.bvh and a.model.closed
    assert a.rigid and not ObjectFrame(vertices, faces, np.diag([2.0, 1.0, 1.0, 1.0])).rigid
    assert not ObjectFrame(vertices, faces, np.diag([1.0, 1.0, -1.0, 1.0])).rigid  # a mirror
    moved = vertices.copy()
    moved[0, 0] += 1e-6  # a different mesh, however close: its own structures
    assert ObjectFrame(moved, faces, np.eye(4)).model is not a.model
    from components.resources import RESOURCES

    assert 3 <= RESOURCES.sizes()["object-models"] <= OBJECT_MODELS_KEPT


def test_a_posed_object_checks_as_its_world_frame_copy(model):
    """Gripper poses around a mug at a pose: collisions and distances against the object-frame BVH posed are those
    against a BVH of the world-frame mesh (distances to 1e-9 m); the checkers' inside tests agree too."""
    pose = _pose(0.7, (0.55, -0.1, 0.05))
    world, frame = _posed_mug("mug/objects-test-c", pose)
    plain = RobotCollisionChecker(model, [world])
    framed = RobotCollisionChecker(model, [world], object_frames=[frame])
    rng = np.random.default_rng(3)
    tcp = np.repeat(model.tcp_pose(model.q_start)[0].double().numpy()[None], 200, axis=0)
    tcp[:, :3, 3] = pose[:3, 3] + rng.uniform(-0.12, 0.12, (200, 3)) + [0.0, 0.0, 0.06]
    hits = plain.gripper_in_collision(tcp)
    assert 0 < hits.sum() < len(hits)
    np.testing.assert_array_equal(framed.gripper_in_collision(tcp), hits)
    box = fcl.CollisionObject(fcl.Box(0.02, 0.02, 0.02), fcl.Transform())
    request = fcl.DistanceRequest()
    for centre in pose[:3, 3] + rng.uniform(-0.15, 0.15, (30, 3)):
        box.setTransform(fcl.Transform(centre))
        d_plain = fcl.distance(box, plain.env_objects[0], request, fcl.DistanceResult())
        d_framed = fcl.distance(box, framed.env_objects[0], request, fcl.DistanceResult())
        assert abs(d_plain - d_framed) < 1e-9
    points = pose[:3, 3] + rng.uniform(-0.06, 0.06, (400, 1, 3)) + [0.0, 0.0, 0.05]
    inside = plain.inside_environment(points)
    assert inside.any() and not inside.all()
    np.testing.assert_array_equal(framed.inside_environment(points), inside)


def test_the_distance_field_of_posed_objects_is_the_world_frame_field(model):
    """The field built from the objects' own frames (their samples and inside tests kept per process) equals the
    one built from the world-frame copies to float32 rounding, and stays a lower bound of the exact distance."""
    meshes, frames = zip(*[_posed_mug(f"mug/objects-test-{i}", _pose(yaw, xyz))
                          for i, (yaw, xyz) in enumerate([(0.4, (0.5, 0.1, 0.05)), (2.5, (0.6, -0.15, 0.05))])])
    params = SDFParams(spacing=0.015, pad=0.1, band=0.05, sample_edge=0.005)
    plain = SceneDistanceField.from_meshes(list(meshes), params)
    framed = SceneDistanceField.from_meshes(list(meshes), params, frames=list(frames))
    np.testing.assert_allclose(framed.values_np, plain.values_np, atol=1e-6, rtol=0)
    assert (framed.values_np < 0).any()  # nodes inside a mug wall: the inside test ran in the object's frame
    rng = np.random.default_rng(0)
    points = np.concatenate([m.sample(300) + rng.normal(0, 0.02, (300, 3)) for m in meshes])
    bound = framed.lower_bound(torch.as_tensor(points, dtype=torch.float32)).double().numpy()
    exact = np.min([np.abs(trimesh.proximity.signed_distance(m, points)) for m in meshes], axis=0)
    assert (bound <= exact + 1e-6).all()
    with pytest.raises(ValueError, match="frames: 1 entries for 2 meshes"):
        SceneDistanceField.from_meshes(list(meshes), params, frames=list(frames[:1]))
