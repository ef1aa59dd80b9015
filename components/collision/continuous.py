"""Labels proven along the whole path: conservative advancement between the snap planner's waypoints.

The discrete check tests the robot at waypoints at most `max_joint_step` apart per joint; between two of
them the hand can move several centimetres. This module proves, for paths found free at their
waypoints, that no configuration on any segment touches the environment or a checked self pair.

Motion bound. Along a straight joint-space segment with steps dq, a point p of link l moves by at most
    delta_l = sum_j |dq_j| R[l, j],   R[l, j] >= |p - o_j| for every configuration,
with o_j joint j's origin (its velocity is sum_j dq_j axis_j x (p - o_j)). R[l, j] is the chain of
joint-origin distances from joint j to link l's joint plus the farthest hull vertex from that joint:
constants of the URDF (motion_bounds). Tighter where the ends are known: within t of the start, a point is
at most t |p1 - p0| plus the curve's distance from its chord (<= |p''| / 8, |p''| <= 2 (sum |dq|)^2 max R)
away, and the largest |p1 - p0| over a hull is at one of its vertices.

Clearance. With lower bounds c0, c1 of the distance between a link and the environment (or between the
two links of a pair) at the segment's ends, the distance at any point of the segment is at least
max(c0 - t delta, c1 - (1 - t) delta) >= (c0 + c1 - delta) / 2, so the segment is free when
c0 + c1 > delta + 2 margin. For a pair, delta is the distal link's motion relative to the proximal one:
the same sum over the joints between the two links only. Lower bounds,
cheapest first: the link's bounding sphere against the distance field, the pair's bounding spheres and
joint-space tables (FastCollisionChecker); the link's own spheres; then the exact hull distances (FCL).
A segment not proven is bisected, its halves tested with half the motion; after `sphere_depth` levels
the exact distances take over, up to `max_depth` levels. A configuration found touching on the way
marks the path in collision between two waypoints; a segment still unproven at `max_depth` marks it
unproven. Either way the snap planner labels it a path collision: "reachable" holds in continuous time.

A link that starts outside every closed mesh (the discrete check tests containment at the waypoints) and
keeps a positive distance to every surface along a segment cannot enter one, so surface distances suffice.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import fcl
import numpy as np
import torch

from components.collision.geometry import collide, fcl_transform

PROVEN, BETWEEN_WAYPOINTS, UNPROVEN = 1, 2, 3  # the plan_check artifact's `continuous` codes (0: not a free path)


@dataclass(frozen=True)
class ContinuousParams:
    sphere_depth: int = 0  # bisection levels that use the sphere bounds only (then exact distances)
    max_depth: int = 8  # bisection levels in all: 2^8 sub-segments of a waypoint step before "unproven"


@dataclass
class CertifyResult:
    code: np.ndarray  # [k] uint8 per path: PROVEN, BETWEEN_WAYPOINTS (touches between two) or UNPROVEN
    first_segment: np.ndarray  # [k] int: the first segment (its end waypoint's index) not proven, else -1
    n_segments: int = 0
    n_bisections: int = 0
    n_exact_distances: int = 0
    seconds: float = 0.0
    counts: dict = field(default_factory=dict)


def motion_bounds(checker) -> np.ndarray:
    """R [L, dof]: metres a point of each collision link moves per radian of each arm joint, at most."""
    model, exact = checker.model, getattr(checker, "exact", checker)
    if any(getattr(model, "_tcp_prismatic", [])):
        # a sliding joint moves distal points by |dq| and changes the reach of the joints before it: these
        # bounds assume revolute joints only
        raise NotImplementedError("planner.continuous: the motion bounds assume revolute arm joints; this robot has "
                                  "a prismatic one (set planner.continuous=false)")
    with torch.no_grad():
        _, _, origins = model._joint_frames(model.q_start[None], True)
        poses = exact.link_poses(model.q_start[None])[0]  # [L, 4, 4]
    origins = np.stack([o[0].double().cpu().numpy() for o in origins])  # [dof, 3] world, at q_start
    dof = len(origins)
    steps = np.linalg.norm(np.diff(origins, axis=0), axis=1)  # |o_{k+1} - o_k|, constant
    bounds = np.zeros((len(exact.links), dof))
    for i, geometry in enumerate(exact.geometry):
        k = int(model._link_attach[i])
        if k < 0:
            continue  # fixed to the base: it never moves
        hull = np.asarray(geometry.hull.vertices, np.float64) @ poses[i, :3, :3].T + poses[i, :3, 3]
        reach = float(np.linalg.norm(hull - origins[k], axis=1).max())
        for j in range(k + 1):
            bounds[i, j] = float(steps[j:k].sum()) + reach
    return bounds


class SegmentCertifier:
    """Proves snap paths free between their waypoints (see the module doc). `checker`: a
    FastCollisionChecker (sphere bounds first) or a RobotCollisionChecker (exact distances only)."""

    def __init__(self, checker, params: ContinuousParams | None = None):
        self.params = params or ContinuousParams()
        self.checker = checker
        self.exact = getattr(checker, "exact", checker)
        self.fast = checker if hasattr(checker, "field") else None
        self.model = checker.model
        bounds = motion_bounds(checker)  # [L, dof]
        self.R = torch.as_tensor(bounds, device=self.model.device, dtype=self.model.dtype)
        self.margin = float(self.fast.params.margin) if self.fast is not None else 1e-4
        pairs = self.exact.self_pair_ids
        self.pair_a = np.array([a for a, _ in pairs], dtype=np.int64)
        self.pair_b = np.array([b for _, b in pairs], dtype=np.int64)
        # A pair's distance changes only by the motion of the distal link relative to the proximal one:
        # the joints between them, with the distal link's reach from each (R rows, restricted).
        attach = np.asarray(self.model._link_attach)
        pair_bounds = np.zeros((len(pairs), bounds.shape[1]))
        for p, (a, b) in enumerate(pairs):
            if attach[a] > attach[b]:
                a, b = b, a
            moving = np.arange(bounds.shape[1])
            moving = (moving > attach[a]) & (moving <= attach[b])
            pair_bounds[p, moving] = bounds[b, moving]
        self.R_pair = pair_bounds  # [P, dof]
        # Hull vertices per link (padded with the first), for the chord: the largest displacement of any
        # hull point between two configurations is at a vertex (|T1 v - T0 v| is convex in v).
        hulls = [np.asarray(g.hull.vertices, np.float64) for g in self.exact.geometry]
        v_max = max(len(h) for h in hulls)
        padded = np.stack([np.concatenate([h, np.repeat(h[:1], v_max - len(h), axis=0)]) for h in hulls])
        self._hull = torch.as_tensor(padded, device=self.model.device, dtype=self.model.dtype)  # [L, V, 3]
        self._reach = bounds.max(axis=1)  # [L] the largest R[l, j]
        self.has_env = bool(self.exact.env_objects)

    # ---- lower bounds of clearance at configurations ----------------------------------------------------
    def _cheap_bounds(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """q [n, dof] -> (env [n, L], pairs [n, P]) lower bounds from bounding spheres and pair tables
        (-inf without a fast checker: then everything goes to the finer levels)."""
        n, n_links, n_pairs = q.shape[0], len(self.exact.links), len(self.pair_a)
        if self.fast is None:
            return (torch.full((n, n_links), -np.inf, dtype=q.dtype, device=q.device),
                    torch.full((n, n_pairs), -np.inf, dtype=q.dtype, device=q.device))
        fast = self.fast
        bound, _, _ = fast._probe(q)  # [n, L, 3]
        env = (fast.field.lower_bound(bound) - fast._bound_radius) if self.has_env else \
            torch.full((n, n_links), np.inf, dtype=q.dtype, device=q.device)
        if n_pairs:
            a, b = fast._pair_a, fast._pair_b
            pair = (bound[:, a] - bound[:, b]).norm(dim=-1) - fast._bound_radius[a] - fast._bound_radius[b]
            for p, joints, values, shape, lows, steps, rho in fast._tables:
                qj = q[:, joints]
                index = torch.minimum(torch.round((qj - lows) / steps).long().clamp_min(0), shape - 1)
                node = lows + index.to(q.dtype) * steps
                flat = index[:, 0] if len(joints) == 1 else index[:, 0] * shape[1] + index[:, 1]
                pair[:, p] = torch.maximum(pair[:, p], values[flat] - ((qj - node).abs() * rho).sum(dim=1))
        else:
            pair = torch.zeros((n, 0), dtype=q.dtype, device=q.device)
        return env, pair

    def _sphere_env_bounds(self, q: torch.Tensor, links: torch.Tensor) -> torch.Tensor:
        """Link spheres against the distance field: q [n, dof], links [n] -> [n] lower bounds."""
        fast = self.fast
        rot, trans = self.model.link_frames(q)  # [n, L, 3, 3], [n, L, 3]
        rows = torch.arange(q.shape[0], device=q.device)
        r, t = rot[rows, links], trans[rows, links]
        world = (r @ fast._centers[links].transpose(1, 2)).transpose(1, 2) + t[:, None]  # [n, S, 3]
        return (fast.field.lower_bound(world) - fast._radii[links]).amin(dim=1)

    def _exact_bound(self, q: np.ndarray, kind: np.ndarray, entity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """FCL distances: q [n, dof] numpy, kind [n] (0 link vs environment, 1 self pair), entity [n]
        (link or pair index) -> (lower bound [n], touching [n] bool). Repeated (q, kind, entity) rows are
        computed once; environment objects are visited nearest box first and skipped once their box is
        farther than the distance found."""
        rows = np.concatenate([q, kind[:, None], entity[:, None]], axis=1)
        unique, inverse = np.unique(rows, axis=0, return_inverse=True)
        q_u, kind_u, entity_u = unique[:, :-2], unique[:, -2].astype(np.int64), unique[:, -1].astype(np.int64)
        exact, request = self.exact, fcl.DistanceRequest()
        with torch.no_grad():
            poses = exact.link_poses(torch.as_tensor(q_u, device=self.model.device, dtype=self.model.dtype))
        out, touching = np.empty(len(q_u)), np.zeros(len(q_u), dtype=bool)
        gaps, order = self._env_box_gaps(poses, kind_u, entity_u)
        for i in range(len(q_u)):
            if kind_u[i] == 0:
                link = int(entity_u[i])
                obj = exact.geometry[link].fcl_object
                obj.setTransform(fcl_transform(poses[i, link]))
                best = np.inf
                for e in order[i]:
                    if gaps[i, e] >= best:
                        break
                    env = exact.env_objects[e]
                    d = fcl.distance(obj, env, request, fcl.DistanceResult())
                    if d <= 0 and collide(obj, env, exact.request):
                        touching[i] = True
                        break
                    best = min(best, d)
            else:
                a, b = int(self.pair_a[entity_u[i]]), int(self.pair_b[entity_u[i]])
                oa, ob = exact.geometry[a].fcl_object, exact.geometry[b].fcl_object
                oa.setTransform(fcl_transform(poses[i, a]))
                ob.setTransform(fcl_transform(poses[i, b]))
                best = fcl.distance(oa, ob, request, fcl.DistanceResult())
                if best <= 0 and collide(oa, ob, exact.request):
                    touching[i] = True
            out[i] = -1.0 if touching[i] else max(best, 0.0)
        return out[inverse.reshape(-1)], touching[inverse.reshape(-1)]

    def _env_box_gaps(self, poses: np.ndarray, kind: np.ndarray, entity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For the link items (kind 0) at their link poses [n, L, 4, 4]: the gap between the link hull's world
        box and each environment object's box [n, E], and the objects nearest box first [n, E] (rows of other
        items are unused). One batched transform per link instead of one per item."""
        exact = self.exact
        n, n_env = len(kind), len(exact.env_lo)
        lo, hi = np.zeros((n, 3)), np.zeros((n, 3))
        items = np.nonzero(kind == 0)[0]
        for link in np.unique(entity[items]):
            rows = items[entity[items] == link]
            pose = poses[rows, int(link)]  # [k, 4, 4]
            hull = np.asarray(exact.geometry[int(link)].hull.vertices) @ pose[:, :3, :3].transpose(0, 2, 1) \
                + pose[:, None, :3, 3]  # [k, V, 3]
            lo[rows], hi[rows] = hull.min(axis=1), hull.max(axis=1)
        gaps = np.linalg.norm(np.maximum(0.0, np.maximum(exact.env_lo[None] - hi[:, None],
                                                         lo[:, None] - exact.env_hi[None])), axis=2)  # [n, E]
        return gaps, np.argsort(gaps, axis=1) if n_env else np.zeros((n, 0), dtype=np.int64)

    def _motion(self, lo_q: np.ndarray, hi_q: np.ndarray, R: np.ndarray, kind: np.ndarray,
                entity: np.ndarray) -> np.ndarray:
        """How far the items' links (or a pair's distal link relative to its proximal one) move along
        sub-segments lo_q -> hi_q [n, dof]: the linear bound sum_j |dq_j| R[l, j]; for a link against the
        environment also the chord bound (the largest hull-vertex displacement between the two ends, plus
        twice the curve's distance from its chord, |p''| / 8 with |p''| <= 2 (sum_j |dq_j|)^2 max_j R[l, j]),
        whichever is smaller."""
        step = np.abs(hi_q - lo_q)
        out = np.empty(len(kind))
        e, p = kind == 0, kind == 1
        out[e] = (step[e] * R[entity[e]]).sum(axis=1)
        out[p] = (step[p] * self.R_pair[entity[p]]).sum(axis=1)
        if e.any():
            idx = np.nonzero(e)[0]
            dev, dt = self.model.device, self.model.dtype
            with torch.no_grad():
                links = torch.as_tensor(entity[idx], device=dev)
                rows = torch.arange(idx.size, device=dev)
                ends = []
                for q in (lo_q[idx], hi_q[idx]):
                    rot, trans = self.model.link_frames(torch.as_tensor(q, device=dev, dtype=dt))
                    ends.append((self._hull[links] @ rot[rows, links].transpose(1, 2)) + trans[rows, links][:, None])
                chord = (ends[1] - ends[0]).norm(dim=-1).amax(dim=1).cpu().double().numpy()
            curve = step[idx].sum(axis=1) ** 2 * self._reach[entity[idx]] / 4  # 2 x |p''|max / 8
            out[idx] = np.minimum(out[idx], chord + curve + 1e-6)  # 1e-6: float32 FK
        return out

    def _sphere_level(self, q: np.ndarray, kind: np.ndarray, entity: np.ndarray) -> np.ndarray:
        """The best bound without FCL at configurations q [n, dof], one item each."""
        dev, dt = self.model.device, self.model.dtype
        out = np.full(len(q), -np.inf)
        with torch.no_grad():
            qt = torch.as_tensor(q, device=dev, dtype=dt)
            env, pair = self._cheap_bounds(qt)
            rows = np.arange(len(q))
            e, p = kind == 0, kind == 1
            out[e] = env[rows[e], entity[e]].cpu().double().numpy()
            if p.any():
                out[p] = pair[rows[p], entity[p]].cpu().double().numpy()
            if self.has_env and e.any():
                idx = np.nonzero(e)[0]
                spheres = self._sphere_env_bounds(qt[idx], torch.as_tensor(entity[idx], device=dev))
                out[idx] = np.maximum(out[idx], spheres.cpu().double().numpy())
        return out

    def _exact_ends(self, lo_q, hi_q, kind, entity, lb0, lb1, result, owner, seg_end, mark):
        """Exact distances at both ends of every item (once, when the exact level starts)."""
        both = np.concatenate([lo_q, hi_q])
        values, touching = self._exact_bound(both, np.concatenate([kind, kind]), np.concatenate([entity, entity]))
        result.n_exact_distances += len(both)
        n = len(lo_q)
        hit = touching[:n] | touching[n:]
        mark(owner[hit], seg_end[hit], BETWEEN_WAYPOINTS)
        return np.maximum(lb0, values[:n]), np.maximum(lb1, values[n:])

    # ---- the proof -----------------------------------------------------------------------------------
    def certify(self, q_waypoints: np.ndarray, path_index: np.ndarray, n_paths: int) -> CertifyResult:
        """Paths free at their waypoints (q_waypoints [W, dof] in path order, path_index [W]) -> their proof."""
        started = time.perf_counter()
        dev, dt = self.model.device, self.model.dtype
        code = np.full(n_paths, PROVEN, dtype=np.uint8)
        first = np.full(n_paths, -1, dtype=np.int64)
        q_all = torch.as_tensor(np.asarray(q_waypoints), device=dev, dtype=dt)
        path_index = np.asarray(path_index)
        seg = np.nonzero(path_index[1:] == path_index[:-1])[0]  # segment s: waypoints seg[s] -> seg[s] + 1
        result = CertifyResult(code, first, n_segments=int(seg.size))
        if seg.size == 0:
            result.seconds = time.perf_counter() - started
            return result
        starts = np.concatenate([[0], np.nonzero(np.diff(path_index))[0] + 1])
        start_of = np.zeros(n_paths, dtype=np.int64)
        start_of[path_index[starts]] = starts
        with torch.no_grad():
            env_lb, pair_lb = self._cheap_bounds(q_all)  # [W, L], [W, P]
            dq = (q_all[seg + 1] - q_all[seg]).abs()  # [S, dof]
            delta = dq @ self.R.T  # [S, L]
            m2 = 2 * self.margin
            env_open = env_lb[seg] + env_lb[seg + 1] <= delta + m2 if self.has_env else \
                torch.zeros_like(delta, dtype=torch.bool)
            pair_delta = dq @ torch.as_tensor(self.R_pair, device=dev, dtype=dt).T  # [S, P]
            pair_open = pair_lb[seg] + pair_lb[seg + 1] <= pair_delta + m2
        # The refinement items: (segment, kind, entity) with the bounds at the two ends.
        s_env, l_env = (x.cpu().numpy() for x in torch.nonzero(env_open, as_tuple=True))
        s_pair, p_pair = (x.cpu().numpy() for x in torch.nonzero(pair_open, as_tuple=True))
        item_seg = seg[np.concatenate([s_env, s_pair])]  # each item's segment start waypoint
        kind = np.concatenate([np.zeros(len(s_env), np.int64), np.ones(len(s_pair), np.int64)])
        entity = np.concatenate([l_env, p_pair])
        lo_q = q_all[item_seg].cpu().double().numpy() if item_seg.size else np.zeros((0, q_all.shape[1]))
        hi_q = q_all[item_seg + 1].cpu().double().numpy() if item_seg.size else lo_q
        take = lambda bounds, rows, cols: bounds[rows, cols].cpu().double().numpy()  # noqa: E731
        lb0 = np.concatenate([take(env_lb, seg[s_env], l_env), take(pair_lb, seg[s_pair], p_pair)]) if item_seg.size \
            else np.zeros(0)
        lb1 = np.concatenate([take(env_lb, seg[s_env] + 1, l_env), take(pair_lb, seg[s_pair] + 1, p_pair)]) \
            if item_seg.size else np.zeros(0)
        R = self.R.cpu().double().numpy()
        owner = path_index[item_seg]
        seg_end = item_seg + 1 - start_of[owner]  # the segment's end waypoint, index within its path
        if self.fast is not None and self.has_env and (kind == 0).any():  # the links' own spheres at both ends
            e = np.nonzero(kind == 0)[0]
            with torch.no_grad():
                links = torch.as_tensor(entity[e], device=dev)
                for ends, bounds in ((lo_q, lb0), (hi_q, lb1)):
                    spheres = self._sphere_env_bounds(torch.as_tensor(ends[e], device=dev, dtype=dt), links)
                    bounds[e] = np.maximum(bounds[e], spheres.cpu().double().numpy())

        def mark(paths, ends, what):
            for path, end in zip(paths, ends):
                if what == BETWEEN_WAYPOINTS or code[path] == PROVEN:
                    code[path] = what
                first[path] = end if first[path] < 0 else min(first[path], end)

        depth = 0
        exact_done = np.zeros(len(kind), dtype=bool)  # the item's end bounds are exact distances
        while kind.size:
            motion = self._motion(lo_q, hi_q, R, kind, entity)
            # an entity that does not move along the sub-segment is as the discrete check found it: free
            proven = (lb0 + lb1 > motion + 2 * self.margin) | (motion == 0)
            need = ~proven & ~exact_done & (code[owner] != BETWEEN_WAYPOINTS)
            if need.any() and (self.fast is None or depth >= self.params.sphere_depth):
                idx = np.nonzero(need)[0]
                new0, new1 = self._exact_ends(lo_q[idx], hi_q[idx], kind[idx], entity[idx], lb0[idx], lb1[idx],
                                              result, owner[idx], seg_end[idx], mark)
                lb0[idx], lb1[idx], exact_done[idx] = new0, new1, True
                proven[idx] = (new0 + new1 > motion[idx] + 2 * self.margin)
            keep = ~proven & (code[owner] != BETWEEN_WAYPOINTS)
            if not keep.any():
                break
            lo_q, hi_q, lb0, lb1, exact_done = lo_q[keep], hi_q[keep], lb0[keep], lb1[keep], exact_done[keep]
            kind, entity, owner, seg_end = kind[keep], entity[keep], owner[keep], seg_end[keep]
            if depth >= self.params.max_depth:
                mark(owner, seg_end, UNPROVEN)
                break
            mid = (lo_q + hi_q) / 2  # bisect: the midpoint's bound, then both halves
            result.n_bisections += len(mid)
            lbm, touching = np.empty(len(mid)), np.zeros(len(mid), dtype=bool)
            if exact_done.any():
                lbm[exact_done], touching[exact_done] = self._exact_bound(mid[exact_done], kind[exact_done],
                                                                          entity[exact_done])
                result.n_exact_distances += int(exact_done.sum())
                mark(owner[touching], seg_end[touching], BETWEEN_WAYPOINTS)
            if (~exact_done).any():
                lbm[~exact_done] = self._sphere_level(mid[~exact_done], kind[~exact_done], entity[~exact_done])
            live = ~touching & (code[owner] != BETWEEN_WAYPOINTS)
            lo_q, hi_q = np.concatenate([lo_q[live], mid[live]]), np.concatenate([mid[live], hi_q[live]])
            lb0, lb1 = np.concatenate([lb0[live], lbm[live]]), np.concatenate([lbm[live], lb1[live]])
            kind, entity, owner, seg_end, exact_done = (
                np.concatenate([x[live], x[live]]) for x in (kind, entity, owner, seg_end, exact_done))
            depth += 1
        result.counts = {"proven": int((code == PROVEN).sum()), "between_waypoints": int((code == BETWEEN_WAYPOINTS).sum()),
                         "unproven": int((code == UNPROVEN).sum())}
        result.seconds = time.perf_counter() - started
        return result
