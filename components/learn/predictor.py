"""Deployment: p(reachable) for grasp proposals on a depth image, from a trained checkpoint."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from components.learn.encode import N_CHANNELS, blank_depth_channel, encode_scene, ik_channels
from components.learn.train import build_model, load_state_dict_bytes

PROPOSAL_COLUMNS = ("u", "v", "theta", "sigma", "nx", "ny", "nz")
# each grasp's world_from_tcp pose (metres; unit quaternion, scalar last as in ROS and scipy): the predictor
# solves its IK for a model trained with `model.ik_channels` where the table has no q columns
POSE_COLUMNS = ("x", "y", "z", "qx", "qy", "qz", "qw")


@dataclass
class Proposals:
    uv: np.ndarray  # [m, 2] int32 (column u, row v)
    theta: np.ndarray  # [m] float32
    sigma: np.ndarray  # [m] float32
    normal: np.ndarray  # [m, 3] float32, camera frame
    # each goal's IK solution, for a model trained with `model.ik_channels` (table columns q0..q{J-1}, ik_ok)
    q: np.ndarray | None = None  # [m, J] float32 rad
    ik_ok: np.ndarray | None = None  # [m] bool: IK solved the goal
    # each grasp's world_from_tcp pose (table columns x, y, z, qx, qy, qz, qw), from which the predictor
    # solves the IK itself where q is not given
    pose: np.ndarray | None = None  # [m, 4, 4] float64

    @classmethod
    def from_table(cls, table, source: str = "proposals") -> "Proposals":
        """From a pandas DataFrame (or a dict of columns) with u, v, theta, sigma, nx, ny, nz."""
        columns = list(table.columns) if hasattr(table, "columns") else list(table)
        missing = [c for c in PROPOSAL_COLUMNS if c not in columns]
        if missing:
            raise ValueError(f"{source}: missing column(s) {missing}; need {list(PROPOSAL_COLUMNS)}")
        values = {c: np.asarray(table[c], dtype=np.float64) for c in PROPOSAL_COLUMNS}
        for c, a in values.items():
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                raise ValueError(f"{source}: column {c!r} has NaN or infinite values (first at row {bad[0]})")
        for c in ("u", "v"):
            if not np.all(values[c] == np.round(values[c])):
                raise ValueError(f"{source}: column {c!r} must hold integer pixel indices")
        uv = np.stack([values["u"], values["v"]], axis=1).astype(np.int32)
        normal = np.stack([values["nx"], values["ny"], values["nz"]], axis=1)
        q = ik_ok = None
        joints = [f"q{j}" for j in range(len(columns)) if f"q{j}" in columns]
        if joints or "ik_ok" in columns:
            if "ik_ok" not in columns or not joints or joints != [f"q{j}" for j in range(len(joints))]:
                raise ValueError(f"{source}: IK columns need q0..q{{J-1}} without gaps and ik_ok, got "
                                 f"{[c for c in columns if c == 'ik_ok' or c in joints]}")
            ik_ok = np.asarray(table["ik_ok"]).astype(bool)
            q = np.stack([np.asarray(table[c], dtype=np.float64) for c in joints], axis=1).astype(np.float32)
            bad = np.flatnonzero(~np.isfinite(q[ik_ok]).all(axis=1))
            if bad.size:
                raise ValueError(f"{source}: a q column has NaN or infinite values at a solved goal "
                                 f"(row {np.flatnonzero(ik_ok)[bad[0]]})")
        return cls(uv, values["theta"].astype(np.float32), values["sigma"].astype(np.float32), normal.astype(np.float32),
                   q, ik_ok, _poses_from_table(table, columns, source))

    def __len__(self) -> int:
        return len(self.uv)


def _poses_from_table(table, columns: list, source: str) -> np.ndarray | None:
    """[m, 4, 4] world_from_tcp from the columns x, y, z, qx, qy, qz, qw (None where the table has none)."""
    from scipy.spatial.transform import Rotation

    present = [c for c in POSE_COLUMNS if c in columns]
    if not present:
        return None
    if len(present) != len(POSE_COLUMNS):
        raise ValueError(f"{source}: a grasp pose needs all of the columns {list(POSE_COLUMNS)}, missing "
                         f"{[c for c in POSE_COLUMNS if c not in columns]}")
    values = np.stack([np.asarray(table[c], dtype=np.float64) for c in POSE_COLUMNS], axis=1)
    bad = np.flatnonzero(~np.isfinite(values).all(axis=1))
    if bad.size:
        raise ValueError(f"{source}: a pose column has NaN or infinite values (first at row {bad[0]})")
    norms = np.linalg.norm(values[:, 3:], axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > 1e-3)
    if bad.size:
        raise ValueError(f"{source}: qx, qy, qz, qw must be a unit quaternion (row {bad[0]} has norm {norms[bad[0]]:.4f})")
    pose = np.tile(np.eye(4), (len(values), 1, 1))
    pose[:, :3, :3] = Rotation.from_quat(values[:, 3:] / norms[:, None]).as_matrix()
    pose[:, :3, 3] = values[:, :3]
    return pose


class ReachabilityPredictor:
    def __init__(self, state_dict: dict, model_config: dict, device: str = "cpu", blank_depth: bool = False,
                 path_channels: dict | None = None, ik_solver: dict | None = None):
        """`blank_depth`: the model is a depth-blanked baseline (trained and evaluated with the depth channel
        zeroed), so its input gets the same zeroed channel here. `path_channels`: the PathChannelParams the
        model was trained with (`model.path_channels`; the train artifact's attrs), None for a model without.
        `ik_solver`: the IKParams that solved its training goals (the train artifact's attrs), with which it
        solves a proposal's IK where only the grasp pose is given."""
        from components.learn.path_channels import PathChannelParams

        self.model_config = dict(model_config)
        self.device = device
        self.blank_depth = bool(blank_depth)
        self.path_channels = None if path_channels is None else PathChannelParams(**path_channels)
        self.ik_solver = None if ik_solver is None else dict(ik_solver)
        self._depth_robots: dict[str, object] = {}
        self.model = build_model(self.model_config)
        self.model.load_state_dict({k: torch.as_tensor(np.asarray(v)) for k, v in state_dict.items()}, strict=True)
        self.model.to(device).eval()

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str = "cpu") -> "ReachabilityPredictor":
        """`path`: a `train` artifact of the store (a Zarr group holding `checkpoint` and attrs `model`)."""
        import zarr

        path = Path(path)
        if not (path / "zarr.json").is_file():
            raise FileNotFoundError(f"checkpoint {path}: not a train artifact (no zarr.json)")
        group = zarr.open_group(str(path), mode="r")
        if "checkpoint" not in group or "model" not in group.attrs:
            raise ValueError(f"checkpoint {path}: has no `checkpoint` array or `model` attribute")
        state = load_state_dict_bytes(np.asarray(group["checkpoint"][...]).tobytes())
        path_channels, ik_solver = group.attrs.get("path_channels"), group.attrs.get("ik_solver")
        return cls(state, json.loads(json.dumps(group.attrs["model"])), device=device,
                   blank_depth=bool(group.attrs.get("blank_depth", False)),
                   path_channels=None if path_channels is None else dict(path_channels),
                   ik_solver=None if ik_solver is None else dict(ik_solver))

    def predict(self, depth: np.ndarray, proposals: Proposals, camera=None, robot: dict | None = None) -> np.ndarray:
        """p(reachable) [m] float32, one per proposal, in the proposals' order. `camera` (a Camera: intrinsics
        and world_from_camera) and `robot` (the contract's robot config, as a scene artifact's attrs hold it):
        for a model trained with `model.path_channels`, which checks each goal's straight path against the
        depth image."""
        depth = np.asarray(depth, dtype=np.float32)
        if depth.ndim != 2:
            raise ValueError(f"depth must be a 2-D image [H, W], got shape {depth.shape}")
        if not np.isfinite(depth).all():
            raise ValueError("depth has NaN or infinite values (use 0 for no return)")
        encoded = encode_scene(depth, proposals.uv, proposals.theta, proposals.sigma, proposals.normal,
                               np.zeros(len(proposals), dtype=bool))
        x = encoded.x
        if self.blank_depth:  # as the train and evaluate stages feed a depth-blanked baseline
            blank_depth_channel(x)
        path = self.path_channels
        extra = int(self.model_config.get("in_channels", N_CHANNELS)) - N_CHANNELS - (path.n_channels if path else 0)
        if extra > 0:  # trained with model.ik_channels: J joint channels and the solved flag
            if proposals.q is None and proposals.pose is not None and robot is not None:
                proposals = self.solve_ik(proposals, robot)
            if proposals.q is None or proposals.ik_ok is None or proposals.q.shape[1] != extra - 1:
                raise ValueError(f"this model reads each proposal's IK solution (trained with model.ik_channels): "
                                 f"give the proposals columns q0..q{extra - 2} (rad) and ik_ok, or their grasp poses "
                                 f"(columns {', '.join(POSE_COLUMNS)}) and the robot to solve them")
            x = np.concatenate([x, ik_channels(depth.shape, proposals.uv, proposals.q, proposals.ik_ok)])
        if path is not None:  # as the path stage computes them: from the depth channel the model sees
            if camera is None or robot is None:
                raise ValueError("this model reads the path channels (trained with model.path_channels): give the "
                                 "camera and the robot (python -m pipeline.predict: --scene, a scene artifact)")
            from components.learn.path_channels import path_channels

            x = np.concatenate([x, path_channels(x[0], camera, self._depth_robot(robot), robot["q_start"], proposals.uv,
                                                 proposals.q, proposals.ik_ok, path)])
        with torch.no_grad():
            x = torch.from_numpy(x[None]).to(self.device)
            p = torch.sigmoid(self.model(x)[0, 0]).cpu().numpy()
        return p[proposals.uv[:, 1], proposals.uv[:, 0]].astype(np.float32)

    def solve_ik(self, proposals: Proposals, robot: dict) -> Proposals:
        """The proposals with q and ik_ok solved from their poses, by the IK settings the model's training goals
        were solved with (so that a goal gets the solution its label was made from)."""
        from dataclasses import replace

        from components.robot.ik import IKParams, solve_ik

        if proposals.pose is None:
            raise ValueError("no grasp poses to solve the IK of (columns " + ", ".join(POSE_COLUMNS) + ")")
        if self.ik_solver is None:
            raise ValueError("this checkpoint does not record its IK settings (trained before they were recorded): "
                             "give the proposals columns q0..q{J-1} and ik_ok")
        result = solve_ik(self._depth_robot(robot).model, proposals.pose, IKParams.from_dict(self.ik_solver))
        return replace(proposals, q=result.q.astype(np.float32), ik_ok=result.ok.astype(bool))

    def _depth_robot(self, robot: dict):
        """The robot's spheres for the path channels, built once per robot config (~1 s)."""
        from components.planning.depth import DepthRobot
        from components.robot.model import RobotModel, RobotSpec

        key = json.dumps(robot, sort_keys=True)
        if key not in self._depth_robots:  # the gripper's own sphere fit where the checkpoint's path channels had one
            hand_fit = self.path_channels.hand_fit() if self.path_channels is not None else None
            self._depth_robots[key] = DepthRobot(RobotModel(RobotSpec.from_config(robot)), None, hand_fit)
        return self._depth_robots[key]


def load_depth(path: str | Path) -> np.ndarray:
    """Depth in metres from .npy (metres) or a 16-bit .png (millimetres)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"depth file {path} does not exist")
    if path.suffix == ".npy":
        depth = np.load(path, allow_pickle=False)
        return np.asarray(depth, dtype=np.float32)
    if path.suffix == ".png":
        from PIL import Image

        image = np.asarray(Image.open(path))
        if image.ndim != 2:
            raise ValueError(f"depth file {path}: expected a single-channel PNG in millimetres, got shape {image.shape}")
        return image.astype(np.float32) / 1000.0
    raise ValueError(f"depth file {path}: unsupported extension {path.suffix!r} (use .npy or .png)")


def load_proposals(path: str | Path) -> Proposals:
    import pandas as pd

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"proposals file {path} does not exist")
    if path.suffix == ".parquet":
        table = pd.read_parquet(path)
    elif path.suffix == ".csv":
        table = pd.read_csv(path)
    else:
        raise ValueError(f"proposals file {path}: unsupported extension {path.suffix!r} (use .parquet or .csv)")
    return Proposals.from_table(table, source=str(path))
