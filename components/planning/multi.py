"""Label planners that use several IK solutions per grasp (the seed's 4.3.2 and a multi-path snap).

Candidates per grasp: the `ik` artifact's solution (where it has one) first, then the K solutions of
solve_ik_multi in start order, exact duplicates dropped. Reasons (the first that applies), as for snap:
1 no candidate at all, 2 the gripper in collision at the goal (pruned), 3 every candidate in collision,
else 0.
- ik_any_free: reachable when the whole robot (arm + gripper vs the environment, and self-collision)
  is free at any candidate; the "path" is the goal configuration alone (waypoints 1, first_collision 0
  for reason 3).
- snap_multi: reachable when the straight joint-space path from q_start to any candidate is free;
  first_collision for reason 3 is that of the first candidate's path.
`solution` (m,) int16 is the candidate index used (the first free one; 0 for reason 3; -1 without
candidates) and `q` its configuration. Candidates are checked in rounds (candidate j only for grasps
that no earlier candidate freed), so the cost grows only where the first candidate fails.
"""
from __future__ import annotations

import time

import numpy as np

from components.planning.snap import (GRIPPER_IN_COLLISION, NO_IK, PATH_IN_COLLISION, REACHABLE, PlanCheckResult,
                                      SnapParams, linear_waypoints, waypoint_counts)


def candidate_solutions(q_ik: np.ndarray, ok_ik: np.ndarray, q_multi: np.ndarray | None, ok_multi: np.ndarray | None,
                        tolerance: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """(q [m, C, dof] float32 with NaN where absent, ok [m, C]): ik's solution, then the multi ones,
    duplicates (max |dq| < tolerance of an earlier candidate) removed."""
    q_ik = np.asarray(q_ik, dtype=np.float32)
    ok_ik = np.asarray(ok_ik, dtype=bool) & np.isfinite(q_ik).all(axis=1)
    cands = [q_ik[:, None]]
    oks = [ok_ik[:, None]]
    if q_multi is not None:
        cands.append(np.asarray(q_multi, dtype=np.float32))
        oks.append(np.asarray(ok_multi, dtype=bool) & np.isfinite(q_multi).all(axis=2))
    q, ok = np.concatenate(cands, axis=1), np.concatenate(oks, axis=1)
    for j in range(1, q.shape[1]):
        for i in range(j):
            same = ok[:, i] & ok[:, j] & (np.abs(q[:, j] - q[:, i]).max(axis=1) < tolerance)
            ok[same, j] = False
    q = np.where(ok[:, :, None], q, np.nan).astype(np.float32)
    return q, ok


def _result(reason, first_collision, n_waypoints, started, n_checked, solution, q_chosen) -> PlanCheckResult:
    return PlanCheckResult(reachable=reason == REACHABLE, reason=reason, first_collision=first_collision,
                           n_waypoints=n_waypoints, seconds=time.perf_counter() - started, n_path_checked=n_checked,
                           solution=solution, q=q_chosen)


def _initial(q_cands, ok_cands, gripper_in_collision):
    m, dof = q_cands.shape[0], q_cands.shape[2]
    any_ok = ok_cands.any(axis=1)
    reason = np.zeros(m, dtype=np.uint8)
    reason[~any_ok] = NO_IK
    reason[any_ok & np.asarray(gripper_in_collision, dtype=bool)] = GRIPPER_IN_COLLISION
    solution = np.full(m, -1, dtype=np.int16)
    q_chosen = np.full((m, dof), np.nan, dtype=np.float32)
    return reason, solution, q_chosen


def ik_any_free_plan_check(checker, q_cands, ok_cands, gripper_in_collision) -> PlanCheckResult:
    """checker: RobotCollisionChecker or FastCollisionChecker; q_cands [m, C, dof], ok_cands [m, C]."""
    started = time.perf_counter()
    reason, solution, q_chosen = _initial(q_cands, ok_cands, gripper_in_collision)
    m = len(reason)
    first_collision = np.full(m, -1, dtype=np.int32)
    n_waypoints = np.zeros(m, dtype=np.int32)
    todo = np.nonzero(reason == 0)[0]
    n_waypoints[todo] = 1
    free = np.zeros(m, dtype=bool)
    checked = 0
    for j in range(q_cands.shape[1]):
        rows = todo[ok_cands[todo, j] & ~free[todo]]
        if rows.size == 0:
            continue
        q = q_cands[rows, j]
        hit = checker.in_collision(q)
        checked += rows.size
        free[rows[~hit]] = True
        solution[rows[~hit]] = j
        q_chosen[rows[~hit]] = q[~hit]
    blocked = todo[~free[todo]]
    reason[blocked] = PATH_IN_COLLISION
    first_collision[blocked] = 0
    first_ok = np.argmax(ok_cands, axis=1)
    solution[blocked] = first_ok[blocked]
    q_chosen[blocked] = q_cands[blocked, first_ok[blocked]]
    return _result(reason, first_collision, n_waypoints, started, checked, solution, q_chosen)


def snap_multi_plan_check(checker, q_start, q_cands, ok_cands, gripper_in_collision,
                          params: SnapParams | None = None) -> PlanCheckResult:
    params = params or SnapParams()
    started = time.perf_counter()
    q_start = np.asarray(q_start, dtype=np.float32).reshape(-1)
    reason, solution, q_chosen = _initial(q_cands, ok_cands, gripper_in_collision)
    m = len(reason)
    first_collision = np.full(m, -1, dtype=np.int32)
    n_waypoints = np.zeros(m, dtype=np.int32)
    todo = np.nonzero(reason == 0)[0]
    free = np.zeros(m, dtype=bool)
    seen = np.zeros(m, dtype=bool)  # the first checked candidate's path gives first_collision
    checked = 0
    checker.stats = type(checker.stats)()
    for j in range(q_cands.shape[1]):
        rows = todo[ok_cands[todo, j] & ~free[todo]]
        if rows.size == 0:
            continue
        q = q_cands[rows, j]
        counts = waypoint_counts(q_start, q, params.max_joint_step)
        first = np.full(rows.size, -1, dtype=np.int64)
        ends, begin = np.cumsum(counts), 0
        while begin < rows.size:  # chunks of whole paths, as snap does
            end = int(np.searchsorted(ends, (ends[begin - 1] if begin else 0) + params.chunk_waypoints, side="right"))
            end = max(end, begin + 1)
            waypoints, path_index = linear_waypoints(q_start, q[begin:end], counts[begin:end])
            first[begin:end] = checker.first_collisions(waypoints, path_index, end - begin, reset_stats=False)
            begin = end
        checked += rows.size
        new = ~seen[rows]
        first_collision[rows[new]] = first[new]
        n_waypoints[rows[new]] = counts[new]
        seen[rows] = True
        ok_path = first < 0
        free[rows[ok_path]] = True
        solution[rows[ok_path]] = j
        q_chosen[rows[ok_path]] = q[ok_path]
        n_waypoints[rows[ok_path]] = counts[ok_path]
    first_collision[free] = -1
    blocked = todo[~free[todo]]
    reason[blocked] = PATH_IN_COLLISION
    first_ok = np.argmax(ok_cands, axis=1)
    solution[blocked] = first_ok[blocked]
    q_chosen[blocked] = q_cands[blocked, first_ok[blocked]]
    return _result(reason, first_collision, n_waypoints, started, checked, solution, q_chosen)
