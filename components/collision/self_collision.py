"""Which link pairs self-collision checks: the MoveIt-SRDF recipe, computed from the URDF.

Excluded: (1) adjacent pairs: a link and its nearest ancestor with collision geometry, and every pair
inside a rigid group (links joined by fixed joints or by the finger joints, which are held at
finger_opening: link7 / hand / fingers), since their relative pose never changes or their hulls meet at
the joint between them; (2) pairs that always collide in `n_samples` random in-limit configurations
(seeded): hulls that overlap wherever the joints are (on the Panda these are all adjacent pairs too).
Pairs never seen colliding in those samples are still checked: the samples do not prove that they
cannot collide within the joint limits (MoveIt's "never" exclusion skips them without a proof). On the
Panda that is 42 checked pairs instead of 22, at no measurable cost (the pair tables and bounding
spheres clear them long before FCL) and with no label changed in 35 scenes (docs/benchmarks.md).
The result is computed once per (URDF sha256, link hulls, finger opening, samples, seed) and kept in
memory and in the disk cache (components/disk_cache.py): about a second otherwise, paid by every new
worker process. `always` pairs also give the link connectivity the checker relies on.
"""
from __future__ import annotations

import hashlib
import itertools
import time
from dataclasses import dataclass, field

import fcl
import numpy as np
import torch

from components.collision.geometry import LinkGeometry, aabbs_overlap, collide, fcl_transform, world_aabbs
from components.disk_cache import load_json, store_json
from components.resources import RESOURCES

Pair = tuple[str, str]
_CACHE = RESOURCES.memo("self-collision-pairs")  # per robot (and on disk)
_KIND = "self-pairs-v2"  # v2: pairs never seen colliding are checked


@dataclass
class SelfCollisionPairs:
    checked: list[Pair]  # the pairs self-collision tests
    adjacent: list[Pair]
    never: list[Pair]  # never seen colliding in the samples (checked all the same)
    always: list[Pair]
    n_samples: int
    seed: int
    seconds: float = 0.0
    counts: dict[Pair, int] = field(default_factory=dict, repr=False)  # collisions seen per pair

    def to_dict(self) -> dict:
        return {k: [list(p) for p in getattr(self, k)] for k in ("checked", "adjacent", "never", "always")} | {
            "n_samples": self.n_samples, "seed": self.seed,
        }


def adjacent_pairs(model) -> list[Pair]:
    """Pairs that are adjacent in the tree of collision links, fixed joints and finger joints collapsed."""
    urdf, links = model.urdf, model.collision_links
    rigid_joints = {name for name, j in urdf.joints.items() if j.type == "fixed" or name in model.spec.finger_joints}

    def collision_parent(link: str) -> str | None:
        joint = urdf.parent_joint(link)
        while joint is not None and joint.parent not in links:
            joint = urdf.parent_joint(joint.parent)
        return None if joint is None else joint.parent

    def rigid_root(link: str) -> str:
        joint = urdf.parent_joint(link)
        while joint is not None and joint.name in rigid_joints:
            link, joint = joint.parent, urdf.parent_joint(joint.parent)
        return link

    pairs = set()
    for link in links:
        parent = collision_parent(link)
        if parent is not None:
            pairs.add(tuple(sorted((link, parent))))
    for a, b in itertools.combinations(links, 2):
        if rigid_root(a) == rigid_root(b):
            pairs.add(tuple(sorted((a, b))))
    return sorted(pairs)


def pair_collisions(world_from_link: np.ndarray, geometry: list[LinkGeometry], pairs: list[tuple[int, int]]) -> np.ndarray:
    """[N, P] bool: do link pairs (indices into geometry) collide at poses [N, L, 4, 4]."""
    lo, hi = world_aabbs(world_from_link, geometry)
    index_a = np.array([a for a, _ in pairs])
    index_b = np.array([b for _, b in pairs])
    candidates = aabbs_overlap(lo[:, index_a], hi[:, index_a], lo[:, index_b], hi[:, index_b])  # [N, P]
    out = np.zeros(candidates.shape, dtype=bool)
    request = fcl.CollisionRequest()
    for n, p in zip(*np.nonzero(candidates)):
        a, b = pairs[p]
        geometry[a].fcl_object.setTransform(fcl_transform(world_from_link[n, a]))
        geometry[b].fcl_object.setTransform(fcl_transform(world_from_link[n, b]))
        out[n, p] = collide(geometry[a].fcl_object, geometry[b].fcl_object, request)
    return out


def compute_self_collision_pairs(model, geometry: dict[str, LinkGeometry], n_samples: int = 3000, seed: int = 0) -> SelfCollisionPairs:
    hulls = hashlib.sha256(b"".join(np.asarray(geometry[link].hull.vertices, np.float64).tobytes()
                                     for link in model.collision_links)).hexdigest()
    key = (model.urdf.sha256, hulls, model.spec.finger_opening, tuple(model.collision_links), n_samples, seed)
    if key in _CACHE:
        return _CACHE[key]
    stored = load_json(_KIND, key)
    if stored is not None:
        try:
            pairs = {k: [tuple(p) for p in stored[k]] for k in ("checked", "adjacent", "never", "always")}
            result = SelfCollisionPairs(**pairs, n_samples=n_samples, seed=seed, seconds=float(stored["seconds"]),
                                        counts={(a, b): int(c) for a, b, c in stored["counts"]})
            _CACHE[key] = result
            return result
        except (KeyError, TypeError, ValueError):
            pass  # unreadable: recompute
    started = time.perf_counter()
    links = model.collision_links
    geoms = [geometry[link] for link in links]
    all_pairs = list(itertools.combinations(range(len(links)), 2))
    with torch.no_grad():
        q = model.random_configurations(n_samples, seed)
        poses = model.fk_stacked(q, links).double().cpu().numpy()  # [N, L, 4, 4]
    hits = pair_collisions(poses, geoms, all_pairs).sum(axis=0)  # [P]
    names = [(links[a], links[b]) for a, b in all_pairs]
    counts = {tuple(sorted(n)): int(h) for n, h in zip(names, hits)}
    adjacent = adjacent_pairs(model)
    never = sorted(p for p, h in counts.items() if h == 0 and p not in adjacent)
    always = sorted(p for p, h in counts.items() if h == n_samples)
    excluded = set(adjacent) | set(always)  # `never` pairs stay checked: unseen is not impossible
    checked = sorted(p for p in counts if p not in excluded)
    result = SelfCollisionPairs(checked, adjacent, never, always, n_samples, seed, time.perf_counter() - started, counts)
    _CACHE[key] = result
    store_json(_KIND, key, result.to_dict() | {"seconds": result.seconds,
                                                "counts": [[a, b, c] for (a, b), c in result.counts.items()]})
    return result
