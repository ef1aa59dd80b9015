"""Exact robot-vs-environment and self-collision checks with python-fcl, batched over configurations.

Geometry: the environment as one BVHModel (OBBRSS) per world mesh; each robot link as the fcl.Convex
of its collision mesh (see geometry.py). Collision = touching or penetrating (fcl.collide, no margin).

Per batch of configurations: FK for all of them at once (torch), then an exact-preserving AABB broad
phase in numpy (each link's oriented box -> world AABB, against each environment mesh's AABB and
against the other link of every checked self pair). Only the surviving (configuration, check) entries
reach FCL, in configuration order, with a setTransform + collide per entry and nothing else in Python;
a path stops at its first colliding waypoint.

Containment (a link wholly inside a closed environment mesh touches no triangle, so no triangle test
can see it):
- gripper_in_collision: the gripper floats, so one vertex of every gripper link is tested for
  containment in every closed (watertight) environment mesh (trimesh ray test, batched).
- paths: if the links formed one connected solid from the static root link, a link wholly inside a
  closed mesh would force some link across that mesh's surface (found by the Convex test), so only
  the root would need a containment test. `_containment_plan` computes that connectivity from the
  self-collision sampling (pairs that always overlap). On the Panda's hulls three joints leave ~1 mm
  gaps (link0/link1, link2/link3, link6/link7 do not always overlap), so in practice every moving link
  gets the batched one-vertex containment test per waypoint (AABB-prefiltered: cheap).
Open (non-watertight) environment meshes have no inside: only their triangles count.

The narrow-phase API that the fast checker (fast.py) and the continuous-time proof (continuous.py) build
on is public: link_poses, probe_points, inside_environment, narrow_first_collisions, collide_links,
plus the geometry attributes (links, geometry, env_objects, self_pair_ids, gripper_ids). Both checkers
satisfy the CollisionChecker protocol below.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import fcl
import numpy as np
import torch
import trimesh

from components.collision.geometry import aabbs_overlap, collide, fcl_bvh, fcl_transform, robot_link_geometry, world_aabbs
from components.collision.objects import nonempty_with_frames
from components.collision.self_collision import SelfCollisionPairs, compute_self_collision_pairs
from components.embree import contains
from components.robot.model import RobotModel


@runtime_checkable
class CollisionChecker(Protocol):
    """What the label planners use: RobotCollisionChecker (exact) and FastCollisionChecker (the same results)."""

    model: object
    links: list

    def gripper_in_collision(self, world_from_tcp) -> np.ndarray: ...

    def first_collisions(self, q_waypoints, path_index: np.ndarray, n_paths: int,
                         reset_stats: bool = True) -> np.ndarray: ...

    def path_first_collision(self, q_waypoints) -> int: ...

    def in_collision(self, q) -> np.ndarray: ...


@dataclass
class CheckStats:
    """Counters of the last batched call (how much reached the narrow phase)."""

    configurations: int = 0
    broad_phase_candidates: int = 0
    fcl_calls: int = 0
    fk_seconds: float = 0.0
    broad_seconds: float = 0.0
    narrow_seconds: float = 0.0


@dataclass
class PathBatch:
    """Waypoints of many paths, path by path, as first_collisions takes them."""

    q: torch.Tensor  # [N, dof] on the model's device
    path_index: np.ndarray  # [N] int64, non-decreasing
    first: np.ndarray  # [n_paths] int64: the answer being built, -1 = no collision (yet)
    counts: np.ndarray  # [n_paths] waypoints per path
    offset: np.ndarray  # [n_paths] row of each path's first waypoint

    @classmethod
    def build(cls, model: RobotModel, q_waypoints, path_index, n_paths: int) -> "PathBatch":
        q = torch.as_tensor(np.asarray(q_waypoints) if not torch.is_tensor(q_waypoints) else q_waypoints,
                            device=model.device, dtype=model.dtype).reshape(-1, model.dof)
        path_index = np.asarray(path_index, dtype=np.int64)
        counts = np.bincount(path_index, minlength=n_paths)
        offset = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        return cls(q, path_index, np.full(n_paths, -1, dtype=np.int64), counts, offset)

    def all_at_start(self) -> np.ndarray:
        """Every non-empty path collides at its first waypoint (the static root is inside the environment)."""
        self.first[self.counts > 0] = 0
        return self.first


class PerThreadStats:
    """A checker's counters, one set per thread. Why: a checker kept for a scene (components/resources.py) may
    serve two tasks of one process at once (executor=threads), and each reports its own counts. Reading gives
    this thread's counters (fresh ones of the checker's `stats_type` on a thread's first read); assigning
    replaces this thread's."""

    def __set_name__(self, owner, name: str) -> None:
        self.slot = f"_{name}_per_thread"

    def _local(self, obj) -> threading.local:
        local = obj.__dict__.get(self.slot)
        if local is None:
            local = obj.__dict__.setdefault(self.slot, threading.local())
        return local

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        local = self._local(obj)
        if not hasattr(local, "value"):
            local.value = obj.stats_type()
        return local.value

    def __set__(self, obj, value) -> None:
        self._local(obj).value = value


class RobotCollisionChecker:
    stats = PerThreadStats()
    stats_type = CheckStats

    def __init__(self, model: RobotModel, environment_meshes: list[trimesh.Trimesh], self_collision_samples: int = 3000,
                 self_collision_seed: int = 0, fk_chunk: int = 16384, object_frames: list | None = None):
        """environment_meshes: world frame. object_frames: None, or one entry per mesh, None or the mesh in its own
        frame (objects.ObjectFrame): FCL then checks against the object's BVH built in that frame (once per
        process and object) and posed, instead of a BVH of the world-frame mesh built for this checker."""
        self.model = model
        self.fk_chunk = fk_chunk
        self.links = list(model.collision_links)  # arm and gripper links, the order of every [.., L, ..] axis
        self.link_index = {name: i for i, name in enumerate(self.links)}
        self.geometry = robot_link_geometry(model)
        self.gripper_ids = [self.link_index[name] for name in model.gripper_links]

        # the distance field reads the objects' own frames too (env_frames)
        self.environment, self.env_frames = nonempty_with_frames(environment_meshes, object_frames)
        self.env_objects = [f.collision_object() if f is not None else fcl.CollisionObject(fcl_bvh(m), fcl.Transform())
                            for m, f in zip(self.environment, self.env_frames)]
        self.env_lo = np.array([m.bounds[0] for m in self.environment]).reshape(-1, 3)  # [E, 3]
        self.env_hi = np.array([m.bounds[1] for m in self.environment]).reshape(-1, 3)
        self.env_closed = [f.model.closed if f is not None else bool(m.is_watertight)
                           for m, f in zip(self.environment, self.env_frames)]
        self.request = fcl.CollisionRequest()

        self.self_pairs: SelfCollisionPairs = compute_self_collision_pairs(
            model, dict(zip(self.links, self.geometry)), self_collision_samples, self_collision_seed)
        self.self_pair_ids = [(self.link_index[a], self.link_index[b]) for a, b in self.self_pairs.checked]

        # The gripper as a rigid body: tcp_link frame -> each gripper link (fingers at finger_opening).
        poses = model.start_poses()
        world_from_hand = poses[model.spec.tcp_link][0].double().cpu().numpy()
        hand_from_tcp = model.spec.hand_from_tcp
        tcp_from_hand = np.linalg.inv(hand_from_tcp)
        self.tcp_from_gripper_link = np.stack([
            tcp_from_hand @ np.linalg.inv(world_from_hand) @ poses[self.links[i]][0].double().cpu().numpy()
            for i in self.gripper_ids
        ])  # [G, 4, 4]

        self.probe_links_for_paths, self.root_inside_environment = self._containment_plan()
        if self.self_pair_ids:
            start = self.start_link_poses()
            hits = [i for i, (a, b) in enumerate(self.self_pair_ids) if self.collide_links(start, a, b)]
            if hits:
                raise ValueError(f"robot.q_start is in self-collision: {[self.self_pairs.checked[i] for i in hits]}")

    # ---- helpers -------------------------------------------------------------------------------------
    def _containment_plan(self) -> tuple[list[int], bool]:
        """Links that need a per-configuration containment test on paths, and whether the root is inside."""
        root = self.link_index.get(self.model.root_link, 0)
        graph = {i: set() for i in range(len(self.links))}
        for a, b in self.self_pairs.always:
            graph[self.link_index[a]].add(self.link_index[b])
            graph[self.link_index[b]].add(self.link_index[a])
        anchored, frontier = {root}, [root]
        while frontier:
            for other in graph[frontier.pop()] - anchored:
                anchored.add(other)
                frontier.append(other)
        root_pose = self.start_link_poses()[root]
        root_inside = bool(self.inside_environment(self.probe_points(root_pose[None, None], [root]))[0])
        return [i for i in range(len(self.links)) if i not in anchored], root_inside

    def start_link_poses(self) -> np.ndarray:
        """[L, 4, 4] float64: link_poses at q_start, from the model's once-computed FK there."""
        poses = self.model.start_poses()
        return torch.stack([poses[link] for link in self.links], dim=1).double().cpu().numpy()[0]

    def link_poses(self, q: torch.Tensor) -> np.ndarray:
        """World poses of all collision links: q [N, dof] -> [N, L, 4, 4] float64."""
        return self.model.fk_stacked(q, self.links).double().cpu().numpy()

    def collide_links(self, poses: np.ndarray, a: int, b: int) -> bool:
        self.geometry[a].fcl_object.setTransform(fcl_transform(poses[a]))
        self.geometry[b].fcl_object.setTransform(fcl_transform(poses[b]))
        return collide(self.geometry[a].fcl_object, self.geometry[b].fcl_object, self.request)

    def probe_points(self, poses: np.ndarray, link_ids: list[int]) -> np.ndarray:
        """[N, len(link_ids), 4, 4] poses -> [N, len(link_ids), 3] one hull vertex per link, world frame."""
        local = np.stack([self.geometry[i].probe_point for i in link_ids])  # [K, 3]
        return np.einsum("nkij,kj->nki", poses[..., :3, :3], local) + poses[..., :3, 3]

    def inside_environment(self, points: np.ndarray) -> np.ndarray:
        """[N, K, 3] -> [N] bool: any point strictly inside a closed environment mesh."""
        flat = points.reshape(-1, 3)
        inside = np.zeros(len(flat), dtype=bool)
        for mesh, frame, closed, lo, hi in zip(self.environment, self.env_frames, self.env_closed, self.env_lo,
                                               self.env_hi):
            if not closed:
                continue
            near = np.nonzero(np.all((flat >= lo) & (flat <= hi), axis=1) & ~inside)[0]
            if near.size:
                inside[near] = contains(mesh, flat[near]) if frame is None else \
                    contains(frame.model.mesh, frame.to_object(flat[near]), frame.model.intersector)
        return inside.reshape(points.shape[:2]).any(axis=1)

    def narrow_first_collisions(self, poses: np.ndarray, link_ids: list[int], group: np.ndarray, first: np.ndarray,
                                offset: np.ndarray, check_self: bool, inside: np.ndarray | None,
                                allowed_links: np.ndarray | None = None, allowed_pairs: np.ndarray | None = None,
                                row_ids: np.ndarray | None = None) -> None:
        """Narrow phase over configurations in order, filling first[g] (index within group g) in place.

        poses [N, L', 4, 4] for links link_ids; group [N] non-decreasing group ids; offset [n_groups] the
        global index of each group's first configuration; inside [N] bool: already known in collision.
        A broad phase in front of this one (collision=fast) passes allowed_links [N, L'] and
        allowed_pairs [N, P] (False: proven free, no FCL call) and row_ids [N], the global index of each
        row (default: its position), so that the rows may be a subset of the configurations.
        """
        import time

        t0 = time.perf_counter()
        geoms = [self.geometry[i] for i in link_ids]
        lo, hi = world_aabbs(poses, geoms)  # [N, L', 3]
        n, n_links = lo.shape[:2]
        n_env = len(self.env_objects)
        env_candidates = aabbs_overlap(lo[:, :, None], hi[:, :, None], self.env_lo[None, None], self.env_hi[None, None])
        columns = [env_candidates.reshape(n, n_links * n_env)]  # column k -> (link k // E, env k % E)
        local = {i: j for j, i in enumerate(link_ids)}
        pairs = [(local[a], local[b]) for a, b in self.self_pair_ids if a in local and b in local] if check_self else []
        if pairs:
            pa, pb = np.array([a for a, _ in pairs]), np.array([b for _, b in pairs])
            columns.append(aabbs_overlap(lo[:, pa], hi[:, pa], lo[:, pb], hi[:, pb]))  # [N, P]
        if allowed_links is not None:
            columns[0] &= np.repeat(allowed_links, n_env, axis=1)
        if pairs and allowed_pairs is not None:
            columns[1] &= allowed_pairs
        columns.append((inside if inside is not None else np.zeros(n, dtype=bool))[:, None])
        candidates = np.concatenate(columns, axis=1)
        configs, kinds = np.nonzero(candidates)  # row-major: configurations ascending
        t1 = time.perf_counter()
        n_env_columns, inside_column = n_links * n_env, candidates.shape[1] - 1
        transformed = np.full(n_links, -1)  # the configuration each link's fcl object is set to
        objects = [g.fcl_object for g in geoms]
        # Contiguous rotation / translation blocks once, so each setTransform is one cheap Transform().
        rotations, translations = np.ascontiguousarray(poses[..., :3, :3]), np.ascontiguousarray(poses[..., :3, 3])
        Transform = fcl.Transform
        env_objects, request, calls = self.env_objects, self.request, 0
        rows = row_ids if row_ids is not None else np.arange(n)
        for c, k in zip(configs.tolist(), kinds.tolist()):
            g = group[c]
            if first[g] >= 0:
                continue  # this path already has its first collision
            if k == inside_column:
                first[g] = rows[c] - offset[g]
                continue
            if k < n_env_columns:
                a, env = divmod(k, n_env)
                if transformed[a] != c:
                    objects[a].setTransform(Transform(rotations[c, a], translations[c, a]))
                    transformed[a] = c
                hit = fcl.collide(objects[a], env_objects[env], request, fcl.CollisionResult()) > 0
            else:
                a, b = pairs[k - n_env_columns]
                for link in (a, b):
                    if transformed[link] != c:
                        objects[link].setTransform(Transform(rotations[c, link], translations[c, link]))
                        transformed[link] = c
                hit = fcl.collide(objects[a], objects[b], request, fcl.CollisionResult()) > 0
            calls += 1
            if hit:
                first[g] = rows[c] - offset[g]
        t2 = time.perf_counter()
        self.stats.configurations += n
        self.stats.broad_phase_candidates += len(configs)
        self.stats.fcl_calls += calls
        self.stats.broad_seconds += t1 - t0
        self.stats.narrow_seconds += t2 - t1

    # ---- public API ----------------------------------------------------------------------------------
    def gripper_in_collision(self, world_from_tcp) -> np.ndarray:
        """[m] bool: the gripper (tcp_link and below, fingers open) placed at each TCP pose [m, 4, 4]
        touches or penetrates the environment."""
        world_from_tcp = np.asarray(world_from_tcp, dtype=np.float64).reshape(-1, 4, 4)
        m = len(world_from_tcp)
        self.stats = CheckStats()
        result = np.zeros(m, dtype=bool)
        finite = np.isfinite(world_from_tcp.reshape(m, 16)).all(axis=1)
        index = np.nonzero(finite)[0]
        if index.size == 0 or not self.env_objects:
            return result
        poses = np.einsum("mij,gjk->mgik", world_from_tcp[index], self.tcp_from_gripper_link)  # [m', G, 4, 4]
        inside = self.inside_environment(self.probe_points(poses, self.gripper_ids))
        first = np.full(index.size, -1)
        group = np.arange(index.size)  # every pose is its own one-configuration "path"
        self.narrow_first_collisions(poses, self.gripper_ids, group, first, group, check_self=False, inside=inside)
        result[index] = first >= 0
        return result

    def first_collisions(self, q_waypoints, path_index: np.ndarray, n_paths: int, reset_stats: bool = True) -> np.ndarray:
        """First colliding waypoint of many paths at once (arm + gripper vs environment, and self).

        q_waypoints [N, dof] all waypoints of all paths, path by path, in order; path_index [N] the
        (non-decreasing) path of each row. Returns [n_paths] int: index within the path, or -1.
        """
        import time

        batch = PathBatch.build(self.model, q_waypoints, path_index, n_paths)
        q_waypoints, path_index, first, offset = batch.q, batch.path_index, batch.first, batch.offset
        if reset_stats:
            self.stats = CheckStats()
        if self.root_inside_environment:
            return batch.all_at_start()
        all_links = list(range(len(self.links)))
        for begin in range(0, len(q_waypoints), self.fk_chunk):
            end = min(begin + self.fk_chunk, len(q_waypoints))
            t0 = time.perf_counter()
            with torch.no_grad():
                poses = self.link_poses(q_waypoints[begin:end])  # [n, L, 4, 4]
            self.stats.fk_seconds += time.perf_counter() - t0
            inside = None
            if self.probe_links_for_paths:
                probes = self.probe_points(poses[:, self.probe_links_for_paths], self.probe_links_for_paths)
                inside = self.inside_environment(probes)
            # Offsets shifted so that c - offset[g] stays the index within the path across chunks.
            self.narrow_first_collisions(poses, all_links, path_index[begin:end], first, offset - begin, True, inside)
        return first

    def path_first_collision(self, q_waypoints) -> int:
        """Index of the first colliding waypoint of one path q_waypoints [W, dof], or -1."""
        q_waypoints = np.asarray(q_waypoints, dtype=np.float32).reshape(-1, self.model.dof)
        return int(self.first_collisions(q_waypoints, np.zeros(len(q_waypoints), dtype=np.int64), 1)[0])

    def in_collision(self, q) -> np.ndarray:
        """[N] bool: the whole robot at configurations q [N, dof] touches the environment or itself."""
        q = np.asarray(q, dtype=np.float32).reshape(-1, self.model.dof)
        return self.first_collisions(q, np.arange(len(q)), len(q)) >= 0

    def in_environment_collision(self, q) -> np.ndarray:
        """[N] bool: any collision link (arm or gripper) touches the environment at configurations q [N, dof]."""
        q = torch.as_tensor(np.asarray(q), device=self.model.device, dtype=self.model.dtype).reshape(-1, self.model.dof)
        with torch.no_grad():
            poses = self.link_poses(q)
        n = len(poses)
        moving = self.probe_links_for_paths
        inside = self.inside_environment(self.probe_points(poses[:, moving], moving)) if moving else None
        if self.root_inside_environment:
            return np.ones(n, dtype=bool)
        first, group = np.full(n, -1), np.arange(n)
        self.narrow_first_collisions(poses, list(range(len(self.links))), group, first, group, check_self=False, inside=inside)
        return first >= 0

    def in_self_collision(self, q) -> np.ndarray:
        """[N] bool: self-collision only, with the checked pairs (for tests and diagnostics)."""
        poses = self.link_poses(torch.as_tensor(np.asarray(q), device=self.model.device, dtype=self.model.dtype).reshape(-1, self.model.dof))
        return np.array([any(self.collide_links(p, a, b) for a, b in self.self_pair_ids) for p in poses], dtype=bool)
