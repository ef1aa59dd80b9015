"""Stage adapters: each reads its params and input artifacts, calls one component, returns arrays.

The engine knows nothing of robots; the components know nothing of Dask or Zarr; this file is the seam."""
from __future__ import annotations

import time

import numpy as np

from components.resources import RESOURCES
from pipeline.engine.keys import canonical_json, derive_seed
from pipeline.engine.stage import ArtifactView, Registry, RunContext, StageOutput


def _set_torch_threads(n: int) -> None:
    """Before each task: torch's intra-op threads, so that concurrent tasks share the cores."""
    import torch

    if torch.get_num_threads() != n:
        torch.set_num_threads(n)


# The application's stages, as the engine sees them (pipeline/engine; workers import this module through
# REGISTRY_REF). STAGES is the same registry under the name the benchmarks and tests read it by.
REGISTRY = Registry(thread_hook=_set_torch_threads)
REGISTRY_REF = "pipeline.stages:REGISTRY"
STAGES = REGISTRY
register = REGISTRY.register

# ---------------------------------------------------------------- helpers shared by adapters


def camera_from_config(cfg: dict):
    from components.world.camera import Camera

    camera = Camera.from_fov(cfg["width"], cfg["height"], cfg["fov_y_deg"], cfg["eye"], cfg["target"], cfg["up"])
    overrides = {k: float(cfg[k]) for k in ("fx", "fy", "cx", "cy") if cfg.get(k) is not None}
    if overrides:
        import dataclasses

        camera = dataclasses.replace(camera, **overrides)
    return camera


def scene_geometry(scene: ArtifactView):
    """Rebuild the SceneGeometry a component needs from a `scene` artifact."""
    from components.world.scene import SceneGeometry, SceneObject

    poses = scene["object_poses"]
    objects = [SceneObject(o["id"], o["class"], o["split"], scene[f"meshes/{i}/vertices"],
                           scene[f"meshes/{i}/faces"], poses[i]) for i, o in enumerate(scene.attrs["objects"])]
    reference = {}
    if "reference_obstacle/vertices" in scene:  # environments that vary per scene (varied_tabletop)
        reference = {"reference_obstacle_vertices": scene["reference_obstacle/vertices"],
                     "reference_obstacle_faces": scene["reference_obstacle/faces"]}
    return SceneGeometry(scene.attrs["environment"], objects, scene["obstacle/vertices"], scene["obstacle/faces"],
                         **reference)


def scene_camera(scene: ArtifactView):
    from components.world.camera import Camera

    return Camera.from_dict(scene.attrs["camera"])


PROPOSAL = ("proposal",)  # one entry per grasp proposal of the scene, in the grasps artifact's order
PIXELS = ("v", "u")  # image rows, columns


def robot_model(scene: ArtifactView, device: str = "cpu"):
    """The scene's robot, built once per thread (URDF parse and kinematic chain: ~0.1 s, paid by ik,
    prune and plan_check of every scene otherwise). Per thread, not per process: the model carries
    torch state that concurrent tasks should not share."""
    from components.robot.model import RobotModel, RobotSpec

    key = (canonical_json(scene.attrs["robot"]), str(device))
    return RESOURCES.per_thread("robot-models", 4).get_or_build(
        key, lambda: RobotModel(RobotSpec.from_config(scene.attrs["robot"]), device=device))


def collision_checker(scene: ArtifactView, device: str = "cpu", collision: dict | None = None):
    """The checker `collision` names: exact (FCL on the meshes) or fast (spheres + distance field in front
    of the exact one; identical results). The last few are kept per process and thread: prune and plan_check of
    one scene share one (its distance field and sphere fit are the expensive part)."""
    from components.collision import RobotCollisionChecker
    from components.collision.fast import FastCollisionChecker, FastParams

    collision = collision or {"name": "exact"}
    name = collision.get("name", "exact")
    if name not in ("exact", "fast"):
        raise ValueError(f"collision={name!r} is not one of exact, fast")
    def build():
        model = robot_model(scene, device)
        if name == "exact":  # the objects' BVHs in their own frames: built once per process and corpus object
            from components.collision.objects import ObjectFrame

            geometry = scene_geometry(scene)
            obstacle = geometry.obstacle_parts()  # tabletop, box: one part, the mesh
            objects = [ObjectFrame(o.vertices, o.faces, o.world_from_object) for o in geometry.objects]
            frames = [None] * len(obstacle) + [f if f.rigid else None for f in objects]  # else the posed copy's
            return RobotCollisionChecker(model, obstacle + geometry.object_meshes_world(), object_frames=frames)
        # in front of the scene's exact checker, built once (prune has usually built it already), on its meshes
        exact = collision_checker(scene, device, {"name": "exact"})
        return FastCollisionChecker(model, exact.environment, FastParams.from_dict(collision), exact=exact)

    # per thread, as robot models: a checker moves its fcl objects for every test (setTransform, then collide or
    # distance), so two tasks of one process (executor=threads, e.g. two planners of one scene in a sweep) must
    # not share one
    return RESOURCES.per_thread("collision-checkers", 4).get_or_build(
        (scene.key, str(device), canonical_json(collision)), build)


# ---------------------------------------------------------------- per-scene stages (registration order = DAG order)


_LABEL_IMPORTS = ("torch", "trimesh", "fcl", "scipy.spatial", "pytorch_kinematics", "components.robot.model",
                  "components.robot.ik", "components.collision.fast", "components.planning.snap",
                  "components.planning.multi", "components.planning.depth", "components.planning.prune",
                  "components.planning.noise", "components.planning.registry")


@register("scene", "2", reads=("environment", "corpus", "robot", "camera", "scene.n_objects", "seed"),
          imports=("trimesh", "fcl", "components.corpus", "components.world"),
          dims={"object_poses": ("object", "row", "col"), "*vertices": ("vertex", "xyz"), "*faces": ("face", "corner")})
def scene_stage(params: dict, inputs: dict, ctx: RunContext) -> StageOutput:
    from components.corpus import Corpus
    from components.robot.model import RobotSpec
    from components.world import sample_scene, scene_seed

    corpus = Corpus.from_config(params["corpus"])
    seed = scene_seed(params["seed"], params["split"], params["index"])
    # Validation scenes (role "val", split "train") draw objects from the corpus's val pool where it has one,
    # so that a threshold calibrated on them meets objects it never saw, as the test scenes do.
    role = params.get("role", params["split"])
    pool = "val" if role == "val" and corpus.has_val_pool else params["split"]
    geometry = sample_scene(params["environment"], corpus, params["scene.n_objects"], pool, seed)
    camera = camera_from_config(params["camera"])
    reference = geometry.reference_obstacle_arrays()
    arrays = {"object_poses": np.stack([o.world_from_object for o in geometry.objects]).astype(np.float64),
              "obstacle/vertices": geometry.obstacle_vertices.astype(np.float32),
              "obstacle/faces": geometry.obstacle_faces.astype(np.int32),
              # The environment at its nominal setting, without distractors: reference labels use it.
              "reference_obstacle/vertices": reference[0].astype(np.float32),
              "reference_obstacle/faces": reference[1].astype(np.int32)}
    for i, obj in enumerate(geometry.objects):
        arrays[f"meshes/{i}/vertices"] = obj.vertices.astype(np.float32)
        arrays[f"meshes/{i}/faces"] = obj.faces.astype(np.int32)
    attrs = {"environment": geometry.environment, "camera": camera.to_dict(),
             "robot": RobotSpec.from_config(params["robot"]).to_attrs(),
             # `split` is the scene's (train for validation scenes); `pool` the corpus pool the object came from
             "objects": [{"id": o.id, "class": o.cls, "split": params["split"], "pool": o.split}
                         for o in geometry.objects],
             "role": role,
             "seed": seed,
             # real-mesh corpora with corpus.skip_bad=true: the files skipped (path, reason)
             "corpus_skipped": [{"path": path, "reason": reason} for path, reason in corpus.skipped]}
    return StageOutput(arrays, attrs)


@register("grasps", "1", reads=("grasps",), inputs=("scene",), imports=("components.grasps.sampler",),
          dims={"uv": ("proposal", "uv_axis"), "point": ("proposal", "xyz"), "normal": ("proposal", "xyz"),
                "pose": ("proposal", "row", "col"), "*": PROPOSAL})
def grasps_stage(params: dict, inputs: dict, ctx: RunContext) -> StageOutput:
    from components.grasps import GraspParams, propose_grasps

    scene = inputs["scene"]
    grasp_params = GraspParams.from_dict(params["grasps"])
    proposals = propose_grasps(scene_geometry(scene), scene_camera(scene), grasp_params,
                               seed=derive_seed("grasps", scene.key))
    arrays = {"uv": proposals.uv.astype(np.int32), "theta": proposals.theta.astype(np.float32),
              "sigma": proposals.sigma.astype(np.float32), "normal": proposals.normal.astype(np.float32),
              "object_index": proposals.object_index.astype(np.int16), "pose": proposals.pose.astype(np.float64),
              "point": proposals.point.astype(np.float64), "score": proposals.score.astype(np.float32)}
    return StageOutput(arrays, {"n_proposals": int(proposals.uv.shape[0])})


def ik_restart_seed(ik: dict, purpose: str = "ik") -> int:
    """The seed of the IK's restart sequence: `ik.seed` alone, the same for every scene (v3 of the ik stage;
    v2 drew it from each scene's grasps key). So a label is a function of the scene and its grasp, not of
    a per-scene draw: on varied_tabletop 6.8% of the v2 labels flipped with that draw (docs/experiments.md,
    session 11), noise no network could learn; and scenes can share one IK batch."""
    return derive_seed(purpose, int(ik.get("seed", 0))) % (2**31)


@register("ik", "3", reads=("ik",), inputs=("scene", "grasps"), imports=_LABEL_IMPORTS,
          dims={"q": ("proposal", "joint"), "*": PROPOSAL})
def ik_stage(params: dict, inputs: dict, ctx: RunContext) -> StageOutput:
    from components.robot.ik import IKParams, solve_ik

    ik_params = IKParams.from_dict({**params["ik"], "seed": ik_restart_seed(params["ik"])})
    start = time.perf_counter()
    result = solve_ik(robot_model(inputs["scene"], ctx.device), inputs["grasps"]["pose"], ik_params)
    return StageOutput({"q": result.q.astype(np.float32), "ok": result.ok.astype(bool),
                        "position_error": result.position_error.astype(np.float32),
                        "rotation_error": result.rotation_error.astype(np.float32)},
                       {"n_ok": int(result.ok.sum()), "solve_seconds": time.perf_counter() - start,
                        "position_tolerance": ik_params.position_tolerance,
                        "rotation_tolerance": ik_params.rotation_tolerance})


@register("prune", "4", reads=(), inputs=("scene", "grasps"), imports=_LABEL_IMPORTS, dims={"*": PROPOSAL})
def prune_stage(params: dict, inputs: dict, ctx: RunContext) -> StageOutput:
    """The open gripper at each grasp pose against the scene, by the exact checker: what `collision`
    says does not change it (the fast checker prunes with the exact one), so its key holds no setting.
    plan_check's fast checker reuses this exact checker (collision_checker's cache)."""
    from components.planning import prune_gripper

    checker = collision_checker(inputs["scene"], ctx.device, {"name": "exact"})
    in_collision = prune_gripper(checker, inputs["grasps"]["pose"])
    return StageOutput({"gripper_in_collision": in_collision.astype(bool)},
                       {"n_pruned": int(in_collision.sum()), "collision": "exact"})


def _planner_reads(input_name: str):
    """optional_inputs predicate: does the chosen planner read this per-scene input (prune or render)?"""
    def reads(params: dict) -> bool:
        from components.planning.registry import planner_spec

        return planner_spec(params["planner"]).extra_input == input_name
    return reads


def _label_params(subtrees: tuple[str, ...]):
    def cut(params: dict) -> dict:
        from components.planning.registry import label_params

        return label_params(params, subtrees)
    return cut


def _check_planner(planner: dict) -> tuple[str, dict]:
    from components.planning.registry import planner_spec

    planner = dict(planner)
    planner_spec(planner)  # an unknown name is refused, naming the known ones
    name = planner.pop("name")
    return name, planner


def _multi_candidates(model, params: dict, ik, grasps):
    """ik's solution plus K more per grasp, for the multi-solution planners (seeded like ik's restarts, by
    `ik.seed` alone, so plan_check and reference see the same candidates)."""
    from components.planning import candidate_solutions
    from components.robot.ik import IKParams, solve_ik_multi

    k = int(params["planner"].get("k", 8))
    ik_params = IKParams.from_dict({**params["ik"], "seed": ik_restart_seed(params["ik"], "ik_multi")})
    multi = solve_ik_multi(model, grasps["pose"], k, ik_params)
    q_cands, ok_cands = candidate_solutions(ik["q"], ik["ok"], multi.q, multi.ok)
    return q_cands, ok_cands, k, float(multi.seconds)


def _checker_labels(name: str, planner: dict, checker, q_start, ik_q, ik_ok, pruned, candidates):
    """(PlanCheckResult, attrs) of a collision-checker planner (snap, ik_any_free, snap_multi)."""
    from components.planning import SnapParams, ik_any_free_plan_check, snap_multi_plan_check, snap_plan_check

    planner = {k: v for k, v in planner.items() if k != "k"}
    if name == "snap":
        snap = SnapParams.from_dict(planner)
        result = snap_plan_check(checker, q_start, ik_q, ik_ok, pruned, snap)
        attrs = {"max_joint_step": float(snap.max_joint_step), "continuous": bool(snap.continuous)}
        if result.continuous_stats is not None:  # its seconds are the run's, not the artifact's: to the manifest
            stats = dict(result.continuous_stats)
            attrs["continuous_seconds"] = float(stats.pop("seconds"))
            attrs["continuous_stats"] = {**stats, "codes": {str(c): int((result.continuous == c).sum()) for c in range(4)}}
        return result, attrs
    q_cands, ok_cands = candidates
    if name == "ik_any_free":
        planner.pop("max_joint_step", None)  # no path: the goal configuration alone
        if planner:
            raise ValueError(f"ik_any_free params: unknown keys {sorted(planner)}")
        return ik_any_free_plan_check(checker, q_cands, ok_cands, pruned), {"waypoints": 1}
    if any(k.startswith("continuous") for k in planner):
        raise ValueError(f"planner.{next(k for k in planner if k.startswith('continuous'))}: the continuous-time "
                         "proof is the snap planner's; snap_multi checks its paths at the waypoints")
    snap = SnapParams.from_dict({**planner, "continuous": False})
    return (snap_multi_plan_check(checker, q_start, q_cands, ok_cands, pruned, snap),
            {"max_joint_step": float(snap.max_joint_step)})


@register("plan_check", "5", reads=("planner", "collision", "ik"), inputs=("scene", "grasps", "ik"),
          optional_inputs={"prune": _planner_reads("prune"), "render": _planner_reads("render")},
          imports=_LABEL_IMPORTS, key_params=_label_params(("collision", "ik")),
          dims={"q": ("proposal", "joint"), "*": PROPOSAL})
def plan_check_stage(params: dict, inputs: dict, ctx: RunContext) -> StageOutput:
    """The label, by the planner `planner.name` names (components/planning); depth_snap has the render
    as an input instead of prune and reads only its depth, the scene's camera and robot, and ik."""
    from components.planning import DepthSnapParams, depth_snap_plan_check, label_noise

    name, planner = _check_planner(params["planner"])
    scene, ik = inputs["scene"], inputs["ik"]
    q_start = np.asarray(scene.attrs["robot"]["q_start"], dtype=np.float32)
    arrays, attrs = {}, {"planner": name}
    if name == "depth_snap":
        depth_params = DepthSnapParams.from_dict(planner)
        result = depth_snap_plan_check(robot_model(scene, ctx.device), inputs["render"]["depth"], scene_camera(scene),
                                       q_start, ik["q"], ik["ok"], depth_params)
        attrs.update(max_joint_step=float(depth_params.max_joint_step), thickness=float(depth_params.thickness),
                     voxel=float(depth_params.voxel))
    else:
        checker = collision_checker(scene, ctx.device, params["collision"])
        pruned = inputs["prune"]["gripper_in_collision"]
        attrs["collision"] = params["collision"]["name"]
        candidates = None
        if name != "snap":
            q_cands, ok_cands, k, multi_seconds = _multi_candidates(checker.model, params, ik, inputs["grasps"])
            candidates = (q_cands, ok_cands)
            attrs.update(k=k, n_candidates=int(ok_cands.sum()), ik_multi_seconds=multi_seconds)
        result, planner_attrs = _checker_labels(name, planner, checker, q_start, ik["q"], ik["ok"], pruned, candidates)
        attrs.update(planner_attrs)
        if result.solution is not None:
            arrays.update(solution=result.solution.astype(np.int16), q=result.q.astype(np.float32))
    positions = np.asarray(inputs["grasps"]["pose"])[:, :3, 3]
    attrs.update(label_noise=label_noise(positions, result.reachable, k=8), label_noise_k=8,
                 label_noise_space="tcp_position",
                 reason_counts={str(r): int((result.reason == r).sum()) for r in range(4)},
                 label_seconds=float(result.seconds))
    if result.continuous is not None:  # 0 no free path at the waypoints, 1 proven between them, 2 touching, 3 unproven
        arrays["continuous"] = result.continuous.astype(np.uint8)
    arrays.update(reachable=result.reachable.astype(bool), reason=result.reason.astype(np.uint8),
                  first_collision=result.first_collision.astype(np.int32), n_waypoints=result.n_waypoints.astype(np.int32))
    return StageOutput(arrays, attrs)


@register("reference", "3", reads=("planner", "ik"), inputs=("scene", "grasps", "ik"),
          groups=("val", "test"), imports=_LABEL_IMPORTS, key_params=_label_params(("ik",)),
          dims={"*": PROPOSAL})
def reference_stage(params: dict, inputs: dict, ctx: RunContext) -> StageOutput:
    """Reference labels: each proposal labelled again by the same planner and IK solutions with its own
    object alone in the environment's nominal setting (no other object, no distractor). A proposal whose
    label differs from plan_check's is scene-dependent: only the rest of the scene decides it. The
    reference label is also a baseline prediction (the scene-blind oracle). depth_snap plans on the depth
    image, which has no object-alone version: it gets the snap planner's reference (same step). The
    exact checker runs here whatever `collision` says (the fast one gives the same labels); the fast one's
    bounds only stand in front of the continuous-time proof's exact distances."""
    from components.collision import RobotCollisionChecker
    from components.planning import prune_gripper

    name, planner = _check_planner(params["planner"])
    if name == "depth_snap":
        # its labels are not proven between waypoints (it plans on the depth image): neither are these
        name, planner = "snap", {"max_joint_step": planner["max_joint_step"], "continuous": False}
    scene, grasps, ik = inputs["scene"], inputs["grasps"], inputs["ik"]
    geometry = scene_geometry(scene)
    model = robot_model(scene, ctx.device)
    q_start = np.asarray(scene.attrs["robot"]["q_start"], dtype=np.float32)
    poses = np.asarray(grasps["pose"], dtype=np.float64)
    owner = np.asarray(grasps["object_index"], dtype=np.int64)
    q, ok = np.asarray(ik["q"], dtype=np.float32), np.asarray(ik["ok"], dtype=bool)
    m = len(owner)
    candidates = _multi_candidates(model, params, ik, grasps) if name != "snap" else None
    reachable = np.zeros(m, dtype=bool)
    reason = np.zeros(m, dtype=np.uint8)
    started = time.perf_counter()
    reference_parts = geometry.reference_obstacle_parts()  # tabletop, box: one part, the obstacle itself
    object_meshes = geometry.object_meshes_world()
    for i in np.unique(owner):
        rows = np.flatnonzero(owner == i)
        checker = RobotCollisionChecker(model, reference_parts + [object_meshes[int(i)]])
        pruned = prune_gripper(checker, poses[rows])
        if name == "snap" and planner.get("continuous", True):
            # the continuous-time proof needs the sphere / distance-field bounds in front of FCL distances
            # (exact distances alone cost ~30 s a scene); the labels are the same either way
            from components.collision.fast import FastCollisionChecker

            checker = FastCollisionChecker(model, checker.environment, exact=checker)
        subset = None if candidates is None else (candidates[0][rows], candidates[1][rows])
        result, _ = _checker_labels(name, planner, checker, q_start, q[rows], ok[rows], pruned, subset)
        reachable[rows], reason[rows] = result.reachable, result.reason
    return StageOutput({"reachable": reachable, "reason": reason},
                       {"planner": name, "environment": "reference (own object alone, nominal environment)",
                        "reason_counts": {str(r): int((reason == r).sum()) for r in range(4)},
                        "label_seconds": time.perf_counter() - started})


def without_late_options(settings: dict | None, late: dict) -> dict | None:
    """`settings` less the options added after runs were made (`late`: name -> its "off" value) where they are off,
    so that a key or attrs holding them are those of the runs made before each option."""
    if settings is None:
        return None
    return {k: v for k, v in settings.items() if not (k in late and v == late[k])}


# Noise settings added after runs were made, left out of render's key and attrs where off.
NOISE_LATE_OPTIONS = {"sensor_width_px": 0}


def _render_key_params(params: dict) -> dict:
    return {**params, "noise": without_late_options(params["noise"], NOISE_LATE_OPTIONS)}


@register("render", "2", reads=("render", "noise"), inputs=("scene",),
          imports=("pybullet", "components.render.depth", "components.render.noise"),
          key_params=_render_key_params, dims={"*": PIXELS})
def render_stage(params: dict, inputs: dict, ctx: RunContext) -> StageOutput:
    from components.render.depth import render_depths
    from components.render.noise import apply_noise, resolve_noise, sensor_factor

    scene = inputs["scene"]
    r = params["render"]
    # a late option absent from the key params is at its "off" value (_render_key_params), not at the default
    config = {**NOISE_LATE_OPTIONS, **params["noise"]} if params["noise"].get("name") == "kinect" else params["noise"]
    noise = resolve_noise(config)  # before rendering: a bad noise key fails at once
    camera = scene_camera(scene)
    k = sensor_factor(config, camera.width)
    # a sensor finer than the image (noise.sensor_width_px): the model runs on the scene at the sensor's size too
    cameras = [camera, camera.scaled(k)] if k > 1 else [camera]
    depth, *finer = render_depths(scene_geometry(scene), cameras, r["backend"], r["near"], r["far"])
    sensor = finer[0] if finer else None
    arrays = {"depth": depth.astype(np.float32)}
    if noise is not None:
        # The noise depends on the scene only (not on its own parameters), so models compare on equal draws.
        arrays = {"depth": apply_noise(depth, noise, derive_seed("noise", scene.key), sensor_depth=sensor),
                  "depth_clean": depth.astype(np.float32)}
    return StageOutput(arrays, {"noise": without_late_options(noise, NOISE_LATE_OPTIONS), "backend": r["backend"]})


@register("encode", "1", reads=(), inputs=("render", "grasps", "plan_check"), imports=("components.learn.encode",),
          dims={"x": ("channel", *PIXELS), "*": PIXELS})
def encode_stage(params: dict, inputs: dict, ctx: RunContext) -> StageOutput:
    from components.learn.encode import encode_scene

    g = inputs["grasps"]
    encoded = encode_scene(inputs["render"]["depth"], g["uv"], g["theta"], g["sigma"], g["normal"],
                           inputs["plan_check"]["reachable"])
    return StageOutput({"x": encoded.x, "y": encoded.y, "mask": encoded.mask},
                       {"n_proposals": int(encoded.mask.sum()), "n_reachable": int(encoded.y.sum())})


def _path_key_params(params: dict) -> dict:
    """path's params: the resolved path-channel settings and whether the depth is blanked, nothing else of the
    model (its width or architecture, a replicate, the per-pixel twin share one scene's path channels)."""
    model = params["model"]
    return {"model": {"path_channels": path_settings(path_channel_params(model)),
                      "blank_depth": bool(model.get("blank_depth", False))}}


@register("path", "1", reads=("model",), inputs=("scene", "grasps", "ik", "render"),
          imports=("components.learn.path_channels", "components.planning.depth"),
          key_params=_path_key_params, runs_when=lambda p: _reads_path(p),  # (defined below)
          dims={"channels": ("proposal", "channel")})
def path_stage(params: dict, inputs: dict, ctx: RunContext) -> StageOutput:
    """The path channels of one scene (components/learn/path_channels.py): the straight path to each solved
    proposal's IK goal against the depth image as the model sees it (encode's depth channel: the rendered
    depth, zeros for the depth-blanked baseline). Per scene, so that the scenes' channels are computed in
    parallel, once, and shared by train, evaluate and every model that reads them with the same settings.
    `channels` [m, C]: each proposal's values (grasps order; 0 for a goal without IK solution), which train and
    evaluate place at its pixel (path_channels' image; the rest is 0)."""
    from components.learn.path_channels import PathChannelParams, path_channel_values
    from components.planning.depth import DepthRobot

    model = params["model"]
    path_params = PathChannelParams(**model["path_channels"])
    scene, grasps, ik = inputs["scene"], inputs["grasps"], inputs["ik"]
    # encode's depth channel is the rendered depth as float32; the depth-blanked baseline sees zeros
    depth = np.array(inputs["render"]["depth"], dtype=np.float32)  # a copy: a store's arrays may be read-only
    if model["blank_depth"]:
        depth = np.zeros_like(depth)
    robot = RESOURCES.per_thread("depth-robots", 2).get_or_build(  # its sphere fit: ~1 s, once per robot and fit
        canonical_json([scene.attrs["robot"], path_params.hand_protrusion]),
        lambda: DepthRobot(robot_model(scene), None, path_params.hand_fit()))
    started = time.perf_counter()
    channels = path_channel_values(depth, scene_camera(scene), robot, scene.attrs["robot"]["q_start"], grasps["uv"],
                                   ik["q"], ik["ok"], path_params)  # [m, C]
    return StageOutput({"channels": channels},
                       {"n_channels": int(path_params.n_channels), "path_seconds": time.perf_counter() - started})


# ---------------------------------------------------------------- aggregate stages


MODEL_ARCHITECTURE_KEYS = ("arch", "pixel_path", "context_channels", "pixel_hidden", "proposal_pixels",
                           "point_features", "scan_channels", "scan_spread", "crop_size",
                           "context_dropout", "path_points")


def keep_best_metric(train: dict, has_val: bool) -> str | None:
    """`train.keep_best` checked: None (the last epoch's weights) or the validation metric that picks the epoch."""
    from components.learn.params import BEST_METRICS

    metric = train.get("keep_best")
    if metric in (None, False):
        return None
    if metric not in BEST_METRICS:
        raise ValueError(f"train.keep_best must be one of {', '.join(BEST_METRICS)} (or null), got {metric!r}")
    if not has_val:
        raise ValueError("train.keep_best needs validation scenes (scene.n_val > 0) to choose the epoch")
    return str(metric)


def patience_epochs(train: dict, keep_best: str | None) -> int | None:
    """`train.patience` checked: None (train every epoch) or the epochs without a better `keep_best` after which
    training stops."""
    patience = train.get("patience")
    if patience is None:
        return None
    if isinstance(patience, bool) or not isinstance(patience, int) or patience < 1:
        raise ValueError(f"train.patience must be an integer >= 1 (or null), got {patience!r}")
    if keep_best is None:
        raise ValueError("train.patience needs train.keep_best (the validation metric that must improve)")
    return patience


# `model.path_samples=N` (configurations along each path, a multiple of 4; 32 in conf/model/fcn_pixel.yaml since
# session 27), `+model.path_footprint=arm` (none | all | arm: which spheres' gap reads their image footprint) and
# `model.path_clearance` (a third group of channels: the spheres' 3D clearance from the visible surfaces; true in
# conf/model/fcn_pixel.yaml): components/learn/path_channels.py; absent (another model's file, or a run made before
# the key), PathChannelParams' defaults (8, none, false). Checked whatever
# model.path_channels says, read only where it is true (the default model's file sets path_clearance, and
# `model.path_channels=false` must still give the seed's channels).
# `+model.path_hole_window=9` (odd pixels; 0 off): holes in the depth image read as the nearest return within that
# window before the channels are computed (session 23, for the Kinect model's invalidated edges).
# `model.path_points=true`: a fourth group, where in the image each quarter's arm and hand spheres come nearest
# the surfaces, which the default model (fcn_pixel) reads its own features at (session 24).
# `+model.path_hand_protrusion=0.01` (metres; 0 off): the gripper links' spheres from a tighter fit of their own
# (session 31; the arm's keep collision=fast's 2 cm).
PATH_CHANNEL_KEYS = {"path_samples": "samples", "path_footprint": "footprint", "path_clearance": "clearance",
                     "path_hole_window": "hole_window", "path_points": "points",
                     "path_hand_protrusion": "hand_protrusion"}
# the options added after runs were made (name -> "off"): absent from keys and attrs when off
PATH_LATE_OPTIONS = {"hole_window": 0, "points": False, "hand_protrusion": 0.0}


def path_settings(path_params) -> dict:
    """A PathChannelParams as the path key and the train artifact hold it: its fields, less the late options
    (PATH_LATE_OPTIONS) where off, so that runs made before those options keep their keys and bytes."""
    from dataclasses import asdict

    return without_late_options(asdict(path_params), PATH_LATE_OPTIONS)


def path_channel_params(model: dict):
    """The PathChannelParams of a model subtree with `model.path_channels`, or None without; bad settings raise
    naming the key."""
    from components.learn.path_params import FOOTPRINT_MODES, PathChannelParams

    defaults = PathChannelParams()
    samples, footprint, clearance, hole_window, points, hand_protrusion = (
        model.get(key, getattr(defaults, field)) for key, field in PATH_CHANNEL_KEYS.items())
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 4 or samples % 4:
        raise ValueError(f"model.path_samples must be a positive multiple of 4 (the path's 4 parts), got {samples!r}")
    if footprint not in FOOTPRINT_MODES:
        raise ValueError(f"model.path_footprint must be one of {', '.join(FOOTPRINT_MODES)}, got {footprint!r}")
    if not isinstance(clearance, bool):
        raise ValueError(f"model.path_clearance must be true or false, got {clearance!r}")
    if isinstance(hole_window, bool) or not isinstance(hole_window, int) or hole_window < 0 \
            or (hole_window and hole_window % 2 == 0):
        raise ValueError(f"model.path_hole_window must be 0 (off) or an odd number of pixels, got {hole_window!r}")
    if not isinstance(points, bool):
        raise ValueError(f"model.path_points must be true or false, got {points!r}")
    if isinstance(hand_protrusion, bool) or not isinstance(hand_protrusion, (int, float)) \
            or not 0 <= hand_protrusion <= 0.05:
        raise ValueError(f"model.path_hand_protrusion must be 0 (off) or metres in (0, 0.05], got {hand_protrusion!r}")
    if points and not model.get("path_channels", False):
        raise ValueError("model.path_points=true needs model.path_channels=true (the points are the path channels' "
                         "fourth group)")
    if not model.get("path_channels", False):
        return None
    return PathChannelParams(samples=samples, footprint=footprint, clearance=clearance, hole_window=hole_window,
                             points=points, hand_protrusion=float(hand_protrusion))


def train_params_from_config(params: dict, seed: int = 0, num_threads: int | None = None):
    """TrainParams from the train stage's config subtrees (model, train, loss); also the config check."""
    from components.learn.params import TrainParams

    model = params["model"]
    unknown = sorted(set(model) - {"name", "width", "blank_depth", "ik_channels", "path_channels",
                                   *PATH_CHANNEL_KEYS, *MODEL_ARCHITECTURE_KEYS})
    if unknown:
        raise ValueError(f"model: unknown key(s) {', '.join(map(repr, unknown))}")
    for flag in ("ik_channels", "path_channels"):
        if not isinstance(model.get(flag, False), bool):
            raise ValueError(f"model.{flag} must be true or false, got {model[flag]!r}")
    if model.get("path_channels", False) and not model.get("ik_channels", False):
        raise ValueError("model.path_channels needs model.ik_channels=true (the path ends in each goal's IK "
                         "solution, and the IK channels say which goals have one)")
    architecture = {k: model[k] for k in MODEL_ARCHITECTURE_KEYS if k in model}
    train = {k: v for k, v in params["train"].items() if k not in ("replicate", "keep_best", "patience")}
    replicate = params["train"].get("replicate", 0)
    if isinstance(replicate, bool) or not isinstance(replicate, int) or replicate < 0:
        raise ValueError(f"train.replicate must be an integer >= 0, got {replicate!r}")
    path_channel_params(model)  # its checks, before any task runs
    return TrainParams.from_dict({
        **train, "width": model["width"], **architecture,
        "alpha": params["loss"]["alpha"], "gamma": params["loss"]["gamma"], "targeted": params["loss"]["targeted"],
        "seed": seed, "num_threads": num_threads})


def _reads_reasons(params: dict) -> bool:
    """optional_inputs predicate: does training take the label reasons (`+train.reason_weight` > 0)?"""
    return bool((params.get("train") or {}).get("reason_weight", 0))


def _reads_ik(params: dict) -> bool:
    """optional_inputs predicate: does the model take each proposal's IK solution (`model.ik_channels`, on in the
    default model)? train's params hold the whole model subtree, evaluate's only this key (_evaluate_params)."""
    return bool((params.get("model") or {}).get("ik_channels", False))


def _reads_path(params: dict) -> bool:
    """runs_when / optional_inputs predicate: does the model take the path channels (`model.path_channels`, on in
    the default model), the path stage's per-scene artifacts?"""
    return bool((params.get("model") or {}).get("path_channels", False))


def _model_inputs(inputs: dict, role: str, params: dict, blank_depth: bool, path_params=None):
    """(x [N, C, H, W] float32, y [N, H, W], mask [N, H, W]) of the role's scenes (encode@role names sorted):
    the 8 encoded channels (depth zeroed for the depth-blanked baseline), then the IK channels where the
    model reads them (`model.ik_channels`: encode.ik_channels), then the path channels where `path_params` (a
    PathChannelParams, or None) says the model reads them: the path stage's artifacts, made with the same
    settings from the depth channel as the model sees it. One array at its final size, filled scene by
    scene: the default model's 24 channels of 2,400 scenes at 160x120 are 4.4 GB, and copies to append
    channels would hold two such arrays at once."""
    from components.learn.encode import blank_depth_channel, ik_channels
    from components.learn.path_channels import place_path_values

    positions = sorted(n.split("/", 1)[1] for n in inputs if n.startswith(f"encode@{role}/"))
    first = inputs[f"encode@{role}/{positions[0]}"]
    c_encoded, (h, w) = first["x"].shape[0], first["x"].shape[1:]
    reads_ik = _reads_ik(params)
    c_ik = int(inputs[f"ik@{role}/{positions[0]}"]["q"].shape[1]) + 1 if reads_ik else 0
    c_path = path_params.n_channels if path_params is not None else 0
    x = np.empty((len(positions), c_encoded + c_ik + c_path, h, w), dtype=np.float32)
    y = np.empty((len(positions), h, w), dtype=first["y"].dtype)
    mask = np.empty((len(positions), h, w), dtype=first["mask"].dtype)
    for i, position in enumerate(positions):
        encoded = inputs[f"encode@{role}/{position}"]
        x[i, :c_encoded], y[i], mask[i] = encoded["x"], encoded["y"], encoded["mask"]
        encoded.release()  # copied: the view would keep them for the whole stage (1.5 GB at 2,400 scenes)
        if blank_depth:  # the baseline: does the image matter? (the proposal channels stay)
            blank_depth_channel(x[i, :c_encoded])
        if not reads_ik:
            continue
        uv, ik = inputs[f"grasps@{role}/{position}"]["uv"], inputs[f"ik@{role}/{position}"]
        x[i, c_encoded:c_encoded + c_ik] = ik_channels((h, w), uv, ik["q"], ik["ok"])
        if path_params is not None:  # the path stage's per-proposal values, at their pixels (0 elsewhere)
            channels = np.asarray(inputs[f"path@{role}/{position}"]["channels"])
            if channels.shape != (len(uv), c_path):
                raise ValueError(f"path@{role}/{position}: channels of shape {channels.shape}, expected "
                                 f"({len(uv)}, {c_path}) (the scene's proposals x the model's path channels)")
            x[i, c_encoded + c_ik:] = 0.0
            place_path_values(x[i, c_encoded + c_ik:], uv, channels)  # a view of x: [C, H, W]
    return x, y, mask


def _ik_solver(inputs: dict) -> dict:
    """The IKParams (as a dict) that solved the training goals, from an ik@train artifact's own params: recorded
    in the train artifact, so that the predictor solves a grasp pose's IK as the labels were made."""
    from dataclasses import asdict

    from components.robot.ik import IKParams

    ik = dict(inputs[min(n for n in inputs if n.startswith("ik@train/"))].attrs["params"]["ik"])
    return asdict(IKParams.from_dict({**ik, "seed": ik_restart_seed(ik)}))


def _reason_images(inputs: dict, shape: tuple[int, int]) -> np.ndarray:
    """[N, H, W] uint8: each training scene's plan_check reason at its proposals' pixels (0 elsewhere), the
    scenes in _model_inputs' order."""
    names = sorted(n for n in inputs if n.startswith("encode@train/"))
    out = np.zeros((len(names), *shape), dtype=np.uint8)
    for i, name in enumerate(names):
        position = name.split("/", 1)[1]
        uv = np.asarray(inputs[f"grasps@train/{position}"]["uv"], dtype=np.int64)
        out[i, uv[:, 1], uv[:, 0]] = np.asarray(inputs[f"plan_check@train/{position}"]["reason"], dtype=np.uint8)
    return out


@register("train", "4", reads=("model", "train", "loss", "seed"), inputs=("encode@train", "encode@val"),
          optional_inputs={"grasps@train": lambda p: _reads_reasons(p) or _reads_ik(p), "plan_check@train": _reads_reasons,
                           "ik@train": _reads_ik, "grasps@val": _reads_ik, "ik@val": _reads_ik,
                           "path@train": _reads_path, "path@val": _reads_path},
          per_item=False, resumable=True,
          dims={"checkpoint": ("byte",), "history/*": ("epoch",)})
def train_stage(params: dict, inputs: dict, ctx: RunContext) -> StageOutput:
    """The validation scenes are scored after every epoch (logged, and kept in `history/val_*`); they do
    not change the weights: validation draws no randomness, so the weights are those trained without it.
    A checkpoint after every epoch sits in the task's work folder: a killed run's successor resumes there.
    `checkpoint` holds the weights as a safetensors file (its header also holds the model config)."""
    from dataclasses import asdict

    from components.learn.train import state_dict_to_bytes, train_fcn

    blank_depth = bool(params["model"].get("blank_depth", False))
    # `model.path_channels`: the straight path against the depth image (with the IK channels)
    path_params = path_channel_params(params["model"])
    x, y, mask = _model_inputs(inputs, "train", params, blank_depth, path_params)
    val = (_model_inputs(inputs, "val", params, blank_depth, path_params)
           if any(n.startswith("encode@val/") for n in inputs) else None)
    # The seed follows the training set's keys and the experiment seed, nothing global. `+train.replicate=N`
    # (absent from the config, so default keys stay) retrains the same data from another initialisation and
    # batch order: the run-to-run spread of a row.
    seed_parts = ["train", params["seed"], sorted(v.key for n, v in inputs.items() if n.startswith("encode@train/"))]
    if params["train"].get("replicate", 0):
        seed_parts.append(int(params["train"]["replicate"]))
    train_params = train_params_from_config(params, seed=derive_seed(*seed_parts) % (2**31),
                                            num_threads=ctx.num_threads)
    # `+train.keep_best=val_loss` (or val_accuracy, ...; absent by default, so default keys stay): the weights
    # of the epoch best on the validation scenes rather than of the last epoch
    keep_best = keep_best_metric(params["train"], has_val=val is not None)
    # `+train.patience=N` (with keep_best): stop once N epochs in a row bring no better validation metric
    patience = patience_epochs(params["train"], keep_best)
    # `+train.reason_weight=W` (absent by default): an auxiliary head learns each proposal's label reason
    reasons = _reason_images(inputs, y.shape[1:]) if train_params.reason_weight > 0 else None
    result = train_fcn(x, y, mask, train_params, log_dir=ctx.log_dir, device=ctx.device, val=val,
                       resume_dir=ctx.work_dir, keep_best=keep_best is not None, best_metric=keep_best or "val_loss",
                       patience=patience, reasons=reasons)
    blob = np.frombuffer(state_dict_to_bytes(result.state_dict, {"model_config": canonical_json(result.model_config)}),
                         dtype=np.uint8)
    history = {k: np.asarray([row[k] for row in result.history], dtype=np.float64)
               for k in result.history[0] if k != "epoch"} if result.history else {}
    arrays = {"checkpoint": blob, **{f"history/{k}": v for k, v in history.items()}}
    return StageOutput(arrays, {"model": result.model_config, "n_scenes": int(x.shape[0]),
                                "n_proposals": int(mask.sum()), "n_reachable": int(y[mask].sum()),
                                "blank_depth": blank_depth, "checkpoint_format": "safetensors",
                                **({"path_channels": path_settings(path_params)} if path_params is not None else {}),
                                **({"ik_solver": _ik_solver(inputs)} if _reads_ik(params) else {}),
                                **({"best_epoch": result.best_epoch, "best_metric": keep_best} if keep_best else {}),
                                **({"epochs_trained": len(result.history), "patience": patience} if patience else {}),
                                **_torch_runtime(ctx)})


def _proposal_vectors(inputs: dict, role: str, p: np.ndarray) -> dict[str, np.ndarray]:
    """Per test proposal (scenes in order, each scene's proposals in grasps order): the prediction read at
    its pixel, its label and reason, its reference label (where there is one) and its scene."""
    names = sorted(n for n in inputs if n.startswith(f"grasps@{role}/"))
    out = {"p": [], "reachable": [], "reason": [], "reference": [], "scene": []}
    for s_index, name in enumerate(names):
        position = name.split("/", 1)[1]
        uv = np.asarray(inputs[name]["uv"], dtype=np.int64)
        label = inputs[f"plan_check@{role}/{position}"]
        out["p"].append(p[s_index, uv[:, 1], uv[:, 0]])
        out["reachable"].append(np.asarray(label["reachable"], dtype=bool))
        out["reason"].append(np.asarray(label["reason"], dtype=np.uint8))
        reference = inputs.get(f"reference@{role}/{position}")
        out["reference"].append(None if reference is None else np.asarray(reference["reachable"], dtype=bool))
        out["scene"].append(np.full(len(uv), s_index, dtype=np.int32))
    if any(r is None for r in out["reference"]):
        out["reference"] = None
    return {k: (None if v is None else np.concatenate(v) if v else np.zeros(0)) for k, v in out.items()}


def _evaluate_params(params: dict) -> dict:
    """evaluate's params: its own subtree, and `model.ik_channels` / `model.path_channels` only where set (the
    model's inputs then include each proposal's IK solution, so evaluate reads the ik artifacts, and the path
    stage's artifacts); other keys stay as they were."""
    model = {flag: True for flag in ("ik_channels", "path_channels") if (params.get("model") or {}).get(flag, False)}
    return {"evaluate": params["evaluate"], **({"model": model} if model else {})}


@register("evaluate", "5", reads=("evaluate", "model"),
          inputs=("train", "encode@test", "encode@val", "grasps@test", "plan_check@test", "reference@test"),
          optional_inputs={"ik@test": _reads_ik, "ik@val": _reads_ik, "grasps@val": _reads_ik,
                           "path@test": _reads_path, "path@val": _reads_path},
          key_params=_evaluate_params, per_item=False,
          dims={"p": ("scene", *PIXELS), "proposals/*": PROPOSAL})
def evaluate_stage(params: dict, inputs: dict, ctx: RunContext) -> StageOutput:
    from components.evaluate.breakdown import proposal_breakdown
    from components.evaluate.metrics import binary_metrics
    from components.evaluate.ranking import accuracy_threshold, auroc, average_precision, calibrate_threshold
    from components.learn.path_params import PathChannelParams
    from components.learn.train import load_state_dict_bytes, predict_proba

    cfg = params["evaluate"]
    trained = inputs["train"]
    state = load_state_dict_bytes(trained["checkpoint"].tobytes())

    # the path artifacts come from the same config as the train artifact; its record of their settings sizes x
    path_params = PathChannelParams(**trained.attrs["path_channels"]) if _reads_path(params) else None

    def predict(role: str):
        x, y, mask = _model_inputs(inputs, role, params, bool(trained.attrs.get("blank_depth")), path_params)
        return predict_proba(state, trained.attrs["model"], x, device=ctx.device), y, mask

    p, y, mask = predict("test")
    metrics = binary_metrics(p, y, mask, threshold=cfg["threshold"]).to_dict()
    metrics["auroc"] = auroc(p, y, mask)
    metrics["average_precision"] = average_precision(p, y, mask)
    # Majority class of the training labels, applied to every test proposal.
    train_rate = trained.attrs["n_reachable"] / max(1, trained.attrs["n_proposals"])
    majority_reachable = train_rate >= 0.5
    test_rate = float(y[mask].mean()) if mask.any() else None
    metrics["majority"] = {
        "predicts": "reachable" if majority_reachable else "unreachable",
        "accuracy": None if test_rate is None else (test_rate if majority_reachable else 1.0 - test_rate),
        "safety": test_rate if majority_reachable else None}
    vectors = _proposal_vectors(inputs, "test", p)
    if len(vectors["reachable"]) != int(mask.sum()):  # one proposal per mask pixel, as encode wrote them
        raise ValueError(f"evaluate: {len(vectors['reachable'])} test proposals but {int(mask.sum())} mask pixels")
    metrics.update(proposal_breakdown(vectors["p"], vectors["reachable"], vectors["reason"], vectors["reference"],
                                      threshold=cfg["threshold"]))
    arrays = {"p": p.astype(np.float32), "proposals/p": vectors["p"].astype(np.float32),
              "proposals/reachable": vectors["reachable"], "proposals/reason": vectors["reason"],
              "proposals/scene": vectors["scene"]}
    if vectors["reference"] is not None:
        arrays["proposals/reference"] = vectors["reference"]
    if any(name.startswith("encode@val/") for name in inputs):
        p_val, y_val, mask_val = predict("val")
        rule = {"min_predicted": int(cfg.get("min_predicted", 1)), "confidence_z": float(cfg.get("confidence_z", 0.0))}
        calibration = calibrate_threshold(p_val, y_val, mask_val, target_safety=cfg["target_safety"], **rule)
        calibrated = {"target_safety": cfg["target_safety"], "threshold": calibration.threshold,
                      "validation_safety": calibration.validation_safety,
                      "validation_recall": calibration.validation_recall, **rule}
        if calibration.threshold is not None:
            at = binary_metrics(p, y, mask, threshold=calibration.threshold).to_dict()
            calibrated.update(test_safety=at["safety"], test_recall=at["recall"], test_accuracy=at["accuracy"])
        metrics["calibrated"] = calibrated
        # the accuracy-best operating point of the validation scenes (their own objects), applied to the test
        tuned = accuracy_threshold(p_val, y_val, mask_val)
        metrics["tuned"] = {"threshold": tuned.threshold, "validation_accuracy": tuned.validation_accuracy}
        if tuned.threshold is not None:
            at = binary_metrics(p, y, mask, threshold=tuned.threshold).to_dict()
            parts = proposal_breakdown(vectors["p"], vectors["reachable"], vectors["reason"], vectors["reference"],
                                       threshold=tuned.threshold)
            metrics["tuned"].update(test_accuracy=at["accuracy"], test_safety=at["safety"], test_recall=at["recall"],
                                    scene_dependent_accuracy=(parts.get("scene_dependent") or {}).get("accuracy"))
    return StageOutput(arrays, {"metrics": metrics, "n_scenes": int(p.shape[0]), **_torch_runtime(ctx)})


def _torch_runtime(ctx: RunContext) -> dict:
    """Where a model stage ran: the device is no part of its key (CPU and CUDA results differ in the last
    bits), so the artifact says which one made it, and with which torch."""
    import torch

    return {"device": str(ctx.device), "torch_version": torch.__version__}
