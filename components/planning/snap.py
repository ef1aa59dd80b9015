"""The "snap" label planner: a straight line in joint space from q_start to the IK solution.

reason (the first that applies): 1 no IK solution, 2 gripper in collision at the goal (pruned),
3 arm or gripper in collision along the path (environment or self), else 0 (reachable).
The path has n = ceil(max_j |q_j - q_start_j| / max_joint_step) + 1 waypoints, q_start and q both
included, so no joint moves more than max_joint_step between waypoints.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from components.collision.checker import RobotCollisionChecker
from components.planning.params import SnapParams  # noqa: F401  (re-exported)

NO_IK, GRIPPER_IN_COLLISION, PATH_IN_COLLISION, REACHABLE = 1, 2, 3, 0


@dataclass
class PlanCheckResult:
    reachable: np.ndarray  # [m] bool
    reason: np.ndarray  # [m] uint8
    first_collision: np.ndarray  # [m] int32, waypoint index for reason 3 else -1
    n_waypoints: np.ndarray  # [m] int32 (0 where no path was checked)
    seconds: float = 0.0
    n_path_checked: int = 0
    solution: np.ndarray | None = None  # [m] int16, multi-solution planners: the candidate used
    q: np.ndarray | None = None  # [m, dof] float32, multi-solution planners: its configuration
    # snap with continuous: per grasp 0 (no free path at the waypoints), 1 proven free between them too,
    # 2 touching between two waypoints, 3 not proven (2 and 3 are labelled path collisions)
    continuous: np.ndarray | None = None
    continuous_stats: dict | None = None

    @property
    def grasps_per_second(self) -> float:
        return len(self.reason) / self.seconds if self.seconds > 0 else float("inf")


def waypoint_counts(q_start: np.ndarray, q: np.ndarray, max_joint_step: float) -> np.ndarray:
    """[m] int: ceil(max_j |q_j - q_start_j| / step) + 1."""
    span = np.abs(q.astype(np.float64) - q_start.astype(np.float64)).max(axis=1)
    return (np.ceil(span / max_joint_step - 1e-9).astype(np.int64) + 1).clip(min=1)


def linear_waypoints(q_start: np.ndarray, q: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All waypoints of all paths: (q_waypoints [sum(counts), dof] float32, path_index [sum(counts)])."""
    path_index = np.repeat(np.arange(len(q)), counts)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    step = np.arange(len(path_index)) - starts[path_index]  # waypoint index within its path
    denominator = np.maximum(counts - 1, 1)[path_index]
    fraction = (step / denominator)[:, None]
    # Exact ends: fraction 0 gives q_start and fraction 1 gives q bit for bit.
    qs, qg = q_start.astype(np.float64)[None], q.astype(np.float64)[path_index]
    waypoints = np.where(fraction >= 1.0, qg, qs + fraction * (qg - qs))
    return waypoints.astype(np.float32), path_index


def snap_plan_check(checker: RobotCollisionChecker, q_start, q, ik_ok, gripper_in_collision, params: SnapParams | None = None) -> PlanCheckResult:
    params = params or SnapParams()
    started = time.perf_counter()
    q = np.asarray(q, dtype=np.float32)
    m = len(q)
    q_start = np.asarray(q_start, dtype=np.float32).reshape(-1)
    ik_ok = np.asarray(ik_ok, dtype=bool) & np.isfinite(q).all(axis=1)
    gripper_in_collision = np.asarray(gripper_in_collision, dtype=bool)
    reason = np.zeros(m, dtype=np.uint8)
    reason[~ik_ok] = NO_IK
    reason[ik_ok & gripper_in_collision] = GRIPPER_IN_COLLISION
    first_collision = np.full(m, -1, dtype=np.int32)
    n_waypoints = np.zeros(m, dtype=np.int32)
    todo = np.nonzero(reason == 0)[0]  # only grasps that pass IK and prune are path-checked
    certifier, continuous, continuous_stats = None, None, None
    if params.continuous:
        from components.collision.continuous import PROVEN, ContinuousParams, SegmentCertifier

        certifier = SegmentCertifier(checker, ContinuousParams(params.continuous_sphere_depth,
                                                               params.continuous_max_depth))
        continuous = np.zeros(m, dtype=np.uint8)
        continuous_stats = {"n_segments": 0, "n_bisections": 0, "n_exact_distances": 0, "seconds": 0.0}
    if todo.size:
        counts = waypoint_counts(q_start, q[todo], params.max_joint_step)
        n_waypoints[todo] = counts
        # Chunk by whole paths so each chunk's FK batch stays near chunk_waypoints.
        ends = np.cumsum(counts)
        begin = 0
        checker.stats = type(checker.stats)()  # counters over all chunks of this call
        while begin < todo.size:
            end = int(np.searchsorted(ends, (ends[begin - 1] if begin else 0) + params.chunk_waypoints, side="right"))
            end = max(end, begin + 1)
            waypoints, path_index = linear_waypoints(q_start, q[todo[begin:end]], counts[begin:end])
            first = checker.first_collisions(waypoints, path_index, end - begin, reset_stats=False)
            hit = first >= 0
            first_collision[todo[begin:end][hit]] = first[hit]
            reason[todo[begin:end][hit]] = PATH_IN_COLLISION
            if certifier is not None and (~hit).any():
                free = np.nonzero(~hit)[0]
                keep = np.isin(path_index, free)
                renumber = np.full(end - begin, -1)
                renumber[free] = np.arange(free.size)
                proof = certifier.certify(waypoints[keep], renumber[path_index[keep]], free.size)
                rows = todo[begin:end][free]
                continuous[rows] = proof.code
                failed = proof.code != PROVEN
                first_collision[rows[failed]] = proof.first_segment[failed]
                reason[rows[failed]] = PATH_IN_COLLISION
                for k in ("n_segments", "n_bisections", "n_exact_distances"):
                    continuous_stats[k] += getattr(proof, k)
                continuous_stats["seconds"] += proof.seconds
            begin = end
    return PlanCheckResult(
        reachable=reason == REACHABLE,
        reason=reason,
        first_collision=first_collision,
        n_waypoints=n_waypoints,
        seconds=time.perf_counter() - started,
        n_path_checked=int(todo.size),
        continuous=continuous,
        continuous_stats=continuous_stats,
    )
