"""collision=fast: a sphere / distance-field broad phase that proves most configurations free, in front
of the exact FCL checker (RobotCollisionChecker, the reference) for everything it cannot clear.

Labels equal the exact checker's by construction:
- each link's spheres cover its convex hull (spheres.py), the solid FCL tests, and the distance field
  is a lower bound of the signed distance to the environment (sdf.py); so when every sphere of a link
  has lower_bound(centre) > radius + margin, the hull touches no environment triangle and lies inside
  no closed mesh, and FCL (plus the containment probe) would find nothing for it;
- a self pair is cleared when every sphere of one link is farther than the sum of radii + margin
  from every sphere of the other;
- everything not cleared goes to the exact narrow phase, waypoint by waypoint in path order, with the
  exact checker's own FK, AABB filter and containment probe: the first colliding waypoint is the
  exact one, since every waypoint before it is either cleared (free) or checked exactly.
Two broad-phase levels: one sphere around each link (its spheres' bound), then the link's spheres.
`margin` (1e-4 m) absorbs float32 FK differences (~1e-6 m) between the two FK implementations.

Device-agnostic torch: FK, sphere centres and distance lookups run on model.device; FCL on the CPU.
"""
from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass

import numpy as np
import torch
import trimesh

from components.collision.checker import CheckStats, PathBatch, PerThreadStats, RobotCollisionChecker
from components.collision.geometry import hull_pair_distances
from components.collision.sdf import SceneDistanceField, SDFParams
from components.collision.spheres import fit_link_spheres, link_fit_params
from components.disk_cache import load_arrays, store_arrays
from components.collision.fast_params import FastParams  # noqa: F401  (re-exported)
from components.robot.model import RobotModel
from components.resources import RESOURCES

_PAD_RADIUS = -1e3  # padding spheres: always clear
_TABLES = RESOURCES.memo("pair-tables")  # joint-space self-pair tables, per robot and parameters (and on disk)
_TABLE_TENSORS = RESOURCES.memo("pair-table-tensors", 8)  # the tables on the model's device, per robot and parameters
_TABLE_KIND = "pair-tables-v2"  # v2: lower bounds (geometry.hull_pair_distances), not GJK's Convex distances


@dataclass
class FastStats(CheckStats):
    """CheckStats plus what the broad phase cleared."""

    broad_phase_rows: int = 0  # configurations seen by the sphere broad phase
    exact_rows: int = 0  # configurations that reached the exact checker
    sphere_seconds: float = 0.0


def fit_link(geometry, params: FastParams):
    """One link's spheres (LinkSpheres) under params: its protrusion and grid as link_fit_params sets them for the
    link's hull (geometry: a LinkGeometry)."""
    protrusion, spacing = link_fit_params(geometry.hull, params.protrusion, params.protrusion_fraction,
                                          params.sphere_spacing)
    return fit_link_spheres(geometry.hull, protrusion, spacing, max_spheres=256)


class FastCollisionChecker:
    """Same public API as RobotCollisionChecker (gripper_in_collision, first_collisions,
    path_first_collision, in_collision) with identical results."""

    stats = PerThreadStats()
    stats_type = FastStats

    def __init__(self, model: RobotModel, environment_meshes: list[trimesh.Trimesh], params: FastParams | None = None,
                 exact: RobotCollisionChecker | None = None):
        self.params = params or FastParams()
        self.model = model
        self.exact = exact or RobotCollisionChecker(model, environment_meshes)
        self.links = self.exact.links
        device, dtype = model.device, model.dtype
        fits = [fit_link(geometry, self.params) for geometry in self.exact.geometry]
        self.spheres = dict(zip(self.links, fits))
        n_links, s_max = len(self.links), max(len(f.radii) for f in fits)
        centers = np.zeros((n_links, s_max, 3))
        radii = np.full((n_links, s_max), _PAD_RADIUS)
        for i, f in enumerate(fits):
            centers[i, : len(f.radii)] = f.centers
            radii[i, : len(f.radii)] = f.radii
            centers[i, len(f.radii):] = f.bound_center
        self._centers = torch.as_tensor(centers, device=device, dtype=dtype)  # [L, S, 3] link frame
        self._radii = torch.as_tensor(radii, device=device, dtype=dtype)  # [L, S]
        self._bound_center = torch.as_tensor(np.stack([f.bound_center for f in fits]), device=device, dtype=dtype)  # [L, 3]
        self._bound_radius = torch.as_tensor([f.bound_radius for f in fits], device=device, dtype=dtype)  # [L]
        # Five link-fixed points per link give the cheap levels for every configuration with one GEMM-based
        # FK call: the spheres' bound centre, the oriented box's centre and its three half-axis ends.
        probes = {}
        for link, f, g in zip(self.links, fits, self.exact.geometry):
            box_r, box_t, half = g.link_from_box[:3, :3], g.link_from_box[:3, 3], g.box_half_extents
            probes[link] = np.stack([f.bound_center, box_t] + [box_t + half[j] * box_r[:, j] for j in range(3)])
        groups = model.attachment_points(probes)
        self._probe_groups = [(joint, points) for joint, points, _ in groups]
        names = [name for _, _, ns in groups for name in ns]
        order = np.zeros((n_links, 5), dtype=np.int64)
        seen = {link: 0 for link in self.links}
        for column, name in enumerate(names):
            order[self.links.index(name), seen[name]] = column
            seen[name] += 1
        order = order.reshape(-1)
        self._probe_order = None if np.array_equal(order, np.arange(order.size)) else torch.as_tensor(order, device=device)
        self.field = SceneDistanceField.from_meshes(
            self.exact.environment, SDFParams(self.params.sdf_spacing, self.params.sdf_pad, self.params.sdf_band,
                                              self.params.sample_edge), device=device,
            frames=self.exact.env_frames)
        # Each hull as a 26-DOP (support planes along the 26 directions of {-1, 0, 1}^3): the DOP contains
        # the hull, so max_k (n_k . x - h_k) is a lower bound of the signed distance from x to the hull.
        directions = np.array([d for d in np.ndindex(3, 3, 3) if d != (1, 1, 1)], dtype=np.float64) - 1
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        support = np.stack([(np.asarray(g.hull.vertices) @ directions.T).max(axis=0) for g in self.exact.geometry])
        self._dop_n = torch.as_tensor(directions.T, device=device, dtype=dtype)  # [3, 26]
        self._dop_h = torch.as_tensor(support, device=device, dtype=dtype)  # [L, 26]
        pairs = self.exact.self_pair_ids
        self._pair_a = torch.as_tensor([a for a, _ in pairs], device=device, dtype=torch.long)
        self._pair_b = torch.as_tensor([b for _, b in pairs], device=device, dtype=torch.long)
        self._tables = self._pair_tables() if self.params.pair_table_step > 0 else []
        gripper = self.exact.gripper_ids
        self._gripper_ids = torch.as_tensor(gripper, device=device, dtype=torch.long)
        tcp_from = self.exact.tcp_from_gripper_link  # [G, 4, 4]
        self._tcp_from_r = torch.as_tensor(tcp_from[:, :3, :3], device=device, dtype=dtype)
        self._tcp_from_t = torch.as_tensor(tcp_from[:, :3, 3], device=device, dtype=dtype)

    # ---- joint-space tables for self pairs whose relative pose depends on one or two joints ---------------
    def _pair_tables(self) -> list[tuple]:
        """_build_pair_tables once per robot, device and parameters in a process (the tensors are read-only:
        every checker of a worker shares them)."""
        model = self.model
        hulls = hashlib.sha256(b"".join(g.hull_vertices.tobytes() for g in self.exact.geometry)).hexdigest()
        key = (model.urdf.sha256, hulls, model.spec.finger_opening, tuple(self.links), tuple(self.exact.self_pair_ids),
               self.params.pair_table_step, model.q_start.cpu().double().numpy().tobytes(), str(model.device),
               str(model.dtype))
        return _TABLE_TENSORS.get_or_build(key, self._build_pair_tables)

    def _build_pair_tables(self) -> list[tuple]:
        """For each checked pair (a, b) whose relative pose depends on at most two arm joints J: a lower bound
        of the hull distance (geometry.hull_pair_distances) on a grid over J's limits, and per joint a bound
        rho_j on how fast any point of the distal hull moves relative to the proximal link per radian. Then at
        any q
            distance(q) >= table(node) - sum_j rho_j |q_j - node_j|
        (the distance between two sets changes at most by the largest point displacement), so a pair whose
        bound exceeds the margin is proven apart without touching its geometry. Cached in memory and on disk."""
        model, exact = self.model, self.exact
        attach = model._link_attach
        poses0 = exact.start_link_poses()  # [L, 4, 4]
        origins = model.start_joint_origins()  # world joint origins at q_start
        tables = []
        for p, (a, b) in enumerate(exact.self_pair_ids):
            if attach[a] > attach[b]:
                a, b = b, a  # a proximal, b distal
            joints = list(range(int(attach[a]) + 1, int(attach[b]) + 1))
            if not 1 <= len(joints) <= 2:
                continue
            hulls = hashlib.sha256(np.asarray(exact.geometry[a].hull.vertices, np.float64).tobytes()
                                   + np.asarray(exact.geometry[b].hull.vertices, np.float64).tobytes()).hexdigest()
            key = (model.urdf.sha256, hulls, model.spec.finger_opening, self.links[a], self.links[b], tuple(joints),
                   self.params.pair_table_step, tuple(np.round(model.q_start.cpu().double().numpy(), 9)))
            if key not in _TABLES:
                stored = load_arrays(_TABLE_KIND, key)
                if stored is not None and set(stored) == {"values", "lows", "steps", "rho"}:
                    _TABLES[key] = (stored["values"], list(stored["lows"]), list(stored["steps"]), list(stored["rho"]))
            if key not in _TABLES:
                hull_b = poses0[b, :3, :3] @ np.asarray(exact.geometry[b].hull.vertices).T
                hull_b = hull_b.T + poses0[b, :3, 3]  # world, at q_start
                reach = float(np.linalg.norm(hull_b - origins[joints[-1]], axis=1).max())
                rho = [reach] if len(joints) == 1 else [float(np.linalg.norm(origins[joints[1]] - origins[joints[0]])) + reach, reach]
                axes = []
                for j in joints:
                    lo, hi = float(model.lower[j]), float(model.upper[j])
                    n = int(np.ceil((hi - lo) / self.params.pair_table_step)) + 1
                    axes.append(np.linspace(lo, hi, n))
                grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(joints))
                q = np.tile(model.q_start.cpu().double().numpy(), (len(grid), 1))
                q[:, joints] = grid
                with torch.no_grad():
                    poses = exact.link_poses(torch.as_tensor(q, device=model.device, dtype=model.dtype))
                # lower bounds (GJK's own Convex distance can exceed the true one: geometry.hull_pair_distances)
                n_nodes = len(grid)
                values = hull_pair_distances(exact.geometry, np.full(n_nodes, a), np.full(n_nodes, b),
                                             np.broadcast_to(np.eye(4), (n_nodes, 4, 4)),
                                             np.linalg.inv(poses[:, a]) @ poses[:, b])
                values = np.maximum(values, 0.0) - 1e-6  # touching or FCL's -1 for overlap: no proof there
                _TABLES[key] = (values.reshape([len(x) for x in axes]), [x[0] for x in axes],
                                [x[1] - x[0] for x in axes], rho)
                store_arrays(_TABLE_KIND, key, dict(zip(("values", "lows", "steps", "rho"),
                                                        (np.asarray(v, np.float64) for v in _TABLES[key]))))
            values, lows, steps, rho = _TABLES[key]
            dev, dt = model.device, model.dtype
            tables.append((p, joints, torch.as_tensor(values.reshape(-1), device=dev, dtype=dt),
                           torch.as_tensor(values.shape, device=dev), torch.as_tensor(lows, device=dev, dtype=dt),
                           torch.as_tensor(steps, device=dev, dtype=dt), torch.as_tensor(rho, device=dev, dtype=dt)))
        return tables

    def _tables_clear(self, q: torch.Tensor) -> torch.Tensor:
        """q [n, dof] -> [n, P] bool: pairs proven apart by their joint-space table (False elsewhere)."""
        out = torch.zeros((q.shape[0], len(self.exact.self_pair_ids)), dtype=torch.bool, device=q.device)
        for p, joints, values, shape, lows, steps, rho in self._tables:
            qj = q[:, joints]  # [n, J]
            index = torch.round((qj - lows) / steps).long()
            index = torch.minimum(index.clamp_min(0), shape - 1)
            node = lows + index.to(q.dtype) * steps
            flat = index[:, 0] if len(joints) == 1 else index[:, 0] * shape[1] + index[:, 1]
            bound = values[flat] - ((qj - node).abs() * rho).sum(dim=1)
            out[:, p] = bound > self.params.margin
        return out

    # ---- the sphere broad phase -------------------------------------------------------------------------
    def _probe(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """q [n, dof] -> bound centres, box centres and box AABB half sizes, each [n, L, 3] (world)."""
        points = self.model.points_on_links(q, self._probe_groups)  # [n, 5 L, 3]
        if self._probe_order is not None:
            points = points.index_select(1, self._probe_order)
        points = points.reshape(q.shape[0], -1, 5, 3)
        centre = points[:, :, 1]
        half = (points[:, :, 2:] - centre[:, :, None]).abs().sum(dim=2)  # |R R_box| h, the OBB's AABB
        return points[:, :, 0], centre, half

    def _env_open(self, bound: torch.Tensor, link_ids: torch.Tensor, frames) -> torch.Tensor:
        """Bound centres [n, K, 3] of links link_ids [K] -> [n, K] bool: not proven free against the
        environment. frames(rows, cols) -> (R [E, 3, 3], t [E, 3]) of those entries' links."""
        margin = self.params.margin
        open_ = self.field.lower_bound(bound) <= self._bound_radius[link_ids] + margin
        rows, cols = torch.nonzero(open_, as_tuple=True)
        if rows.numel():
            links = link_ids[cols]
            rot, trans = frames(rows, cols)
            world = (rot @ self._centers[links].transpose(1, 2)).transpose(1, 2) + trans[:, None]  # [E, S, 3]
            clear = (self.field.lower_bound(world) > self._radii[links] + margin).all(dim=1)
            open_[rows[clear], cols[clear]] = False
        return open_

    def _pairs_cheap(self, bound: torch.Tensor, centre: torch.Tensor, half: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """[n, P] bool: pairs not proven apart by the joint-space tables, the bounding spheres or the
        exact checker's own AABB filter (with the margin)."""
        a, b, margin = self._pair_a, self._pair_b, self.params.margin
        pick = lambda x, i: x.index_select(1, i)  # noqa: E731  (index_select: faster than x[:, i] here)
        gap = pick(bound, a) - pick(bound, b)
        open_ = (gap * gap).sum(-1) <= (self._bound_radius[a] + self._bound_radius[b] + margin) ** 2
        if self._tables:
            open_ &= ~self._tables_clear(q)
        apart = ((pick(centre, a) - pick(centre, b)).abs() > pick(half, a) + pick(half, b) + margin).any(dim=-1)
        return open_ & ~apart

    def _pairs_open(self, open_: torch.Tensor, frames) -> torch.Tensor:
        """Refine [n, P] open pairs: one link's spheres all outside the other's 26-DOP (either way round)."""
        a, b, margin = self._pair_a, self._pair_b, self.params.margin
        rows, cols = torch.nonzero(open_, as_tuple=True)
        for first, second in ((a, b), (b, a)):
            if rows.numel() == 0:
                break
            la, lb = first[cols], second[cols]
            r_a, t_a = frames(rows, la)
            r_b, t_b = frames(rows, lb)
            r_rel = r_a.transpose(1, 2) @ r_b  # b's frame in a's frame
            t_rel = ((t_b - t_a)[:, None] @ r_a)[:, 0]
            local = self._centers[lb] @ r_rel.transpose(1, 2) + t_rel[:, None]  # [E, S, 3] b's spheres in a's frame
            depth = (local @ self._dop_n - self._dop_h[la][:, None]).amax(dim=2)  # [E, S] lower bound of distance
            clear = (depth > self._radii[lb] + margin).all(dim=1)
            open_[rows[clear], cols[clear]] = False
            rows, cols = rows[~clear], cols[~clear]
        return open_

    def _configuration_open(self, q: torch.Tensor, has_env: bool) -> tuple[torch.Tensor, torch.Tensor]:
        """q [n, dof] -> (env [n, L], pairs [n, P]) bool: entries the broad phase could not clear."""
        n, n_links = q.shape[0], len(self.links)
        bound, centre, half = self._probe(q)
        all_links = torch.arange(n_links, device=q.device)
        env0 = (self.field.lower_bound(bound) <= self._bound_radius + self.params.margin) if has_env else \
            torch.zeros((n, n_links), dtype=torch.bool, device=q.device)
        pair0 = self._pairs_cheap(bound, centre, half, q) if self._pair_a.numel() else \
            torch.zeros((n, 0), dtype=torch.bool, device=q.device)
        need = torch.nonzero(env0.any(dim=1) | pair0.any(dim=1)).squeeze(1)
        if need.numel() == 0:
            return env0, pair0
        rot, trans = self.model.link_frames(q[need])  # full link frames only where a finer level is needed
        position = torch.full((n,), -1, dtype=torch.long, device=q.device)
        position[need] = torch.arange(need.numel(), device=q.device)

        def frames(rows, cols):
            return rot[position[rows], cols], trans[position[rows], cols]

        if has_env and bool(env0.any()):
            sub = torch.nonzero(env0.any(dim=1)).squeeze(1)
            env0[sub] = self._env_open(bound[sub], all_links, lambda r, c: frames(sub[r], c))
        if bool(pair0.any()):
            pair0 = self._pairs_open(pair0, frames)
        return env0, pair0

    # ---- public API ---------------------------------------------------------------------------------
    def gripper_in_collision(self, world_from_tcp) -> np.ndarray:
        """As RobotCollisionChecker.gripper_in_collision (identical results)."""
        if not self.params.prune_broad_phase:
            result = self.exact.gripper_in_collision(world_from_tcp)
            self.stats = FastStats(**vars(self.exact.stats))
            return result
        world_from_tcp = np.asarray(world_from_tcp, dtype=np.float64).reshape(-1, 4, 4)
        m = len(world_from_tcp)
        self.stats = FastStats()
        result = np.zeros(m, dtype=bool)
        finite = np.nonzero(np.isfinite(world_from_tcp.reshape(m, 16)).all(axis=1))[0]
        if finite.size == 0 or not self.exact.env_objects:
            return result
        t0 = time.perf_counter()
        model = self.model
        opened = []
        with torch.no_grad():
            for begin in range(0, finite.size, self.params.chunk):
                index = finite[begin : begin + self.params.chunk]
                pose = torch.as_tensor(world_from_tcp[index], device=model.device, dtype=model.dtype)
                rot = pose[:, None, :3, :3] @ self._tcp_from_r[None]  # [n, G, 3, 3]
                trans = (pose[:, None, :3, :3] @ self._tcp_from_t[None, :, :, None])[..., 0] + pose[:, None, :3, 3]
                local = self._bound_center[self._gripper_ids]  # [G, 3]
                bound = (rot @ local[None, :, :, None])[..., 0] + trans
                opened.append(self._env_open(bound, self._gripper_ids, lambda r, c: (rot[r, c], trans[r, c])).cpu().numpy())
        open_ = np.concatenate(opened)  # [m', G]
        self.stats.sphere_seconds += time.perf_counter() - t0
        self.stats.broad_phase_rows += int(finite.size)
        rows = np.nonzero(open_.any(axis=1))[0]
        self.stats.exact_rows += int(rows.size)
        if rows.size:
            exact = self.exact
            index = finite[rows]
            poses = np.einsum("mij,gjk->mgik", world_from_tcp[index], exact.tcp_from_gripper_link)
            inside = exact.inside_environment(exact.probe_points(poses, exact.gripper_ids))
            first = np.full(rows.size, -1)
            group = np.arange(rows.size)
            exact.stats = CheckStats()
            exact.narrow_first_collisions(poses, exact.gripper_ids, group, first, group, False, inside, allowed_links=open_[rows])
            self._add_exact_stats()
            result[index] = first >= 0
        return result

    def first_collisions(self, q_waypoints, path_index: np.ndarray, n_paths: int, reset_stats: bool = True) -> np.ndarray:
        """As RobotCollisionChecker.first_collisions (identical results)."""
        exact, model = self.exact, self.model
        batch = PathBatch.build(model, q_waypoints, path_index, n_paths)
        q_waypoints, path_index, first, offset = batch.q, batch.path_index, batch.first, batch.offset
        if reset_stats:
            self.stats = FastStats()
        if exact.root_inside_environment:
            return batch.all_at_start()
        has_env = bool(exact.env_objects)
        for begin in range(0, len(q_waypoints), self.params.chunk):
            end = min(begin + self.params.chunk, len(q_waypoints))
            t0 = time.perf_counter()
            with torch.no_grad():
                env_open, pair_open = self._configuration_open(q_waypoints[begin:end], has_env)
            env_open, pair_open = env_open.cpu().numpy(), pair_open.cpu().numpy()
            self.stats.sphere_seconds += time.perf_counter() - t0
            self.stats.broad_phase_rows += end - begin
            rows = np.nonzero(env_open.any(axis=1) | pair_open.any(axis=1))[0]
            # paths whose first collision is already known need nothing more
            rows = rows[first[path_index[begin + rows]] < 0]
            self.stats.exact_rows += int(rows.size)
            if rows.size == 0:
                continue
            t0 = time.perf_counter()
            with torch.no_grad():
                poses = exact.link_poses(q_waypoints[begin + torch.as_tensor(rows, device=model.device)])
            self.stats.fk_seconds += time.perf_counter() - t0
            inside = None
            if exact.probe_links_for_paths:
                probes = exact.probe_points(poses[:, exact.probe_links_for_paths], exact.probe_links_for_paths)
                inside = exact.inside_environment(probes)
            exact.stats = CheckStats()
            exact.narrow_first_collisions(poses, list(range(len(self.links))), path_index[begin + rows], first, offset,
                                          True, inside, allowed_links=env_open[rows], allowed_pairs=pair_open[rows],
                                          row_ids=begin + rows)
            self._add_exact_stats()
        return first

    # Both are written on top of first_collisions: the exact checker's own, run with this one's.
    path_first_collision = RobotCollisionChecker.path_first_collision
    in_collision = RobotCollisionChecker.in_collision

    def _add_exact_stats(self) -> None:
        s = self.exact.stats
        self.stats.configurations += s.configurations
        self.stats.broad_phase_candidates += s.broad_phase_candidates
        self.stats.fcl_calls += s.fcl_calls
        self.stats.broad_seconds += s.broad_seconds
        self.stats.narrow_seconds += s.narrow_seconds
