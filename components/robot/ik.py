"""Batched inverse kinematics of the TCP pose: damped least squares (Levenberg-Marquardt) in torch.

Every goal starts from q_start; goals that fail then run from all `restarts` starts at once (one batch)
and keep the first start's solution, in start order, that succeeded. The starts are drawn once from
np.random.default_rng(seed), the same for every goal, so a goal's answer does not depend on its batch
mates (up to float rounding). Each step is clamped into the URDF limits, and a solution counts only if
FK at the end puts the TCP within the tolerances of the target. Device-agnostic: everything runs on
model.device.

Speed (v2 of the ik stage): a start is abandoned once its error norm fell by less than
`stall_improvement` (10%) over `stall_window` (3) iterations (hopeless goals stop after a few
iterations instead of running max_iterations from every start); rows leave the batch as soon as they
converge or stall; the TCP FK + Jacobian is a folded chain with a few GEMMs per joint
(RobotModel.tcp_frame_and_jacobian) and the 6x6 damped solves are an unrolled Cholesky. Results differ
from v1 only where a start would have converged after stalling (none on the standard scene: the same
1553 of 3217 goals solved); every solution still lies within the limits and the tolerances.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from components.robot.ik_params import IKParams  # noqa: F401  (re-exported)
from components.robot.model import RobotModel

Tensor = torch.Tensor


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


def _fast_rotation_vector(rot: Tensor) -> Tensor:
    """Axis * angle of rotation matrices [B, 3, 3] from the skew part and the trace (cheap); the few
    within ~1e-3 of a half turn, where the skew part vanishes, go through the quaternion."""
    v = 0.5 * torch.stack([rot[:, 2, 1] - rot[:, 1, 2], rot[:, 0, 2] - rot[:, 2, 0], rot[:, 1, 0] - rot[:, 0, 1]], dim=1)
    cos = ((rot[:, 0, 0] + rot[:, 1, 1] + rot[:, 2, 2] - 1) * 0.5).clamp(-1, 1)
    sin = v.norm(dim=1)
    angle = torch.atan2(sin, cos)
    out = v * torch.where(sin > 1e-6, angle / sin.clamp_min(1e-12), torch.ones_like(sin))[:, None]
    near_pi = (cos < 0) & (sin < 1e-3)
    if bool(near_pi.any()):
        out[near_pi] = _rotation_vector(rot[near_pi])
    return out


def _frame_error(t_rot: Tensor, t_pos: Tensor, rot: Tensor, pos: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """pose_error on (R [B, 3, 3], p [B, 3]) pairs: twist [B, 6], |dp| [B], angle [B]."""
    dp = t_pos - pos
    rotvec = _fast_rotation_vector(t_rot @ rot.transpose(1, 2))
    return torch.cat([dp, rotvec], dim=1), dp.norm(dim=1), rotvec.norm(dim=1)


def ik_starts(model: RobotModel, seed: int, n: int, std: float) -> Tensor:
    """[n, dof] deterministic starts: alternately q_start perturbed by N(0, std) and uniform in the limits,
    from np.random.default_rng(seed). Prefix-stable: the first k of n starts are the k starts."""
    rng = np.random.default_rng(seed)
    lower, upper = model.lower.cpu().double().numpy(), model.upper.cpu().double().numpy()
    q_start = model.q_start.cpu().double().numpy()
    starts = []
    for k in range(n):
        noise = rng.standard_normal(model.dof)
        uniform = lower + rng.random(model.dof) * (upper - lower)
        starts.append(np.clip(q_start + std * noise, lower, upper) if k % 2 == 0 else uniform)
    return torch.as_tensor(np.array(starts).reshape(-1, model.dof), device=model.device, dtype=model.dtype)


def restart_starts(model: RobotModel, params: IKParams) -> Tensor:
    """[restarts, dof] deterministic extra starts: alternately perturbed q_start and uniform in the limits."""
    return ik_starts(model, params.seed, params.restarts, params.restart_std)


def _damped_step(jac: Tensor, err: Tensor, lam: Tensor) -> Tensor:
    """dq = J^T (J J^T + lambda I)^-1 e for J [B, 6, n], e [B, 6], lambda [B] -> [B, n].

    The 6x6 systems are solved by an unrolled Cholesky factorisation over [B]-vectors (structure of
    arrays): batched LAPACK pays a per-matrix overhead that dominates at this size (about 2x slower at
    4000 goals). No op mixes rows."""
    rows = jac.shape[1]
    jr = jac.permute(1, 0, 2).contiguous()  # [6, B, n]
    a = {}
    for r in range(rows):
        products = (jr[r:] * jr[r][None]).sum(-1)  # [6 - r, B]: (J J^T)[c, r] for c >= r
        for c in range(r, rows):
            a[c, r] = products[c - r]
    low = {}
    for j in range(rows):
        diagonal = a[j, j] + lam
        for k in range(j):
            diagonal = diagonal - low[j, k] * low[j, k]
        low[j, j] = diagonal.clamp_min(1e-30).sqrt()
        inverse = 1.0 / low[j, j]
        for i in range(j + 1, rows):
            value = a[i, j]
            for k in range(j):
                value = value - low[i, k] * low[j, k]
            low[i, j] = value * inverse
    y = []
    for i in range(rows):  # L y = e
        value = err[:, i]
        for k in range(i):
            value = value - low[i, k] * y[k]
        y.append(value / low[i, i])
    x = [None] * rows
    for i in reversed(range(rows)):  # L^T x = y
        value = y[i]
        for k in range(i + 1, rows):
            value = value - low[k, i] * x[k]
        x[i] = value / low[i, i]
    return (jr * torch.stack(x)[:, :, None]).sum(0)


def _solve_batch(model: RobotModel, t_rot: Tensor, t_pos: Tensor, q0: Tensor, params: IKParams) -> Tensor:
    """LM from starts q0 [b, dof] towards targets (R [b, 3, 3], p [b, 3]); returns the last accepted q [b, dof].

    Rows leave the batch (which is compacted) as soon as they are within tolerance or have stalled: their
    error norm fell by less than stall_improvement over the last stall_window iterations. Every row is
    independent of the others (up to float rounding, which BLAS kernels may vary with the batch size)."""
    n, dof = q0.shape
    q_out = q0.clone()
    rows = torch.arange(n, device=q0.device)
    q = q0.clone()
    rot, pos, jac = model.tcp_frame_and_jacobian(q)
    err, pos_err, rot_err = _frame_error(t_rot, t_pos, rot, pos)
    norm = err.norm(dim=1)
    lam = torch.full((n,), params.damping, device=q.device, dtype=q.dtype)
    window, keep_ratio = params.stall_window, 1.0 - params.stall_improvement
    history = norm[:, None].repeat(1, window)  # ring buffer of the last `window` error norms
    lower, upper = model.lower, model.upper
    leaving = (pos_err <= params.position_tolerance) & (rot_err <= params.rotation_tolerance)
    for iteration in range(1, params.max_iterations + 1):
        if bool(leaving.any()):
            q_out[rows[leaving]] = q[leaving]
            stay = ~leaving
            rows, q, err, norm, lam, jac, history = rows[stay], q[stay], err[stay], norm[stay], lam[stay], jac[stay], history[stay]
            t_rot, t_pos = t_rot[stay], t_pos[stay]
        if rows.numel() == 0:
            break
        # dq = J^T (J J^T + lambda I)^-1 e: a 6x6 solve per goal, cheap for a 7-dof arm.
        dq = _damped_step(jac, err, lam)
        q_try = torch.minimum(torch.maximum(q + dq, lower), upper)  # limits respected each step
        rot_try, pos_try, jac_try = model.tcp_frame_and_jacobian(q_try)
        e_try, p_try, r_try = _frame_error(t_rot, t_pos, rot_try, pos_try)
        n_try = e_try.norm(dim=1)
        better = n_try < norm
        b1 = better[:, None]
        q, err, norm = torch.where(b1, q_try, q), torch.where(b1, e_try, err), torch.where(better, n_try, norm)
        jac = torch.where(better[:, None, None], jac_try, jac)
        lam = torch.where(better, lam * 0.5, lam * 4.0).clamp(params.damping_min, params.damping_max)
        done = better & (p_try <= params.position_tolerance) & (r_try <= params.rotation_tolerance)
        slot = iteration % window
        stalled = norm > keep_ratio * history[:, slot] if iteration >= window and params.stall_improvement > 0 else torch.zeros_like(done)
        history[:, slot] = norm
        leaving = done | stalled
    q_out[rows] = q
    return q_out


def _judge(model: RobotModel, t_rot: Tensor, t_pos: Tensor, q: Tensor, params: IKParams) -> tuple[Tensor, Tensor, Tensor]:
    """A fresh FK at the end, as the contract measures it: (ok, |dp|, angle)."""
    rot, pos, _ = model.tcp_frame_and_jacobian(q)
    _, pos_err, rot_err = _frame_error(t_rot, t_pos, rot, pos)
    ok = (pos_err <= params.position_tolerance) & (rot_err <= params.rotation_tolerance) & model.within_limits(q)
    return ok, pos_err, rot_err


def _as_targets(model: RobotModel, targets) -> Tensor:
    if not torch.is_tensor(targets):
        targets = np.asarray(targets)
        # a store's arrays are read-only (shared between tasks): torch must not alias them
        targets = torch.from_numpy(targets if targets.flags.writeable else targets.copy())
    targets = targets.to(device=model.device, dtype=model.dtype)
    if targets.dim() != 3 or targets.shape[1:] != (4, 4):
        raise ValueError(f"IK targets must be [m, 4, 4], got {tuple(targets.shape)}")
    return targets


def solve_ik(model: RobotModel, targets, params: IKParams | None = None) -> IKResult:
    """IK for world_from_tcp targets [m, 4, 4] (Tensor or ndarray). Deterministic for equal inputs.

    Every goal first runs from q_start; the goals that fail then run from all `restarts` starts at once
    (one batch) and keep the solution of the first start, in order, that succeeded."""
    import time

    params = params or IKParams()
    started = time.perf_counter()
    targets = _as_targets(model, targets)
    m, dof = targets.shape[0], model.dof
    q_out = torch.full((m, dof), float("nan"), device=model.device, dtype=model.dtype)
    ok_out = torch.zeros(m, dtype=torch.bool, device=model.device)
    pos_out = torch.full((m,), float("inf"), device=model.device, dtype=model.dtype)
    rot_out = torch.full((m,), float("inf"), device=model.device, dtype=model.dtype)
    restarts = restart_starts(model, params)  # [restarts, dof]
    finite = torch.isfinite(targets.reshape(m, 16)).all(dim=1)
    # inference mode, not only no_grad: no version counters or view tracking on the ~2,000 small ops of a solve, which
    # are launch-bound (the ik stage ~20% faster, the same values; docs/benchmarks.md, session 34)
    with torch.inference_mode():
        for begin in range(0, m, params.chunk_size):
            idx = torch.arange(begin, min(begin + params.chunk_size, m), device=model.device)
            idx = idx[finite[idx]]  # NaN targets stay unsolved
            if idx.numel() == 0:
                continue
            t_rot, t_pos = targets[idx, :3, :3], targets[idx, :3, 3]
            q = _solve_batch(model, t_rot, t_pos, model.q_start.expand(idx.numel(), dof), params)
            ok, pos_err, rot_err = _judge(model, t_rot, t_pos, q, params)
            pos_out[idx], rot_out[idx] = pos_err, rot_err
            q_out[idx[ok]], ok_out[idx[ok]] = q[ok], True
            fail = torch.nonzero(~ok).squeeze(1)
            k = restarts.shape[0]
            if k == 0 or fail.numel() == 0:
                continue
            f_rot, f_pos = t_rot[fail].repeat_interleave(k, 0), t_pos[fail].repeat_interleave(k, 0)
            q = _solve_batch(model, f_rot, f_pos, restarts.repeat(fail.numel(), 1), params)
            ok_r, pos_r, rot_r = (v.reshape(fail.numel(), k) for v in _judge(model, f_rot, f_pos, q, params))
            q = q.reshape(fail.numel(), k, dof)
            any_ok = ok_r.any(dim=1)
            first = torch.argmax(ok_r.to(torch.int8), dim=1)  # the first successful start, in order
            best = torch.argmin(pos_r, dim=1)
            pick = torch.where(any_ok, first, best)
            rows = torch.arange(fail.numel(), device=model.device)
            p_pick, r_pick = pos_r[rows, pick], rot_r[rows, pick]
            target_rows = idx[fail]
            better = any_ok | (p_pick < pos_out[target_rows])
            pos_out[target_rows[better]], rot_out[target_rows[better]] = p_pick[better], r_pick[better]
            q_out[target_rows[any_ok]] = q[rows, pick][any_ok]
            ok_out[target_rows[any_ok]] = True
    return IKResult(
        q=q_out.cpu().numpy().astype(np.float32),
        ok=ok_out.cpu().numpy(),
        position_error=pos_out.cpu().numpy().astype(np.float32),
        rotation_error=rot_out.cpu().numpy().astype(np.float32),
        seconds=time.perf_counter() - started,
    )


@dataclass
class MultiIKResult:
    q: np.ndarray  # [m, k, dof] float32, NaN where start k found no solution
    ok: np.ndarray  # [m, k] bool
    seconds: float = 0.0


def solve_ik_multi(model: RobotModel, targets, k: int, params: IKParams | None = None) -> MultiIKResult:
    """K solutions per target from K deterministic starts (q_start, then the same start sequence that
    solve_ik's restarts use, so its starts are a prefix of these), every start run to its end.

    solve_ik is unchanged by this; equal solutions from different starts are kept as they are."""
    import time

    params = params or IKParams()
    if k < 1:
        raise ValueError(f"solve_ik_multi: k must be >= 1, got {k}")
    started = time.perf_counter()
    targets = _as_targets(model, targets)
    m, dof = targets.shape[0], model.dof
    starts = torch.cat([model.q_start[None], ik_starts(model, params.seed, k - 1, params.restart_std)])  # [k, dof]
    q_out = torch.full((m, k, dof), float("nan"), device=model.device, dtype=model.dtype)
    ok_out = torch.zeros((m, k), dtype=torch.bool, device=model.device)
    finite = torch.isfinite(targets.reshape(m, 16)).all(dim=1)
    per_chunk = max(1, params.chunk_size // k)
    with torch.inference_mode():  # as solve_ik
        for begin in range(0, m, per_chunk):
            idx = torch.arange(begin, min(begin + per_chunk, m), device=model.device)
            idx = idx[finite[idx]]
            if idx.numel() == 0:
                continue
            t_rot = targets[idx, :3, :3].repeat_interleave(k, 0)
            t_pos = targets[idx, :3, 3].repeat_interleave(k, 0)
            q = _solve_batch(model, t_rot, t_pos, starts.repeat(idx.numel(), 1), params)
            ok = _judge(model, t_rot, t_pos, q, params)[0].reshape(-1, k)
            q = torch.where(ok.reshape(-1)[:, None], q, torch.full_like(q, float("nan"))).reshape(-1, k, dof)
            q_out[idx], ok_out[idx] = q, ok
    return MultiIKResult(q_out.cpu().numpy().astype(np.float32), ok_out.cpu().numpy(), time.perf_counter() - started)
