"""How far FCL's distances can be trusted as lower bounds, per geometry pairing, on a stored run's scenes.

    python benchmarks/fcl_distance_accuracy.py <run dir> [--scenes 10] [--configs 60] [--check 3]
    python benchmarks/fcl_distance_accuracy.py <run dir> --in-proof 40

The continuous-time proof (components/collision/continuous.py) and the fast checker's self-pair tables
need lower bounds of the distance between a link's hull and an obstacle or another link. For each of the
first --scenes plan_check tasks of the run: configurations near the proposals' IK solutions (the snap
path's last tenth, where the hand meets the objects) and uniform in the joint limits, and at each the
link-object pairs whose boxes lie within 10 cm and the checked self pairs. Every pair's distance is
computed three ways:
  convex-bvh  link hull as fcl.Convex against the obstacle's triangle BVH (GJK per triangle)
  convex-convex  two link hulls as fcl.Convex (GJK on the two polytopes; self pairs only)
  bvh-bvh     both as triangle BVHs (exact triangle-triangle distances: the surfaces' distance)
and each method's excess over bvh-bvh is counted (bvh-bvh returns the distance of a pair of surface
points it found, so it is never below the true surface distance, and with no tolerance it is the
least). The --check largest excesses per method are then measured independently: the least distance
between dense surface samples of the two (an upper bound of the true distance, to ~1 mm). Also the
boolean collide() of the Convex pairings against the surfaces' intersection (bvh-bvh distance 0): a
collision the Convex test misses would be a wrong label at a waypoint. And what the proofs use since
plan_check v5: against obstacles the bvh-bvh distance itself, between links
geometry.hull_pair_distances (GJK's witness direction's support gap, the surfaces where that is doubtful),
against bvh-bvh. Prints one table; seconds per call per method."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _posed(mesh, pose):
    out = mesh.copy()
    out.apply_transform(pose)
    return out


def _sampled_distance(a, b, n: int = 60000) -> float:
    import trimesh
    from scipy.spatial import cKDTree

    sa = np.concatenate([a.vertices, trimesh.sample.sample_surface_even(a, n, seed=0)[0]])
    sb = np.concatenate([b.vertices, trimesh.sample.sample_surface_even(b, n, seed=1)[0]])
    return float(cKDTree(sb).query(sa)[0].min())


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dir")
    parser.add_argument("--scenes", type=int, default=10)
    parser.add_argument("--configs", type=int, default=60, help="configurations per scene (half near the goals)")
    parser.add_argument("--check", type=int, default=3, help="largest excesses per method measured by sampling")
    parser.add_argument("--in-proof", type=int, default=0, metavar="TASKS",
                        help="instead: run plan_check on this many tasks and set, at each of its proof's obstacle "
                             "distances (the surfaces'), the link Convex's distance to the same object beside it")
    args = parser.parse_args()
    if args.in_proof:
        return in_proof(args.run_dir, args.in_proof)
    import fcl
    import torch

    from benchmarks.stored_run import StoredRun
    from components.collision.geometry import collide, fcl_bvh, fcl_transform, hull_pair_distances
    from pipeline.stages import collision_checker

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    request, hit_request = fcl.DistanceRequest(enable_nearest_points=True), fcl.CollisionRequest()
    gaps_vs_bvh = []  # self pairs: (support gap along convex-convex's witness direction, bvh-bvh)
    rows = {"env": [], "self": []}  # (convex-based distance, bvh-bvh distance, convex collide, cases)
    seconds = {"convex-bvh": [0.0, 0], "convex-convex": [0.0, 0], "bvh-bvh env": [0.0, 0], "bvh-bvh self": [0.0, 0],
               "hull_pair_distances": [0.0, 0]}
    bounds = []  # self pairs: (geometry.hull_pair_distances, bvh-bvh), what the proofs use now
    worst = {"env": [], "self": []}

    def timed(name, a, b, result=None):
        started = time.perf_counter()
        d = fcl.distance(a, b, request, result if result is not None else fcl.DistanceResult())
        seconds[name][0] += time.perf_counter() - started
        seconds[name][1] += 1
        return d

    for task in StoredRun(args.run_dir).tasks("plan_check", limit=args.scenes):
        exact = collision_checker(task.inputs["scene"], "cpu", task.params["collision"]).exact
        model = exact.model
        ik = task.inputs["ik"]
        solved = np.asarray(ik["q"], np.float64)[np.asarray(ik["ok"], bool)]
        lower, upper = model.lower.double().numpy(), model.upper.double().numpy()
        start = model.q_start.double().numpy()
        near = solved[rng.integers(0, len(solved), args.configs // 2)] if len(solved) else np.zeros((0, model.dof))
        near = start + rng.uniform(0.9, 1.0, (len(near), 1)) * (near - start)
        uniform = lower + rng.random((args.configs - len(near), model.dof)) * (upper - lower)
        q = np.concatenate([near, uniform])
        with torch.no_grad():
            poses = np.asarray(exact.link_poses(torch.as_tensor(q, dtype=model.dtype)), np.float64)  # [n, L, 4, 4]
        link_bvh = [fcl.CollisionObject(fcl_bvh(g.hull), fcl.Transform()) for g in exact.geometry]
        env_bvh = exact.env_objects  # triangle BVHs (posed where the object has its own frame)
        for i in range(len(q)):
            for link, g in enumerate(exact.geometry):
                transform = fcl_transform(poses[i, link])
                g.fcl_object.setTransform(transform)
                link_bvh[link].setTransform(transform)
            hull_world = [poses[i, k, :3, :3] @ np.asarray(g.hull.vertices).T for k, g in enumerate(exact.geometry)]
            lo = np.stack([h.min(axis=1) + poses[i, k, :3, 3] for k, h in enumerate(hull_world)])
            hi = np.stack([h.max(axis=1) + poses[i, k, :3, 3] for k, h in enumerate(hull_world)])
            gaps = np.linalg.norm(np.maximum(0.0, np.maximum(exact.env_lo[None] - hi[:, None],
                                                             lo[:, None] - exact.env_hi[None])), axis=2)  # [L, E]
            for link, e in zip(*np.nonzero(gaps < 0.1)):
                g = exact.geometry[link]
                d_convex = timed("convex-bvh", g.fcl_object, env_bvh[e])
                d_bvh = timed("bvh-bvh env", link_bvh[link], env_bvh[e])
                hit = collide(g.fcl_object, env_bvh[e], hit_request)
                rows["env"].append((d_convex, d_bvh, hit))
                worst["env"].append((d_convex - d_bvh, d_convex, d_bvh, g.hull, poses[i, link], exact.environment[e]))
            self_bvh = []
            for a, b in exact.self_pair_ids:
                ga, gb = exact.geometry[a], exact.geometry[b]
                result = fcl.DistanceResult()
                d_convex = timed("convex-convex", ga.fcl_object, gb.fcl_object, result)
                d_bvh = timed("bvh-bvh self", link_bvh[a], link_bvh[b])
                hit = collide(ga.fcl_object, gb.fcl_object, hit_request)
                rows["self"].append((d_convex, d_bvh, hit))
                self_bvh.append(d_bvh)
                worst["self"].append((d_convex - d_bvh, d_convex, d_bvh, ga.hull, poses[i, a],
                                      _posed(gb.hull, poses[i, b])))
                if d_convex > 0:
                    p, q_ = (np.asarray(x, np.float64) for x in result.nearest_points)
                    n = (q_ - p) / max(np.linalg.norm(q_ - p), 1e-300)
                    va = hull_world[a].T + poses[i, a, :3, 3]
                    vb = hull_world[b].T + poses[i, b, :3, 3]
                    gaps_vs_bvh.append((float((vb @ n).min() - (va @ n).max()), d_bvh, d_convex))
            if exact.self_pair_ids:  # what the proofs use now, all pairs of the configuration at once (as they do)
                pa, pb = (np.array(x) for x in zip(*exact.self_pair_ids))
                started = time.perf_counter()
                bound = hull_pair_distances(exact.geometry, pa, pb, poses[i, pa], poses[i, pb])
                seconds["hull_pair_distances"][0] += time.perf_counter() - started
                seconds["hull_pair_distances"][1] += len(pa)
                bounds += list(zip(bound, self_bvh))
    print(f"{args.scenes} scenes of {args.run_dir}, {args.configs} configurations each")
    print("| pairing | pairs | separated (bvh-bvh > 0) | convex over bvh-bvh by > 1e-6 m | > 1e-4 m | largest excess | "
          "surfaces intersect | convex collide() misses |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for kind, name in (("env", "link Convex vs obstacle BVH"), ("self", "link Convex vs link Convex")):
        r = np.array([(c, b, h) for c, b, h in rows[kind]], dtype=np.float64).reshape(-1, 3)
        sep = r[:, 1] > 0
        over = np.where(sep, r[:, 0] - r[:, 1], 0.0)
        meets = ~sep
        misses = meets & (r[:, 2] == 0)
        print(f"| {name} | {len(r)} | {int(sep.sum())} | {int((over > 1e-6).sum())} | {int((over > 1e-4).sum())} | "
              f"{over.max() if len(r) else 0:.2e} m | {int(meets.sum())} | {int(misses.sum())} |")
    g = np.array(gaps_vs_bvh).reshape(-1, 3)
    if len(g):
        sep = g[:, 1] > 0
        print(f"  self pairs, the support gap along convex-convex's witness direction (a lower bound by construction): "
              f"{len(g)} pairs; above bvh-bvh by > 1e-6 m: {int((g[sep, 0] > g[sep, 1] + 1e-6).sum())}; below it by > 1e-6 m: "
              f"{int((g[sep, 0] < g[sep, 1] - 1e-6).sum())} (of which convex-convex was off by > 1e-6 m: "
              f"{int(((g[sep, 0] < g[sep, 1] - 1e-6) & (np.abs(g[sep, 2] - g[sep, 1]) > 1e-6)).sum())}); "
              f"largest shortfall {(g[sep, 1] - g[sep, 0]).max():.2e} m")
    b = np.array(bounds).reshape(-1, 2)
    if len(b):
        sep = b[:, 1] > 0
        positive = sep & (b[:, 0] > 0)
        print(f"  self pairs, geometry.hull_pair_distances (the proofs' bound now): above bvh-bvh by > 1e-6 m: "
              f"{int((b[sep, 0] > b[sep, 1] + 1e-6).sum())} of {int(sep.sum())}; <= 0 (GJK finds them touching, "
              f"collide() decides) where the surfaces are apart: {int((sep & ~positive).sum())}; otherwise below "
              f"bvh-bvh by > 1e-6 m: {int((b[positive, 0] < b[positive, 1] - 1e-6).sum())}, by at most "
              f"{(b[positive, 1] - b[positive, 0]).max():.2e} m ({100 * ((b[positive, 1] - b[positive, 0]) / b[positive, 1]).max():.2f}%)")
    for kind in ("env", "self"):
        order = sorted(worst[kind], key=lambda w: -w[0])[:args.check]
        for excess, d_convex, d_bvh, hull, pose, other in order:
            if excess <= 1e-6:
                break
            sampled = _sampled_distance(_posed(hull, pose), other)
            print(f"  {kind}: convex {d_convex:.6f} m, bvh-bvh {d_bvh:.6f} m, dense surface samples' least distance "
                  f"{sampled:.6f} m (an upper bound of the true distance)")
    for name, (total, count) in seconds.items():
        if count:
            print(f"  {name}: {total / count * 1e6:.1f} us a call over {count} calls")


def in_proof(run_dir: str, n_tasks: int) -> None:
    """The continuous-time proof's own obstacle distances (near contact, where they decide): each of its FCL
    calls between a link's surface and an object is repeated with the link's Convex hull."""
    import fcl
    import torch

    import components.collision.continuous as continuous
    from benchmarks.stored_run import StoredRun
    from pipeline.engine.stage import RunContext
    from pipeline.stages import STAGES

    torch.set_num_threads(1)
    plain, solid_of, pairs = fcl.distance, {}, []

    class Shim:  # the continuous module's fcl, its distance() watched
        def __getattr__(self, name):
            return getattr(fcl, name)

        @staticmethod
        def distance(a, b, request, result):
            d = plain(a, b, request, result)
            solid = solid_of.get(id(a))
            if solid is not None:  # a link's surface against an obstacle
                pairs.append((d, plain(solid, b, fcl.DistanceRequest(), fcl.DistanceResult())))
            return d

    exact_bound = continuous.SegmentCertifier._exact_bound

    def watched(self, q, kind, entity):
        solid_of.clear()
        solid_of.update({id(g.bvh_object): g.fcl_object for g in self.exact.geometry})
        return exact_bound(self, q, kind, entity)

    from components.collision.geometry import fcl_bvh, fcl_transform

    pair_bound, self_rows, bvh_of = continuous.hull_pair_distances, [], {}

    def watched_pairs(geometry, a, b, poses_a, poses_b):  # each self pair: GJK's Convex distance and bvh-bvh beside
        out = pair_bound(geometry, a, b, poses_a, poses_b)
        for i in range(len(a)):
            ga, gb = geometry[a[i]], geometry[b[i]]
            ta, tb = fcl_transform(poses_a[i]), fcl_transform(poses_b[i])
            ga.fcl_object.setTransform(ta)
            gb.fcl_object.setTransform(tb)
            gjk = plain(ga.fcl_object, gb.fcl_object, fcl.DistanceRequest(), fcl.DistanceResult())
            surfaces = [bvh_of.setdefault(k, fcl.CollisionObject(fcl_bvh(g.hull), fcl.Transform()))
                        for k, g in ((a[i], ga), (b[i], gb))]
            surfaces[0].setTransform(ta)
            surfaces[1].setTransform(tb)
            self_rows.append((gjk, out[i], plain(surfaces[0], surfaces[1], fcl.DistanceRequest(), fcl.DistanceResult())))
        return out

    continuous.fcl, continuous.SegmentCertifier._exact_bound = Shim(), watched
    continuous.hull_pair_distances = watched_pairs
    context = RunContext(device="cpu", num_threads=1, log_dir=None, work_dir=None)
    for task in StoredRun(run_dir).tasks("plan_check", limit=n_tasks):
        STAGES["plan_check"].fn(task.params, task.inputs, context)
    r = np.array(pairs).reshape(-1, 2)
    over = (r[:, 1] - r[:, 0])[r[:, 0] > 0]
    print(f"{run_dir}, {n_tasks} plan_check tasks: {len(r)} obstacle distances in the proof; the link Convex's "
          f"distance above the surfaces' by > 1e-6 m: {int((over > 1e-6).sum())}, > 1e-5 m: {int((over > 1e-5).sum())}, "
          f"> 1e-4 m (the proof's margin): {int((over > 1e-4).sum())}; largest {over.max() if over.size else 0:.2e} m")
    r = np.array(self_rows).reshape(-1, 3)
    apart = r[:, 2] > 0
    gjk_over, bound_over = (r[apart, 0] - r[apart, 2]), (r[apart, 1] - r[apart, 2])
    print(f"  and {len(r)} self-pair distances: GJK's Convex distance above bvh-bvh by > 1e-6 m: "
          f"{int((gjk_over > 1e-6).sum())}, > 1e-4 m: {int((gjk_over > 1e-4).sum())}, largest "
          f"{gjk_over.max() if gjk_over.size else 0:.2e} m; hull_pair_distances above it by > 1e-6 m: "
          f"{int((bound_over > 1e-6).sum())}")


if __name__ == "__main__":
    main()
