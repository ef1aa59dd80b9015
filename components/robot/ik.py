"""Batched inverse kinematics of the TCP pose: damped least squares (Levenberg-Marquardt) in torch.

Every goal starts from q_start; goals that fail get `restarts` more tries from starts drawn once from
np.random.default_rng(seed) (the same starts for every goal, so a goal's answer does not depend on its
batch mates). Each step is clamped into the URDF limits, and a solution counts only if FK at the end
puts the TCP within the tolerances of the target. Device-agnostic: everything runs on model.device.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np
import torch

from components.robot.model import RobotModel

Tensor = torch.Tensor


@dataclass(frozen=True)
class IKParams:
    max_iterations: int = 60  # LM iterations per start
    position_tolerance: float = 0.005  # metres, at the TCP
    rotation_tolerance: float = 0.05  # radians, angle of target^-1 * reached
    damping: float = 0.05  # initial LM lambda (adapted per goal: x0.5 on success, x4 on a rejected step)
    damping_min: float = 1e-6
    damping_max: float = 1e3
    restarts: int = 8  # extra starts for goals that failed from q_start
    restart_std: float = 1.5  # radians: even restarts perturb q_start by N(0, std); odd ones are uniform in the limits
    seed: int = 0
    chunk_size: int = 4096  # goals solved at once (bounds memory)

    @classmethod
    def from_dict(cls, values: dict | None) -> "IKParams":
        values = dict(values or {})
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ValueError(f"ik params: unknown keys {unknown}; known keys are {sorted(known)}")
        kwargs = {}
        for name, value in values.items():
            kind = int if known[name].type in ("int", int) else float
            try:
                kwargs[name] = kind(value)
            except (TypeError, ValueError):
                raise ValueError(f"ik params: {name} must be {kind.__name__}, got {value!r}") from None
        params = cls(**kwargs)
        params.validate()
        return params

    def validate(self) -> None:
        positive = ["max_iterations", "position_tolerance", "rotation_tolerance", "damping", "chunk_size"]
        bad = [n for n in positive if getattr(self, n) <= 0]
        if bad or self.restarts < 0 or self.restart_std < 0:
            raise ValueError(f"ik params: {bad or ['restarts/restart_std']} must be positive (restarts, restart_std >= 0)")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class IKResult:
    q: np.ndarray  # [m, dof] float32, NaN rows where no solution was found
    ok: np.ndarray  # [m] bool
    position_error: np.ndarray  # [m] float32, metres (of the best attempt, also where not ok)
    rotation_error: np.ndarray  # [m] float32, radians
    seconds: float = 0.0

    @property
    def success_rate(self) -> float:
        return float(self.ok.mean()) if self.ok.size else 0.0


def _rotation_vector(rot: Tensor) -> Tensor:
    """Axis * angle of rotation matrices [B, 3, 3] -> [B, 3] (via a quaternion: well defined near pi)."""
    import pytorch_kinematics as pk

    quat = pk.matrix_to_quaternion(rot)  # [B, 4] (w, x, y, z)
    quat = torch.where(quat[:, :1] < 0, -quat, quat)  # w >= 0: the short way round
    w, v = quat[:, 0], quat[:, 1:]
    norm = v.norm(dim=1)
    angle = 2 * torch.atan2(norm, w)
    scale = torch.where(norm > 1e-7, angle / norm.clamp_min(1e-12), 2.0 / w.clamp_min(1e-12))
    return v * scale[:, None]


def pose_error(target: Tensor, reached: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """World-frame error twist [B, 6] (dp, rotation vector of target R * reached R^T), |dp| [B], angle [B]."""
    dp = target[:, :3, 3] - reached[:, :3, 3]
    rotvec = _rotation_vector(target[:, :3, :3] @ reached[:, :3, :3].transpose(1, 2))
    return torch.cat([dp, rotvec], dim=1), dp.norm(dim=1), rotvec.norm(dim=1)


def restart_starts(model: RobotModel, params: IKParams) -> Tensor:
    """[restarts, dof] deterministic extra starts: alternately perturbed q_start and uniform in the limits."""
    rng = np.random.default_rng(params.seed)
    lower, upper = model.lower.cpu().double().numpy(), model.upper.cpu().double().numpy()
    q_start = model.q_start.cpu().double().numpy()
    starts = []
    for k in range(params.restarts):
        noise = rng.standard_normal(model.dof)
        uniform = lower + rng.random(model.dof) * (upper - lower)
        starts.append(np.clip(q_start + params.restart_std * noise, lower, upper) if k % 2 == 0 else uniform)
    return torch.as_tensor(np.array(starts).reshape(-1, model.dof), device=model.device, dtype=model.dtype)


def _solve_from(model: RobotModel, targets: Tensor, q0: Tensor, params: IKParams) -> tuple[Tensor, Tensor, Tensor]:
    """LM from starts q0 [b, dof] towards targets [b, 4, 4]; returns q [b, dof], |dp| [b], angle [b]."""
    q = q0.clone()
    tcp, jac_all = model.tcp_pose_and_jacobian(q)  # [b, 4, 4], [b, 6, dof]
    err, pos_err, rot_err = pose_error(targets, tcp)
    lam = torch.full((q.shape[0],), params.damping, device=q.device, dtype=q.dtype)
    active = torch.nonzero((pos_err > params.position_tolerance) | (rot_err > params.rotation_tolerance)).squeeze(1)
    eye6 = torch.eye(6, device=q.device, dtype=q.dtype)
    for _ in range(params.max_iterations):
        if active.numel() == 0:
            break
        qa, ea, la = q[active], err[active], lam[active]  # [a, dof], [a, 6], [a]
        jac = jac_all[active]  # [a, 6, dof]
        # dq = J^T (J J^T + lambda I)^-1 e: a 6x6 solve per goal, cheap for a 7-dof arm.
        jjt = jac @ jac.transpose(1, 2) + la[:, None, None] * eye6
        dq = (jac.transpose(1, 2) @ torch.linalg.solve(jjt, ea[:, :, None])).squeeze(2)
        q_try = torch.minimum(torch.maximum(qa + dq, model.lower), model.upper)  # limits respected each step
        tcp_try, jac_try = model.tcp_pose_and_jacobian(q_try)  # the Jacobian comes with FK at no extra pass
        e_try, p_try, r_try = pose_error(targets[active], tcp_try)
        better = e_try.norm(dim=1) < ea.norm(dim=1)
        accepted = active[better]
        q[accepted], err[accepted], pos_err[accepted], rot_err[accepted] = q_try[better], e_try[better], p_try[better], r_try[better]
        jac_all[accepted] = jac_try[better]
        lam[active] = torch.where(better, la * 0.5, la * 4.0).clamp(params.damping_min, params.damping_max)
        done = (pos_err[active] <= params.position_tolerance) & (rot_err[active] <= params.rotation_tolerance)
        active = active[~done]
    return q, pos_err, rot_err


def solve_ik(model: RobotModel, targets, params: IKParams | None = None) -> IKResult:
    """IK for world_from_tcp targets [m, 4, 4] (Tensor or ndarray). Deterministic for equal inputs."""
    import time

    params = params or IKParams()
    started = time.perf_counter()
    targets = torch.as_tensor(np.asarray(targets) if not torch.is_tensor(targets) else targets)
    targets = targets.to(device=model.device, dtype=model.dtype)
    if targets.dim() != 3 or targets.shape[1:] != (4, 4):
        raise ValueError(f"IK targets must be [m, 4, 4], got {tuple(targets.shape)}")
    m, dof = targets.shape[0], model.dof
    q_out = torch.full((m, dof), float("nan"), device=model.device, dtype=model.dtype)
    ok_out = torch.zeros(m, dtype=torch.bool, device=model.device)
    pos_out = torch.full((m,), float("inf"), device=model.device, dtype=model.dtype)
    rot_out = torch.full((m,), float("inf"), device=model.device, dtype=model.dtype)
    starts = torch.cat([model.q_start[None], restart_starts(model, params)])  # [1 + restarts, dof]
    finite = torch.isfinite(targets.reshape(m, -1)).all(dim=1)
    with torch.no_grad():
        for begin in range(0, m, params.chunk_size):
            idx = torch.arange(begin, min(begin + params.chunk_size, m), device=model.device)
            idx = idx[finite[idx]]  # NaN targets stay unsolved
            for start in starts:
                if idx.numel() == 0:
                    break
                q, _, _ = _solve_from(model, targets[idx], start.expand(idx.numel(), dof), params)
                # Judge by a fresh FK at the end, as the contract measures it.
                _, pos_err, rot_err = pose_error(targets[idx], model.tcp_pose(q))
                ok = (pos_err <= params.position_tolerance) & (rot_err <= params.rotation_tolerance) & model.within_limits(q)
                keep_best = (pos_err < pos_out[idx]) | ok
                pos_out[idx[keep_best]], rot_out[idx[keep_best]] = pos_err[keep_best], rot_err[keep_best]
                q_out[idx[ok]] = q[ok]
                ok_out[idx[ok]] = True
                idx = idx[~ok]
    return IKResult(
        q=q_out.cpu().numpy().astype(np.float32),
        ok=ok_out.cpu().numpy(),
        position_error=pos_out.cpu().numpy().astype(np.float32),
        rotation_error=rot_out.cpu().numpy().astype(np.float32),
        seconds=time.perf_counter() - started,
    )
