"""Labels proven along the whole path: conservative advancement between the snap planner's waypoints.

The discrete check tests the robot at waypoints at most `max_joint_step` apart per joint; between two of
them the hand can move several centimetres. This module proves, for paths found free at their
waypoints, that no configuration on any segment touches the environment or a checked self pair.

Motion bound. Along a straight joint-space segment with steps dq, a point p of link l moves by at most
    delta_l = sum_j |dq_j| R[l, j],   R[l, j] >= |p - o_j| for every configuration,
with o_j joint j's origin (its velocity is sum_j dq_j axis_j x (p - o_j)). R[l, j] is the chain of
joint-origin distances from joint j to link l's joint plus the farthest hull vertex from that joint:
constants of the URDF (motion_bounds). Tighter where the ends are known: within t of the start, a point is
at most t |p1 - p0| plus the curve's distance from its chord (<= |p''| / 8, |p''| <= (sum |dq|)^2 max R: each
second partial d2p / dq_j dq_k is w_j x (w_k x (p - o_k)) for j <= k, at most R)
away, and the largest |p1 - p0| over a hull is at one of its vertices.

Clearance. With lower bounds c0, c1 of the distance between a link and the environment (or between the
two links of a pair) at the segment's ends, the distance at any point of the segment is at least
max(c0 - t delta, c1 - (1 - t) delta) >= (c0 + c1 - delta) / 2, so the segment is free when
c0 + c1 > delta + 2 margin. For a pair, delta is the distal link's motion relative to the proximal one:
the same sums over the joints between the two links only, and the chord in the proximal link's frame.
Lower bounds, cheapest first: the link's bounding sphere against the distance field, the pair's bounding
spheres and joint-space tables (FastCollisionChecker); the link's own spheres; then exact distances (FCL:
a link's surface against the environment's triangles, and between two links their hulls' support gap along
GJK's witness direction, geometry.hull_pair_distances; GJK's own Convex distance can exceed the true one, by
centimetres between two hulls, and is no bound), first at a few anchor waypoints per path and item, carried
to the item's other waypoints by d(w) >= d(a) - max_v |T_w v - T_a v| (the distance between two sets
changes by at most the largest
displacement of a point; over a convex hull that is at a vertex), then at the ends still unproven.
A segment not proven is bisected, its halves tested with half the motion; after `sphere_depth` levels
the exact distances take over, up to `max_depth` levels. A configuration found touching on the way
marks the path in collision between two waypoints; a segment still unproven at `max_depth` marks it
unproven. Either way the snap planner labels it a path collision: "reachable" holds in continuous time.

A link that starts outside every closed mesh (the discrete check tests containment at the waypoints) and
keeps a positive distance to every surface along a segment cannot enter one, so surface distances suffice:
a segment is proven only as a chain of sub-segments from its free waypoints, along which the surfaces'
distance stays positive. Where a link's box overlaps an object's, the solids are tested first, so that an
object wholly inside the link at a configuration on the way counts as touching there (BETWEEN_WAYPOINTS);
a link wholly inside a closed object there is not seen so, and its segment ends UNPROVEN instead: the same
label.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import fcl
import numpy as np
import torch

from components.collision.geometry import collide, fcl_transform, hull_pair_distances

PROVEN, BETWEEN_WAYPOINTS, UNPROVEN = 1, 2, 3  # the plan_check artifact's `continuous` codes (0: not a free path)


@dataclass(frozen=True)
class ContinuousParams:
    sphere_depth: int = 0  # bisection levels that use the sphere bounds only (then exact distances)
    max_depth: int = 8  # bisection levels in all: 2^8 sub-segments of a waypoint step before "unproven"
    transfer_rounds: int = 4  # anchor rounds: exact distances at a few waypoints carried to the others by the chord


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
    poses = exact.start_link_poses()  # [L, 4, 4]
    origins = np.stack(model.start_joint_origins())  # [dof, 3] world, at q_start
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
        proximal, distal = np.zeros(len(pairs), np.int64), np.zeros(len(pairs), np.int64)
        for p, (a, b) in enumerate(pairs):
            if attach[a] > attach[b]:
                a, b = b, a
            proximal[p], distal[p] = a, b
            moving = np.arange(bounds.shape[1])
            moving = (moving > attach[a]) & (moving <= attach[b])
            pair_bounds[p, moving] = bounds[b, moving]
        self.R_pair = pair_bounds  # [P, dof]
        self._proximal, self._distal = proximal, distal  # [P] link indices: the pair's frame and its mover
        # Hull vertices per link, for the chord: the largest displacement of any hull point between two
        # configurations is at a vertex (|T1 v - T0 v| is convex in v).
        # Per link [10, V_l] float64: x^2, y^2, z^2, 2xy, 2xz, 2yz, 2x, 2y, 2z, 1 of each hull vertex.
        self._hull_monomials = []
        for g in self.exact.geometry:
            x, y, z = np.asarray(g.hull.vertices, np.float64).T
            rows = [x * x, y * y, z * z, 2 * x * y, 2 * x * z, 2 * y * z, 2 * x, 2 * y, 2 * z, np.ones_like(x)]
            self._hull_monomials.append(torch.as_tensor(np.stack(rows), device=self.model.device))
        self._reach = bounds.max(axis=1)  # [L] the largest R[l, j]
        self._pair_reach = pair_bounds.max(axis=1) if len(pairs) else np.zeros(0)  # [P] the largest R_pair[p, j]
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

    def _sphere_env_bounds(self, r: torch.Tensor, t: torch.Tensor, links: torch.Tensor) -> torch.Tensor:
        """Link spheres against the distance field: the links' world poses r [n, 3, 3], t [n, 3], links [n]
        -> [n] lower bounds."""
        fast = self.fast
        world = (r @ fast._centers[links].transpose(1, 2)).transpose(1, 2) + t[:, None]  # [n, S, 3]
        return (fast.field.lower_bound(world) - fast._radii[links]).amin(dim=1)

    def _item_poses(self, rot: torch.Tensor, trans: torch.Tensor, rows: np.ndarray, kind: np.ndarray,
                    entity: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """The pose each item's motion is measured in, from link frames rot [W, L, 3, 3], trans [W, L, 3]
        at the items' configurations rows [n]: a link against the environment, its world pose; a self pair,
        its distal link's pose in its proximal link's frame (the pair's distance depends on that alone).
        -> [n, 3, 3], [n, 3]."""
        dev = rot.device
        rows = torch.as_tensor(rows, device=dev)
        moving = self._moving_link(kind, entity)
        r, t = rot[rows, moving], trans[rows, moving]
        p = np.nonzero(kind == 1)[0]
        if p.size:
            pt = torch.as_tensor(p, device=dev)
            frame = torch.as_tensor(self._proximal[entity[p]], device=dev)
            r_a, t_a = rot[rows[pt], frame], trans[rows[pt], frame]
            r[pt], t[pt] = r_a.transpose(1, 2) @ r[pt], ((t[pt] - t_a)[:, None] @ r_a)[:, 0]  # R_a^T R_b, R_a^T (t_b - t_a)
        return r, t

    def _moving_link(self, kind: np.ndarray, entity: np.ndarray) -> torch.Tensor:
        """[n] the link whose hull moves in each item's pose: the link itself, or a pair's distal link."""
        moving = entity.copy()
        p = kind == 1
        moving[p] = self._distal[entity[p]]
        return torch.as_tensor(moving, device=self.model.device)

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
        for i in np.nonzero(kind_u == 0)[0]:  # links against the environment
            link = int(entity_u[i])
            geometry = exact.geometry[link]
            transform = fcl_transform(poses[i, link])
            surface, solid = geometry.bvh_object, geometry.fcl_object
            surface.setTransform(transform)
            solid.setTransform(transform)
            best = np.inf
            for e in order[i]:
                if gaps[i, e] >= best:
                    break
                env = exact.env_objects[e]
                # boxes that overlap: the solids may meet, one inside the other too, which the surfaces'
                # distance would not see
                if gaps[i, e] <= 0 and collide(solid, env, exact.request):
                    touching[i] = True
                    break
                # the surfaces' distance (exact triangle distances; GJK's Convex one can run over it)
                d = fcl.distance(surface, env, request, fcl.DistanceResult())
                if d <= 0 and collide(solid, env, exact.request):
                    touching[i] = True
                    break
                best = min(best, d)
            out[i] = -1.0 if touching[i] else max(best, 0.0)
        pairs = np.nonzero(kind_u == 1)[0]
        if pairs.size:  # lower bounds (GJK's own Convex distance can exceed the true one), all pairs at once
            a, b = self.pair_a[entity_u[pairs]], self.pair_b[entity_u[pairs]]
            best = hull_pair_distances(exact.geometry, a, b, poses[pairs, a], poses[pairs, b])
            for k in np.nonzero(best <= 0)[0]:
                i, ga, gb = pairs[k], exact.geometry[a[k]], exact.geometry[b[k]]
                ga.fcl_object.setTransform(fcl_transform(poses[i, a[k]]))
                gb.fcl_object.setTransform(fcl_transform(poses[i, b[k]]))
                touching[i] = collide(ga.fcl_object, gb.fcl_object, exact.request)
            out[pairs] = np.where(touching[pairs], -1.0, np.maximum(best, 0.0))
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

    def _motion(self, lo_q: np.ndarray, hi_q: np.ndarray, R: np.ndarray, kind: np.ndarray, entity: np.ndarray,
                poses0: tuple[torch.Tensor, torch.Tensor], poses1: tuple[torch.Tensor, torch.Tensor]) -> np.ndarray:
        """How far the items' links (or a pair's distal link relative to its proximal one) move along
        sub-segments lo_q -> hi_q [n, dof]: the linear bound sum_j |dq_j| R[l, j], or the chord bound
        (the largest hull-vertex displacement between the two ends' item poses, poses0 and poses1, plus
        twice the curve's distance from its chord, |p''| / 8 with |p''| <= (sum_j |dq_j|)^2 max_j R[l, j],
        over the joints that move the item), whichever is smaller."""
        step = np.abs(hi_q - lo_q)
        out = np.empty(len(kind))
        e, p = kind == 0, kind == 1
        out[e] = (step[e] * R[entity[e]]).sum(axis=1)
        out[p] = (step[p] * self.R_pair[entity[p]]).sum(axis=1)
        if len(kind):
            chord = self._chord(kind, entity, poses0, poses1)
            curve = np.empty(len(kind))
            curve[e] = step[e].sum(axis=1) ** 2 * self._reach[entity[e]] / 4  # 2 x |p''|max / 8
            if p.any():
                moved = self.R_pair[entity[p]] > 0  # the joints between the pair's links
                curve[p] = (step[p] * moved).sum(axis=1) ** 2 * self._pair_reach[entity[p]] / 4
            out = np.minimum(out, chord + curve)
        return out

    def _sphere_level(self, q: np.ndarray, kind: np.ndarray, entity: np.ndarray,
                      poses: tuple[torch.Tensor, torch.Tensor]) -> np.ndarray:
        """The best bound without FCL at configurations q [n, dof], one item each (poses: _item_poses there)."""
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
                it = torch.as_tensor(idx, device=dev)
                spheres = self._sphere_env_bounds(poses[0][it], poses[1][it], torch.as_tensor(entity[idx], device=dev))
                out[idx] = np.maximum(out[idx], spheres.cpu().double().numpy())
        return out

    def _chord(self, kind: np.ndarray, entity: np.ndarray, a: tuple[torch.Tensor, torch.Tensor],
               b: tuple[torch.Tensor, torch.Tensor]) -> np.ndarray:
        """[n] the largest displacement of the items' moving hulls between item poses a and b (at a vertex:
        |T_b v - T_a v| is convex in v), plus float32 FK's error. |dR v + dt|^2 is a quadratic form in v:
        its 10 coefficients per item against each link's vertex monomials, one float64 GEMM per link."""
        moving = self._moving_link(kind, entity).cpu().numpy()
        out = np.empty(len(kind))
        with torch.no_grad():
            dr = (b[0] - a[0]).double()  # [n, 3, 3]
            dt_ = (b[1] - a[1]).double()  # [n, 3]
            m = dr.transpose(1, 2) @ dr  # dR^T dR
            c = (dt_[:, None] @ dr)[:, 0]  # dR^T dt
            coef = torch.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2], m[:, 0, 1], m[:, 0, 2], m[:, 1, 2],
                                c[:, 0], c[:, 1], c[:, 2], (dt_ * dt_).sum(dim=1)], dim=1)  # [n, 10]
            for link in np.unique(moving):
                rows = np.nonzero(moving == link)[0]
                square = coef[torch.as_tensor(rows, device=coef.device)] @ self._hull_monomials[link]  # [k, V_l]
                out[rows] = square.amax(dim=1).clamp_min(0.0).sqrt().cpu().numpy()
        return out + 1e-6

    def _transfer_ends(self, todo, ends, kind, entity, owner, seg_end, lb0, lb1, motion, poses, frames, q_all,
                       result, mark) -> tuple[np.ndarray, np.ndarray]:
        """Exact distances at a few anchor waypoints per (path, kind, entity), carried to the group's other
        segment ends by d(w) >= d(a) - chord(a, w) (the set distance changes by at most the largest
        displacement of a hull point between the two configurations): items todo [k] with end waypoints
        ends [n, 2]; lb0, lb1 raised in place. One anchor per group and round, the median waypoint of the
        group's ends still not exact. -> (the items of todo still unproven, [n, 2] ends now exact)."""
        exact_end = np.zeros(ends.shape, dtype=bool)
        n_ent = max(len(self.exact.links), len(self.pair_a)) + 1
        group_of = (owner * 2 + kind) * n_ent + entity  # [n] each item's (path, kind, entity) as one key
        for _ in range(self.params.transfer_rounds):
            if not todo.size:
                break
            # the ends still not exact, grouped by (path, kind, entity), ordered by waypoint
            item = np.repeat(todo, 2)
            side = np.tile([0, 1], todo.size)
            open_end = ~exact_end[item, side]
            item, side = item[open_end], side[open_end]
            if not item.size:
                break  # every end exact already: the bisection's turn
            group = group_of[item]
            w = ends[item, side]
            order = np.lexsort((w, group))
            g_unique, first, count = np.unique(group[order], return_index=True, return_counts=True)
            pick = order[first + count // 2]  # the median open end of each group
            a_item, a_w = item[pick], w[pick]
            values, touching = self._exact_bound(q_all[a_w], kind[a_item], entity[a_item])
            result.n_exact_distances += len(a_w)
            # every todo item of an anchored group: its ends' bounds from the anchor
            t_group = group_of[todo]
            slot = np.searchsorted(g_unique, t_group)
            slot = np.minimum(slot, len(g_unique) - 1)
            hit = g_unique[slot] == t_group
            rows, a = todo[hit], slot[hit]
            anchor = self._item_poses(frames[0], frames[1], a_w[a], kind[rows], entity[rows])
            rt = torch.as_tensor(rows, device=self.model.device)
            for s_, lb in ((0, lb0), (1, lb1)):
                at_anchor = ends[rows, s_] == a_w[a]
                chord = self._chord(kind[rows], entity[rows], anchor, (poses[s_][0][rt], poses[s_][1][rt]))
                chord[at_anchor] = 0.0
                lb[rows] = np.maximum(lb[rows], np.where(touching[a], -1.0, values[a] - chord))
                exact_end[rows[at_anchor], s_] = True
                touched = at_anchor & touching[a]
                mark(owner[rows[touched]], seg_end[rows[touched]], BETWEEN_WAYPOINTS)
            # items of a path found touching stay: the exact ends after the rounds then see every touching
            # waypoint of it, so that its first segment is the first touching one (as without anchors)
            todo = todo[lb0[todo] + lb1[todo] <= motion[todo] + 2 * self.margin]
        return todo, exact_end

    def _exact_ends(self, lo_q, hi_q, kind, entity, lb0, lb1, result, owner, seg_end, mark, known=None):
        """Exact distances at both ends of every item (once, when the exact level starts); known [n, 2]:
        ends whose bound is an exact distance already (an anchor's), not computed again."""
        n = len(lo_q)
        todo = ~known if known is not None else np.ones((n, 2), dtype=bool)
        both = np.concatenate([lo_q[todo[:, 0]], hi_q[todo[:, 1]]])
        rows = np.concatenate([np.nonzero(todo[:, 0])[0], np.nonzero(todo[:, 1])[0]])
        values, touching = self._exact_bound(both, kind[rows], entity[rows])
        result.n_exact_distances += len(both)
        k0 = int(todo[:, 0].sum())
        new0, new1 = lb0.copy(), lb1.copy()
        new0[rows[:k0]] = np.maximum(lb0[rows[:k0]], values[:k0])
        new1[rows[k0:]] = np.maximum(lb1[rows[k0:]], values[k0:])
        hit = np.zeros(n, dtype=bool)
        hit[rows[touching]] = True
        mark(owner[hit], seg_end[hit], BETWEEN_WAYPOINTS)
        return new0, new1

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
        q_all_np = q_all.cpu().double().numpy()  # [W, dof]: the items' ends and the anchors read it
        lo_q, hi_q = q_all_np[item_seg], q_all_np[item_seg + 1]
        take = lambda bounds, rows, cols: bounds[rows, cols].cpu().double().numpy()  # noqa: E731
        lb0 = np.concatenate([take(env_lb, seg[s_env], l_env), take(pair_lb, seg[s_pair], p_pair)]) if item_seg.size \
            else np.zeros(0)
        lb1 = np.concatenate([take(env_lb, seg[s_env] + 1, l_env), take(pair_lb, seg[s_pair] + 1, p_pair)]) \
            if item_seg.size else np.zeros(0)
        R = self.R.cpu().double().numpy()
        owner = path_index[item_seg]
        seg_end = item_seg + 1 - start_of[owner]  # the segment's end waypoint, index within its path
        ends_w = np.stack([item_seg, item_seg + 1], axis=1)  # [n, 2] each item's end waypoints
        with torch.no_grad():  # every waypoint's link frames once; each item's pose at its two ends from them
            rot_w, trans_w = self.model.link_frames(q_all)  # [W, L, 3, 3], [W, L, 3]
            pose0 = self._item_poses(rot_w, trans_w, item_seg, kind, entity)
            pose1 = self._item_poses(rot_w, trans_w, item_seg + 1, kind, entity)
        if self.fast is not None and self.has_env and (kind == 0).any():  # the links' own spheres at both ends
            e = np.nonzero(kind == 0)[0]
            with torch.no_grad():
                links, et = torch.as_tensor(entity[e], device=dev), torch.as_tensor(e, device=dev)
                for (r, t), bounds in ((pose0, lb0), (pose1, lb1)):
                    spheres = self._sphere_env_bounds(r[et], t[et], links)
                    bounds[e] = np.maximum(bounds[e], spheres.cpu().double().numpy())

        def mark(paths, ends, what):
            for path, end in zip(paths, ends):
                if what == BETWEEN_WAYPOINTS or code[path] == PROVEN:
                    code[path] = what
                first[path] = end if first[path] < 0 else min(first[path], end)

        depth = 0
        exact_done = np.zeros(len(kind), dtype=bool)  # the item's end bounds are exact distances
        while kind.size:
            motion = self._motion(lo_q, hi_q, R, kind, entity, pose0, pose1)
            # an entity that does not move along the sub-segment is as the discrete check found it: free
            proven = (lb0 + lb1 > motion + 2 * self.margin) | (motion == 0)
            need = ~proven & ~exact_done & (code[owner] != BETWEEN_WAYPOINTS)
            if need.any() and (self.fast is None or depth >= self.params.sphere_depth):
                idx = np.nonzero(need)[0]
                known = None
                if depth == 0 and self.params.transfer_rounds:  # the ends are waypoints: anchors first
                    still, exact_end = self._transfer_ends(idx, ends_w, kind, entity, owner, seg_end, lb0, lb1, motion,
                                                           (pose0, pose1), (rot_w, trans_w), q_all_np, result, mark)
                    proven[idx] = lb0[idx] + lb1[idx] > motion[idx] + 2 * self.margin
                    idx, known = still, exact_end[still]
                new0, new1 = self._exact_ends(lo_q[idx], hi_q[idx], kind[idx], entity[idx], lb0[idx], lb1[idx],
                                              result, owner[idx], seg_end[idx], mark, known)
                lb0[idx], lb1[idx], exact_done[idx] = new0, new1, True
                proven[idx] = (new0 + new1 > motion[idx] + 2 * self.margin)
            keep = ~proven & (code[owner] != BETWEEN_WAYPOINTS)
            if not keep.any():
                break
            lo_q, hi_q, lb0, lb1, exact_done = lo_q[keep], hi_q[keep], lb0[keep], lb1[keep], exact_done[keep]
            kind, entity, owner, seg_end = kind[keep], entity[keep], owner[keep], seg_end[keep]
            kt = torch.as_tensor(np.nonzero(keep)[0], device=dev)
            pose0, pose1 = (pose0[0][kt], pose0[1][kt]), (pose1[0][kt], pose1[1][kt])
            if depth >= self.params.max_depth:
                mark(owner, seg_end, UNPROVEN)
                break
            mid = (lo_q + hi_q) / 2  # bisect: the midpoint's bound, then both halves
            result.n_bisections += len(mid)
            with torch.no_grad():
                rot_m, trans_m = self.model.link_frames(torch.as_tensor(mid, device=dev, dtype=dt))
                pose_m = self._item_poses(rot_m, trans_m, np.arange(len(mid)), kind, entity)
            lbm, touching = np.empty(len(mid)), np.zeros(len(mid), dtype=bool)
            if exact_done.any():
                lbm[exact_done], touching[exact_done] = self._exact_bound(mid[exact_done], kind[exact_done],
                                                                          entity[exact_done])
                result.n_exact_distances += int(exact_done.sum())
                mark(owner[touching], seg_end[touching], BETWEEN_WAYPOINTS)
            if (~exact_done).any():
                sph = torch.as_tensor(np.nonzero(~exact_done)[0], device=dev)
                lbm[~exact_done] = self._sphere_level(mid[~exact_done], kind[~exact_done], entity[~exact_done],
                                                      (pose_m[0][sph], pose_m[1][sph]))
            live = ~touching & (code[owner] != BETWEEN_WAYPOINTS)
            lo_q, hi_q = np.concatenate([lo_q[live], mid[live]]), np.concatenate([mid[live], hi_q[live]])
            lb0, lb1 = np.concatenate([lb0[live], lbm[live]]), np.concatenate([lbm[live], lb1[live]])
            lt = torch.as_tensor(np.nonzero(live)[0], device=dev)
            pose0, pose1 = (tuple(torch.cat([pose0[i][lt], pose_m[i][lt]]) for i in range(2)),
                            tuple(torch.cat([pose_m[i][lt], pose1[i][lt]]) for i in range(2)))
            kind, entity, owner, seg_end, exact_done = (
                np.concatenate([x[live], x[live]]) for x in (kind, entity, owner, seg_end, exact_done))
            depth += 1
        result.counts = {"proven": int((code == PROVEN).sum()), "between_waypoints": int((code == BETWEEN_WAYPOINTS).sum()),
                         "unproven": int((code == UNPROVEN).sum())}
        result.seconds = time.perf_counter() - started
        return result
