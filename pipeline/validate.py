"""Checks on the resolved config that must fail before any task runs, each naming its key and value."""
from __future__ import annotations

import os

from pipeline.engine.stage import select


class ConfigError(ValueError):
    pass


def _positive_int(config: dict, path: str, allow_zero: bool = False) -> None:
    value = select(config, path)
    ok = isinstance(value, int) and not isinstance(value, bool) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        need = "a non-negative integer" if allow_zero else "a positive integer"
        raise ConfigError(f"{path}={value!r}: must be {need}")


def _check_device(key: str, device, local: bool) -> None:
    """'cpu', 'cuda' or 'cuda:N'; where the tasks run here, CUDA must be present and N one of its devices."""
    text = str(device)
    kind, _, index = text.partition(":")
    if not (text in ("cpu", "cuda") or kind == "cuda" and index.isdigit()):
        raise ConfigError(f"{key}={device!r}: must be 'cpu', 'cuda' or 'cuda:N' (N = 0, 1, ...)")
    if kind == "cuda" and local:
        import torch

        if not torch.cuda.is_available():
            raise ConfigError(f"{key}={device!r}: no CUDA device is available here")
        count = torch.cuda.device_count()
        if index and int(index) >= count:
            raise ConfigError(f"{key}={device!r}: this machine has {count} CUDA device(s), cuda:0 ... cuda:{count - 1}")


def validate_config(config: dict, robot: bool = True, environment: bool = True) -> None:
    """robot=False leaves out `validate_robot` (it imports torch and trimesh and loads every collision
    mesh, ~4 s), environment=False `validate_environment` (it builds the environment, which imports trimesh
    and fcl, ~1.2 s): a run whose every artifact is cached never reads either, and calls them only when
    something computes."""
    for path in ("scene.n_objects", "scene.n_train", "scene.n_test", "camera.width", "camera.height",
                 "train.max_epochs", "train.batch_size"):
        _positive_int(config, path)
    _positive_int(config, "scene.n_val", allow_zero=True)
    proposals = select(config, "grasps.max_proposals")
    if proposals is not None:
        _positive_int(config, "grasps.max_proposals")
    if config.get("sweep_rows", "sequential") not in ("sequential", "shared"):
        raise ConfigError(f"sweep_rows={config.get('sweep_rows')!r}: must be 'sequential' or 'shared'")
    remote = select(config, "executor").get("name") == "distributed" and select(config, "executor").get("address")
    _check_device("device", select(config, "device"), local=not remote)  # on a cluster the workers hold the GPUs
    if select(config, "model.width") <= 0:
        raise ConfigError(f"model.width={select(config, 'model.width')!r}: must be positive")
    from components.planning.registry import PLANNERS

    if select(config, "planner").get("name") not in PLANNERS:
        raise ConfigError(f"planner.name={select(config, 'planner').get('name')!r}: must be one of {', '.join(PLANNERS)}")
    step = select(config, "planner.max_joint_step")
    if not (isinstance(step, (int, float)) and step > 0):
        raise ConfigError(f"planner.max_joint_step={step!r}: must be a positive number of radians")
    for path in ("camera.fov_y_deg",):
        value = select(config, path)
        if not (isinstance(value, (int, float)) and 0 < value < 180):
            raise ConfigError(f"{path}={value!r}: must be in (0, 180) degrees")
    _validate_noise(config)
    _validate_model(config)
    _check_environment_shape(config)  # what planning reads; building it waits (validate_environment)
    if environment:
        validate_environment(config)
    _validate_store(config)
    _validate_executor(config)
    if robot:
        validate_robot(config)


def _validate_noise(config: dict) -> None:
    """The noise model's keys (the render stage would stop on them after labelling) and its sensor size
    against the camera's."""
    from components.render.noise import sensor_factor

    try:
        sensor_factor(select(config, "noise"), select(config, "camera.width"))
    except ValueError as error:
        raise ConfigError(str(error)) from None


def _validate_model(config: dict) -> None:
    """The network and training settings, checked as the train stage will read them (before labelling)."""
    from pipeline.stages import keep_best_metric, patience_epochs, train_params_from_config

    try:
        train_params_from_config({"model": select(config, "model"), "train": select(config, "train"),
                                  "loss": select(config, "loss")})
        keep_best = keep_best_metric(select(config, "train"),
                                     has_val=int(select(config, "scene").get("n_val") or 0) > 0)
        patience_epochs(select(config, "train"), keep_best)
    except ValueError as err:
        raise ConfigError(f"model / train / loss: {err}") from None
    if not isinstance(select(config, "model").get("blank_depth", False), bool):
        raise ConfigError(f"model.blank_depth={select(config, 'model')['blank_depth']!r}: must be true or false")


def _check_environment_shape(config: dict) -> None:
    """The environment is a mapping, and a mixed one's parts are mappings: the run's planning reads their names
    before the environment is built (validate_environment)."""
    environment = select(config, "environment")
    if not isinstance(environment, dict):
        raise ConfigError(f"environment={environment!r}: must be a mapping")
    parts = environment.get("parts")
    if isinstance(parts, dict):
        for name, part in parts.items():
            if not isinstance(part, dict):
                raise ConfigError(f"environment.parts.{name}={part!r}: must be a mapping")


def validate_environment(config: dict) -> None:
    """Every environment (each part of a mixed one) builds from its config: the environments' from_dict
    checks name the `environment.<key>` and its value; here they fail before any task runs."""
    from components.world.environment import make_environment

    environment = select(config, "environment")
    parts = environment.get("parts") if isinstance(environment, dict) else None
    for name, part in (parts.items() if isinstance(parts, dict) else [(None, environment)]):
        try:
            make_environment(part)
        except ValueError as err:
            where = f" (environment.parts.{name})" if name is not None else ""
            raise ConfigError(f"{err}{where}") from err


def _validate_store(config: dict) -> None:
    store = select(config, "store")
    root = store.get("root")
    if not isinstance(root, str) or not root:
        raise ConfigError(f"store.root={root!r}: must be a folder or an fsspec URL")
    if "://" in root:
        import fsspec

        protocol = root.split("://", 1)[0]
        try:
            fsspec.get_filesystem_class(protocol)
        except (ValueError, ImportError) as err:
            raise ConfigError(f"store.root={root!r}: fsspec cannot open {protocol}:// URLs here ({err})") from err
        kind = select(config, "executor").get("name")
        if protocol == "memory" and kind in ("processes", "distributed"):
            raise ConfigError(f"store.root={root!r}: a memory:// store lives in one process; executor={kind} runs "
                              "tasks in others (use executor=threads or sync, or a shared folder / URL)")
    if not isinstance(store.get("verify", True), bool):
        raise ConfigError(f"store.verify={store.get('verify')!r}: must be true or false")
    if not isinstance(store.get("audit", False), bool):
        raise ConfigError(f"store.audit={store.get('audit')!r}: must be true or false")
    options = store.get("storage_options") or {}
    if not isinstance(options, dict):
        raise ConfigError(f"store.storage_options={options!r}: must be a mapping")
    age = store.get("clean_tmp_after_s", 3600)
    if age is not None and not (isinstance(age, (int, float)) and not isinstance(age, bool) and age >= 0):
        raise ConfigError(f"store.clean_tmp_after_s={age!r}: must be a non-negative number of seconds or null")


def _validate_executor(config: dict) -> None:
    executor = select(config, "executor")
    kind = executor.get("name")
    if kind not in ("threads", "processes", "sync", "distributed"):
        raise ConfigError(f"executor.name={kind!r}: must be one of threads, processes, sync, distributed")
    for name in ("n_workers", "threads_per_worker"):
        if name in executor and executor[name] is not None:
            _positive_int(config, f"executor.{name}")
    if executor.get("train_device") is not None:  # every executor trains there (a cluster's workers hold the GPUs)
        _check_device("executor.train_device", executor["train_device"],
                      local=not (kind == "distributed" and executor.get("address")))
    if kind != "distributed":
        return
    for name in ("task_threads", "train_threads"):
        if executor.get(name) is not None:
            _positive_int(config, f"executor.{name}")
    for name in ("retries", "allowed_failures"):
        if executor.get(name) is not None:
            _positive_int(config, f"executor.{name}", allow_zero=True)
    address = executor.get("address")
    if address is not None and not (isinstance(address, str) and "://" in address and address.split("://", 1)[1]):
        raise ConfigError(f"executor.address={address!r}: must be a scheduler address such as tcp://host:8786, "
                          "or null to start a LocalCluster")
    for name in ("train_resources", "worker_resources"):
        resources = executor.get(name)
        if resources is None:
            continue
        if not isinstance(resources, dict) or not resources or not all(
                isinstance(k, str) and isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0
                for k, v in resources.items()):
            raise ConfigError(f"executor.{name}={resources!r}: must be a mapping of resource name to a positive "
                              "amount, e.g. {GPU: 1}")
    timeout = executor.get("connect_timeout_s", 30)
    if not (isinstance(timeout, (int, float)) and not isinstance(timeout, bool) and timeout > 0):
        raise ConfigError(f"executor.connect_timeout_s={timeout!r}: must be a positive number of seconds")


def validate_robot(config: dict) -> None:
    """The URDF and its collision meshes exist and load (before any task runs, not in the scene stage)."""
    import numpy as np
    import trimesh

    from components.robot.model import RobotSpec, resolve_urdf_path

    robot = select(config, "robot")
    urdf = robot.get("urdf")
    path = resolve_urdf_path(str(urdf))
    if not os.path.isfile(path):
        raise ConfigError(f"robot.urdf={urdf!r}: URDF file not found ({path})")
    try:
        spec = RobotSpec.from_config(robot)
    except Exception as err:  # a malformed URDF, unknown joints, q_start outside the limits...
        raise ConfigError(f"robot.urdf={urdf!r}: {type(err).__name__}: {err}") from err
    for link, parts in spec.urdf_info.collisions.items():
        for filename, _, _ in parts:
            culprit = f"robot.urdf={urdf!r}: collision mesh of link {link!r} ({filename})"
            if not os.path.isfile(filename):
                raise ConfigError(f"{culprit} is missing")
            try:
                mesh = trimesh.load(filename, force="mesh", process=False)
                vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
            except Exception as err:
                raise ConfigError(f"{culprit} is unreadable: {type(err).__name__}: {err}") from err
            if len(faces) == 0 or not np.isfinite(vertices).all() or (faces >= len(vertices)).any():
                raise ConfigError(f"{culprit} is corrupt: {len(vertices)} vertices, {len(faces)} faces")
