"""The typed config schema: Hydra structured configs for every config group, in Hydra's ConfigStore.

conf/config.yaml starts from `reachfcn_schema` (the root below); the groups whose options have different
keys (environment, noise, planner, collision) type each option through its own schema, which the option's
YAML file names first in its defaults list (`/schema/<group>@_here_: <option>`). Hydra then checks every
value where the config is composed, before any task runs: a wrong kind (`grasps.n_theta=abc`) or an
unknown key (`grasps.openning=0.1`) fails there, naming the key, the value and the expected type.
Range checks (a positive count, a threshold in [0, 1]) stay with the parameter classes and
pipeline/validate.py.

Every schema field defaults to MISSING: a key the YAML files do not set stays absent from the plain
config (`plain_config`), so the stage keys, which hash the config subtrees a stage reads, are the keys
of the untyped config. Numbers are typed `Number` (int or float): a value keeps the type it was written
with (45 stays 45, not 45.0), for the same reason. The parameter classes (components) keep their
defaults; the schemas for them are generated from their fields and type hints (`params_schema`)."""
from __future__ import annotations

import types
import typing
from pathlib import Path
from dataclasses import dataclass, field, fields, make_dataclass
from typing import Any, Dict, List, Optional, Union

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, ListConfig, OmegaConf

Number = Union[int, float]
# A number or null. OmegaConf 2.3 cannot expand a MISSING Optional[Union[int, float]] field when it merges a
# config into it (an AssertionError inside omegaconf), so these fields are untyped; their classes check them.
OptionalNumber = Any
ROOT_SCHEMA = "reachfcn_schema"
PER_OPTION_GROUPS = ("environment", "noise", "planner", "collision")  # each option typed by its own schema


def _missing():
    return field(default=MISSING)


def _omega_type(hint):
    """A parameter class's type hint as OmegaConf types it (floats as Number, tuples as lists)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        rest = [a for a in args if a is not type(None)]
        inner = _omega_type(rest[0]) if len(rest) == 1 else Any
        if type(None) not in args:
            return inner
        return OptionalNumber if inner in (Number, Any) else Optional[inner]
    if origin is tuple:
        return List[_omega_type(args[0])]
    if hint is float:
        return Number
    if hint in (int, bool, str):
        return hint
    return Any


def params_schema(cls, name: str, drop: tuple[str, ...] = (), extra: tuple[tuple[str, Any], ...] = (),
                  keep: typing.Callable[[Any], bool] = lambda f: True) -> type:
    """A structured config with the fields of parameter class `cls` (minus `drop`, those `keep` refuses),
    plus `extra` (name, type) pairs; every field MISSING."""
    hints = typing.get_type_hints(cls)
    spec = [(f.name, _omega_type(hints[f.name]), _missing()) for f in fields(cls) if f.name not in drop and keep(f)]
    spec += [(n, t, _missing()) for n, t in extra]
    return make_dataclass(name, spec)


# ---------------------------------------------------------------- groups with one set of keys


@dataclass
class SceneSchema:
    n_objects: int = MISSING
    n_train: int = MISSING
    n_val: int = MISSING
    n_test: int = MISSING


@dataclass
class StoreSchema:
    root: str = MISSING
    storage_options: Dict[str, Any] = MISSING
    verify: bool = MISSING
    audit: bool = MISSING
    clean_tmp_after_s: OptionalNumber = MISSING


@dataclass
class EvaluateSchema:
    threshold: Number = MISSING
    target_safety: Number = MISSING
    min_predicted: int = MISSING
    confidence_z: Number = MISSING


@dataclass
class CameraSchema:
    width: int = MISSING
    height: int = MISSING
    fov_y_deg: Number = MISSING
    fx: OptionalNumber = MISSING
    fy: OptionalNumber = MISSING
    cx: OptionalNumber = MISSING
    cy: OptionalNumber = MISSING
    eye: List[Number] = MISSING
    target: List[Number] = MISSING
    up: List[Number] = MISSING


@dataclass
class RenderSchema:
    backend: str = MISSING
    near: Number = MISSING
    far: Number = MISSING


@dataclass
class RobotSchema:
    name: str = MISSING
    urdf: str = MISSING
    world_from_base: List[Any] = MISSING  # [4, 4] rows (OmegaConf types no nested lists of numbers)
    joint_names: List[str] = MISSING
    q_start: List[Number] = MISSING
    tcp_link: str = MISSING
    hand_from_tcp: List[Any] = MISSING
    finger_joints: List[str] = MISSING
    finger_opening: Number = MISSING


@dataclass
class CorpusSchema:
    name: str = MISSING
    classes: Optional[List[Any]] = MISSING  # class names, or {name: ..., <shape parameters>} entries
    instances_per_class: Optional[int] = MISSING
    test_fraction: Number = MISSING
    val_fraction: Number = MISSING
    seed: int = MISSING
    loader: Optional[str] = MISSING
    # real-mesh corpora (corpus=shapenet | 3dnet)
    root: Optional[str] = MISSING
    skip_bad: bool = MISSING
    target_size: List[Number] = MISSING
    scale_mode: str = MISSING
    up_axis: str = MISSING
    non_watertight: str = MISSING


@dataclass
class ExecutorSchema:
    name: str = MISSING
    n_workers: Optional[int] = MISSING
    # executor=distributed
    address: Optional[str] = MISSING
    threads_per_worker: int = MISSING
    memory_limit: Any = MISSING  # "auto", bytes, or a size string
    host: str = MISSING
    dashboard_address: Optional[str] = MISSING
    worker_resources: Any = MISSING  # {resource: amount} or null (OmegaConf cannot merge a mapping into a null Optional[Dict])
    train_resources: Any = MISSING
    train_device: Optional[str] = MISSING
    task_threads: Optional[int] = MISSING
    train_threads: Optional[int] = MISSING
    connect_timeout_s: Number = MISSING
    retries: int = MISSING
    allowed_failures: int = MISSING


def _learn_schemas():
    from components.learn.params import TrainParams
    from pipeline.stages import MODEL_ARCHITECTURE_KEYS

    key = lambda f: f.metadata.get("key", "")  # noqa: E731
    model = params_schema(TrainParams, "ModelSchema", keep=lambda f: key(f).startswith("model."),
                          extra=(("name", str), ("blank_depth", bool), ("ik_channels", bool),
                                 ("path_channels", bool), ("path_clearance", bool), ("path_samples", int)))
    assert {f.name for f in fields(model)} >= set(MODEL_ARCHITECTURE_KEYS)
    loss = params_schema(TrainParams, "LossSchema", keep=lambda f: key(f).startswith("loss."))
    # train.seed / train.num_threads come from the stage (the data's keys, the executor), not the config
    train = params_schema(TrainParams, "TrainSchema", drop=("seed", "num_threads"), keep=lambda f: not key(f),
                          extra=(("keep_best", Optional[str]), ("patience", Optional[int]), ("replicate", int)))
    return model, loss, train


def _root_schema() -> type:
    from components.grasps.params import GraspParams
    from components.robot.ik_params import IKParams

    model, loss, train = _learn_schemas()
    nodes = {"store": StoreSchema, "scene": SceneSchema, "grasps": params_schema(GraspParams, "GraspsSchema"),
             "ik": params_schema(IKParams, "IKSchema"),  # ik.seed: the restart sequence of every scene
             "loss": loss, "train": train, "evaluate": EvaluateSchema, "model": model, "camera": CameraSchema,
             "render": RenderSchema, "robot": RobotSchema, "corpus": CorpusSchema, "executor": ExecutorSchema}
    spec = [(name, kind, _missing()) for name, kind in (("name", str), ("seed", int), ("device", str), ("baseline", str),
                                                         ("sweep_rows", str), ("progress", bool))]
    spec.append(("until", Any, field(default=None)))  # a stage name or a list of them
    spec += [(name, node, field(default_factory=node)) for name, node in nodes.items()]
    # typed per option (their schemas below): each option has its own keys; a user's own environment
    # (components/world/environment.register) brings its own YAML without one
    spec += [(name, Any, _missing()) for name in PER_OPTION_GROUPS]
    return make_dataclass("ReachfcnSchema", spec)


# ---------------------------------------------------------------- per-option schemas


@dataclass
class RectSchema:
    x_range: List[Number] = MISSING
    y_range: List[Number] = MISSING


@dataclass
class WorkspaceSchema:
    center: List[Number] = MISSING
    radius: Number = MISSING


@dataclass
class TableSchema:
    x_range: List[Number] = MISSING
    y_range: List[Number] = MISSING
    top_z: Number = MISSING
    thickness: Number = MISSING


@dataclass
class BoxGeometrySchema:
    x_range: List[Number] = MISSING
    y_range: List[Number] = MISSING
    floor_thickness: Number = MISSING
    wall_thickness: Number = MISSING
    wall_height: Number = MISSING
    back_wall_height: Number = MISSING


@dataclass
class VariedTableSchema:
    depth: Number = MISSING
    width: Number = MISSING
    thickness: Number = MISSING
    near_x_range: List[Number] = MISSING
    top_z_range: List[Number] = MISSING
    yaw_deg_range: List[Number] = MISSING


@dataclass
class ObstaclesSchema:
    count_range: List[int] = MISSING
    shapes: List[str] = MISSING
    width_range: List[Number] = MISSING
    height_range: List[Number] = MISSING
    max_top_z: Number = MISSING
    front_share: Number = MISSING
    front_spread_deg: Number = MISSING
    gap_range: List[Number] = MISSING


@dataclass
class _EnvironmentSchema:
    """What every built-in environment has; each adds its own parts below."""
    name: str = MISSING
    workspace: WorkspaceSchema = field(default_factory=WorkspaceSchema)
    clearance: Number = MISSING
    max_attempts: int = MISSING
    restarts: int = MISSING


@dataclass
class TabletopSchema(_EnvironmentSchema):
    table: TableSchema = field(default_factory=TableSchema)
    placement: RectSchema = field(default_factory=RectSchema)


@dataclass
class BoxSchema(_EnvironmentSchema):
    table: TableSchema = field(default_factory=TableSchema)
    box: BoxGeometrySchema = field(default_factory=BoxGeometrySchema)


@dataclass
class VariedTabletopSchema(_EnvironmentSchema):
    table: VariedTableSchema = field(default_factory=VariedTableSchema)
    placement: RectSchema = field(default_factory=RectSchema)
    obstacles: ObstaclesSchema = field(default_factory=ObstaclesSchema)


@dataclass
class MixedSchema:
    name: str = MISSING
    parts: Dict[str, Any] = MISSING  # each part typed by its own environment's schema (its YAML names it)


@dataclass
class NamedSchema:
    """An option with no settings besides its name (noise=none, collision=exact)."""
    name: str = MISSING


def _option_schemas() -> dict[str, dict[str, type]]:
    from components.collision.fast_params import FastParams
    from components.planning.params import DepthSnapParams, SnapParams
    from components.render.noise import DexnetParams, KinectParams

    named = (("name", str),)
    multi = (("name", str), ("k", int))
    return {
        "environment": {"tabletop": TabletopSchema, "box": BoxSchema, "varied_tabletop": VariedTabletopSchema,
                        "mixed": MixedSchema},
        "noise": {"none": NamedSchema, "kinect": params_schema(KinectParams, "KinectSchema"),
                  "dexnet": params_schema(DexnetParams, "DexnetSchema")},
        "collision": {"exact": NamedSchema, "fast": params_schema(FastParams, "FastSchema", extra=named)},
        "planner": {
            "snap": params_schema(SnapParams, "SnapSchema", extra=named),
            # the multi-solution planners: k IK solutions per grasp; snap_multi checks at the waypoints only
            "snap_multi": params_schema(SnapParams, "SnapMultiSchema", extra=multi,
                                        keep=lambda f: not f.name.startswith("continuous")),
            "ik_any_free": make_dataclass("IKAnyFreeSchema", [("name", str, _missing()), ("k", int, _missing()),
                                                              ("max_joint_step", Number, _missing())]),
            "depth_snap": params_schema(DepthSnapParams, "DepthSnapSchema", extra=named),
        },
    }


def register() -> None:
    """Put the schemas into Hydra's ConfigStore (idempotent): `reachfcn_schema` and `schema/<group>/<option>`."""
    store = ConfigStore.instance()
    store.store(name=ROOT_SCHEMA, node=_root_schema())
    options_of = _option_schemas()
    assert set(options_of) == set(PER_OPTION_GROUPS)
    for group, options in options_of.items():
        for option, node in options.items():
            store.store(group=f"schema/{group}", name=option, node=node)


def _drop_missing(value):
    """Without MISSING ("???") values; a schema node none of whose keys was set goes too (None here)."""
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            v = _drop_missing(v) if v != "???" else None
            if v is not None or value[k] is None:
                out[k] = v
        return out if out or not value else None
    if isinstance(value, list):
        return [_drop_missing(v) for v in value]
    return value


def plain_config(cfg: DictConfig | ListConfig, resolve: bool = True) -> dict:
    """The composed config as plain data, without the keys the YAML files left unset (MISSING in the
    schema): what the stages read and their keys hash."""
    return _drop_missing(OmegaConf.to_container(cfg, resolve=resolve, throw_on_missing=False)) or {}


def compose_config(overrides: list[str], config_dir: str | Path | None = None, resolve: bool = True) -> dict:
    """The plain config `python -m pipeline <overrides>` runs with (for tests, benchmarks and scripts)."""
    from hydra import compose, initialize_config_dir

    config_dir = Path(config_dir) if config_dir is not None else Path(__file__).resolve().parents[1] / "conf"
    with initialize_config_dir(config_dir=str(config_dir), version_base="1.3"):
        cfg = compose(config_name="config", overrides=list(overrides))
    return plain_config(cfg, resolve=resolve)


register()
