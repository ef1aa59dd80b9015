"""The ik stage's answer for a goal depends on the goal and `ik.seed`, not on the scene it came with."""
import numpy as np

from components.robot.model import RobotModel, RobotSpec
from components.robot.presets import panda_config
from pipeline.engine.stage import RunContext
from pipeline.stages import REGISTRY


class FakeArtifact:
    def __init__(self, key: str, attrs: dict, arrays: dict):
        self.key, self.attrs, self._arrays = key, attrs, arrays

    def __getitem__(self, name):
        return self._arrays[name]


def test_ik_answer_does_not_depend_on_the_scene_key():
    robot = panda_config()
    model = RobotModel(RobotSpec.from_config(robot))
    goals = model.tcp_pose(model.random_configurations(40, seed=5)).numpy()
    goals[:, 0, 3] += 0.25  # move some goals out of reach from q_start, so that restarts decide them
    ik = REGISTRY["ik"]
    params = {"ik": {"max_iterations": 60, "restarts": 8, "seed": 0}}
    ctx = RunContext()

    def solve(scene_key: str, poses, ik_params=params):
        inputs = {"scene": FakeArtifact(scene_key, {"robot": robot}, {}),
                  "grasps": FakeArtifact("grasps-of-" + scene_key, {}, {"pose": poses})}
        return ik.fn(ik_params, inputs, ctx).arrays

    a, b = solve("scene-a", goals), solve("scene-b", goals)
    assert a["ok"].any() and not a["ok"].all()  # both kinds of answer occur
    assert a["q"].tobytes() == b["q"].tobytes() and (a["ok"] == b["ok"]).all()
    mixed = solve("scene-c", np.concatenate([goals[20:], goals[:20]]))  # other batch mates, other order
    assert (mixed["ok"] == np.concatenate([a["ok"][20:], a["ok"][:20]])).all()
    # A config without `ik.seed` (one written before version 3) means seed 0.
    assert (solve("scene-a", goals, {"ik": {"max_iterations": 60, "restarts": 8}})["q"].tobytes() == a["q"].tobytes())


def test_a_scene_checker_is_kept_per_thread(monkeypatch):
    """prune and plan_check of a scene share its checker in one thread; another thread (executor=threads) gets
    its own, since a checker moves its fcl objects for every test."""
    import threading

    import components.collision as collision
    import pipeline.stages as stages

    class Geometry:
        objects = []

        def obstacle_parts(self):
            return []

        def object_meshes_world(self):
            return []

    monkeypatch.setattr(stages, "robot_model", lambda scene, device: object())
    monkeypatch.setattr(stages, "scene_geometry", lambda scene: Geometry())
    monkeypatch.setattr(collision, "RobotCollisionChecker", lambda model, meshes, object_frames=None: object())
    scene = FakeArtifact("scene-of-the-thread-test", {}, {})
    first = stages.collision_checker(scene)
    assert stages.collision_checker(scene) is first
    other = []
    thread = threading.Thread(target=lambda: other.append(stages.collision_checker(scene)))
    thread.start()
    thread.join()
    assert other and other[0] is not first
