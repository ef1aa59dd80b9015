"""The `box` environment, read back independently: trimesh boxes for the walls, fcl for distances, ray casts."""
import copy

import fcl
import numpy as np
import pytest
import trimesh

from components.corpus import Corpus
from components.world.box import Box
from components.world.camera import Camera
from components.world.environment import make_environment, sample_scene, scene_seed
from tests.conftest import compose_config

CFG = compose_config(["+experiment=box_mugs"])
ENV = CFG["environment"]


@pytest.fixture(scope="module")
def corpus():
    return Corpus.from_config(CFG["corpus"])


def _fcl(mesh):
    bvh = fcl.BVHModel()
    bvh.beginModel(len(mesh.vertices), len(mesh.faces))
    bvh.addSubModel(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64))
    bvh.endModel()
    return fcl.CollisionObject(bvh, fcl.Transform())


def _slab(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return trimesh.creation.box(extents=hi - lo, transform=trimesh.transformations.translation_matrix((lo + hi) / 2))


def walls_from_config(env):
    """The three walls written from the config's text (not from components.world.box)."""
    b, z0 = env["box"], env["table"]["top_z"]
    (x0, x1), (y0, y1), t = b["x_range"], b["y_range"], b["wall_thickness"]
    return [_slab((x0, y0, z0), (x1, y0 + t, z0 + b["wall_height"])),
            _slab((x0, y1 - t, z0), (x1, y1, z0 + b["wall_height"])),
            _slab((x1 - t, y0, z0), (x1, y1, z0 + b["back_wall_height"]))]


def check_box_scene(scene, env, n):
    b, z0 = env["box"], env["table"]["top_z"]
    (x0, x1), (y0, y1), t = b["x_range"], b["y_range"], b["wall_thickness"]
    floor_top = z0 + b["floor_thickness"]
    assert scene.environment == "box" and len(scene.objects) == n
    obstacle = scene.obstacle_mesh()
    assert obstacle.is_watertight and obstacle.is_volume
    walls = walls_from_config(env)
    # The obstacle holds table, floor and walls: points in each part are inside it, the interior is not.
    probes = [w.centroid for w in walls] + [((x0 + x1) / 2, 0.0, (z0 + floor_top) / 2), (0.9, 0.4, z0 - 0.01)]
    assert obstacle.contains(np.array(probes)).all()
    assert not obstacle.contains(np.array([[(x0 + x1) / 2, 0.0, floor_top + 0.02]])).any()
    wall_objects = [_fcl(w) for w in walls]
    meshes = scene.object_meshes_world()
    for obj, mesh in zip(scene.objects, meshes):
        v = np.asarray(mesh.vertices)
        pose = obj.world_from_object
        np.testing.assert_array_equal(pose[2, :3], [0.0, 0.0, 1.0])  # upright (pure yaw)
        # inside the interior volume: between the side walls, in front of the back wall, on the floor
        assert v[:, 0].min() >= x0 - 1e-6 and v[:, 0].max() <= x1 - t + 1e-6
        assert v[:, 1].min() >= y0 + t - 1e-6 and v[:, 1].max() <= y1 - t + 1e-6
        assert abs(v[:, 2].min() - floor_top) <= 1e-6  # rests on the floor: neither sinks nor floats
        # the floor is under the object: a ray down from above its lowest vertex meets the obstacle there
        low = v[np.argmin(v[:, 2])]
        hit, _, _ = obstacle.ray.intersects_location([low + [0, 0, 0.05]], [[0, 0, -1.0]], multiple_hits=False)
        assert len(hit) == 1 and abs(hit[0, 2] - floor_top) < 1e-5
        handle = _fcl(mesh)
        for w in wall_objects:
            assert fcl.collide(handle, w, fcl.CollisionRequest(), fcl.CollisionResult()) == 0
            gap = fcl.distance(handle, w, fcl.DistanceRequest(), fcl.DistanceResult())
            assert gap >= env["clearance"] - 1e-6
        distances = np.linalg.norm(v - np.asarray(env["workspace"]["center"]), axis=1)
        assert distances.min() <= env["workspace"]["radius"]
    handles = [_fcl(m) for m in meshes]
    for i in range(n):
        for j in range(i + 1, n):
            assert fcl.collide(handles[i], handles[j], fcl.CollisionRequest(), fcl.CollisionResult()) == 0


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("split", ["train", "test"])
def test_objects_are_inside_the_box_on_its_floor_and_free(corpus, seed, split):
    scene = sample_scene(ENV, corpus, 3, split, scene_seed(0, split, seed))
    check_box_scene(scene, ENV, 3)


def test_box_holds_more_objects(corpus):
    for seed in range(3):
        check_box_scene(sample_scene(ENV, corpus, 5, "train", scene_seed(1, "train", seed)), ENV, 5)


def test_box_is_open_on_top_and_front_and_in_reach():
    box = make_environment(ENV)
    assert isinstance(box, Box)
    obstacle = trimesh.Trimesh(*box.obstacle_arrays(), process=False)
    b = ENV["box"]
    (x0, x1), (y0, y1) = b["x_range"], b["y_range"]
    floor_top = ENV["table"]["top_z"] + b["floor_thickness"]
    inside = np.array([(x0 + x1) / 2, 0.0, floor_top + 0.03])
    # rays from the interior: up (open top) and towards the robot (-x, open front) escape; +-y and +x
    # (low back wall, ray just above the floor) hit a wall
    directions = np.array([[0, 0, 1.0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0], [1.0, 0, 0]])
    hits = obstacle.ray.intersects_any(np.repeat(inside[None], 5, 0), directions)
    assert hits.tolist() == [False, False, True, True, True]
    # the whole box in the Panda's reach: its far interior corners within 0.85 m of the shoulder
    shoulder = np.array([0.0, 0.0, 0.333])
    corners = np.array([[x1 - b["wall_thickness"], y, floor_top] for y in (y0, y1)])
    assert np.linalg.norm(corners - shoulder, axis=1).max() < 0.85


def test_default_camera_sees_most_of_the_floor():
    """Ray cast from the default camera to a grid of floor points: the first hit is the point itself."""
    cam = CFG["camera"]
    camera = Camera.from_fov(cam["width"], cam["height"], cam["fov_y_deg"], cam["eye"], cam["target"], cam["up"])
    box = make_environment(ENV)
    obstacle = trimesh.Trimesh(*box.obstacle_arrays(), process=False)
    interior = box.config.box.interior()
    xs = np.linspace(interior.x_range[0] + 0.005, interior.x_range[1] - 0.005, 30)
    ys = np.linspace(interior.y_range[0] + 0.005, interior.y_range[1] - 0.005, 30)
    points = np.array([[x, y, box.support_z] for x in xs for y in ys])
    eye = camera.world_from_camera[:3, 3]
    directions = points - eye
    locations, ray_ids, _ = obstacle.ray.intersects_location(np.repeat(eye[None], len(points), 0), directions,
                                                             multiple_hits=False)
    first = np.full(len(points), np.inf)
    first[ray_ids] = np.linalg.norm(locations - eye, axis=1)
    visible = np.abs(first - np.linalg.norm(directions, axis=1)) < 1e-4
    # and inside the image
    local = (points - eye) @ camera.world_from_camera[:3, :3]
    u = camera.fx * local[:, 0] / local[:, 2] + camera.cx
    v = camera.fy * local[:, 1] / local[:, 2] + camera.cy
    in_image = (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
    assert in_image.all()
    assert visible.mean() >= 0.8, visible.mean()


def test_sample_is_deterministic(corpus):
    a = sample_scene(ENV, corpus, 3, "train", 123)
    b = sample_scene(ENV, corpus, 3, "train", 123)
    for oa, ob in zip(a.objects, b.objects):
        assert oa.id == ob.id
        np.testing.assert_array_equal(oa.world_from_object, ob.world_from_object)


@pytest.mark.parametrize("change,key", [
    ({"box": None}, "environment.box"),
    ({"box.wall_thickness": -1.0}, "environment.box.wall_thickness"),
    ({"box.back_wall_height": 0.005}, "back_wall_height"),
    ({"box.x_range": [0.2, 0.6]}, "must stand on the table"),
    ({"clearance": -0.1}, "environment.clearance"),
])
def test_bad_config_names_the_key(change, key):
    env = copy.deepcopy(ENV)
    for dotted, value in change.items():
        node = env
        *path, last = dotted.split(".")
        for p in path:
            node = node[p]
        node[last] = value
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        make_environment(env)


def test_impossible_placement_fails_clearly(corpus):
    env = copy.deepcopy(ENV)
    env["max_attempts"] = 20
    with pytest.raises(RuntimeError, match="could not place object .* of scene.n_objects=40"):
        sample_scene(env, corpus, 40, "train", 0)
