"""Robot links as spheres that provably cover their convex collision hulls (the solids FCL checks).

Fit (per link, in the link frame): the hull's bounding box is sampled on a grid of spacing h; the
verification set V is every grid point g with max_f (n_f . g - d_f) <= delta, delta = h * sqrt(3) / 2
(the hull's face planes: a superset of the points within delta of the hull). Candidate centres are the
interior grid points c, each with radius d_in(c) + p, where d_in(c) = min_f (d_f - n_f . c) is its
depth inside the (convex) hull and p the protrusion: such a sphere reaches at most p outside the hull.
A greedy cover then repeatedly takes the uncovered point of V that sticks out most and, among the
candidates that cover it with slack delta, the one that covers the most uncovered points.

Why that covers the hull: any hull point x has a grid point g with |x - g| <= delta; the plane values
are 1-Lipschitz and <= 0 at x, so g is in V; g is covered with slack delta, so x is covered.
`coverage_slack` re-checks the property independently (tests use it, and the fit asserts it).
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
import trimesh

from components.disk_cache import load_arrays, store_arrays
from components.resources import RESOURCES

_CACHE = RESOURCES.memo("link-spheres")  # per link hull and fit settings (and on disk)


@dataclass(frozen=True)
class LinkSpheres:
    centers: np.ndarray  # [S, 3] link frame
    radii: np.ndarray  # [S]
    spacing: float  # h of the verification grid
    bound_center: np.ndarray  # [3]: one sphere around all of them (the first broad-phase level)
    bound_radius: float


def _planes(hull: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    normals = np.asarray(hull.face_normals, dtype=np.float64)
    offsets = np.einsum("fi,fi->f", normals, np.asarray(hull.triangles_center, dtype=np.float64))
    return normals, offsets


def verification_points(hull: trimesh.Trimesh, spacing: float) -> np.ndarray:
    """Grid points (spacing h) whose hull plane values are all <= h sqrt(3) / 2: [P, 3]."""
    delta = spacing * np.sqrt(3) / 2
    lo, hi = hull.bounds[0] - delta, hull.bounds[1] + delta
    axes = [np.arange(lo[i], hi[i] + spacing, spacing) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    normals, offsets = _planes(hull)
    keep = np.ones(len(grid), dtype=bool)
    for begin in range(0, len(normals), 64):  # bounded temporaries
        values = grid @ normals[begin : begin + 64].T - offsets[begin : begin + 64]
        keep &= (values <= delta).all(axis=1)
    return grid[keep]


def coverage_slack(points: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """[P] max_i (r_i - |p - c_i|): >= 0 where the point is inside the union of spheres."""
    out = np.full(len(points), -np.inf)
    for begin in range(0, len(points), 8192):
        p = points[begin : begin + 8192]
        d = np.linalg.norm(p[:, None, :] - centers[None], axis=2)
        out[begin : begin + 8192] = (radii[None] - d).max(axis=1)
    return out


def fit_link_spheres(hull: trimesh.Trimesh, protrusion: float = 0.01, spacing: float = 0.004,
                     max_spheres: int = 64) -> LinkSpheres:
    """Spheres covering the convex hull `hull`, each within `protrusion` of it (see the module
    docstring). Deterministic. Needs protrusion > 2 * spacing * sqrt(3) / 2 to reach the corners."""
    from scipy.spatial import cKDTree

    key = (hashlib.sha256(np.asarray(hull.vertices, dtype=np.float64).tobytes()).hexdigest(), protrusion, spacing, max_spheres)
    if key in _CACHE:
        return _CACHE[key]
    cached = _disk_load(key)
    if cached is not None:
        _CACHE[key] = cached
        return cached
    delta = spacing * np.sqrt(3) / 2
    if not protrusion > 2 * delta:
        raise ValueError(f"sphere fit: protrusion {protrusion} must exceed spacing * sqrt(3) = {2 * delta:.4f}")
    points = verification_points(hull, spacing)
    normals, offsets = _planes(hull)
    plane_max = (points @ normals.T - offsets).max(axis=1)  # > 0 outside the hull
    interior = plane_max < 0
    candidates = points[interior]
    if len(candidates) == 0:  # a hull thinner than the grid: use its vertices' centre
        candidates = np.asarray(hull.vertices).mean(0, keepdims=True)
        cand_radius = np.array([np.linalg.norm(points - candidates[0], axis=1).max() + delta])
    else:
        cand_radius = -plane_max[interior] + protrusion
    cand_tree = cKDTree(candidates)
    uncovered = np.ones(len(points), dtype=bool)
    centers, radii = [], []
    reach = float(cand_radius.max())
    while uncovered.any():
        if len(centers) >= max_spheres:
            raise ValueError(f"sphere fit: more than {max_spheres} spheres needed (raise protrusion or max_spheres)")
        open_idx = np.nonzero(uncovered)[0]
        u = open_idx[np.argmax(plane_max[open_idx])]  # the point that sticks out most
        near = np.array(cand_tree.query_ball_point(points[u], reach), dtype=np.int64)
        near = near[np.linalg.norm(candidates[near] - points[u], axis=1) + delta <= cand_radius[near]]
        if near.size == 0:
            raise ValueError("sphere fit: a point cannot be covered (raise protrusion)")
        tree = cKDTree(points[open_idx])
        counts = tree.query_ball_point(candidates[near], cand_radius[near] - delta, return_length=True)
        best = near[np.lexsort((near, -np.asarray(counts)))[0]]  # most covered; ties: lowest index
        c, r = candidates[best], float(cand_radius[best])
        centers.append(c)
        radii.append(r)
        uncovered[open_idx[np.linalg.norm(points[open_idx] - c, axis=1) + delta <= r]] = False
    centers, radii = np.array(centers), np.array(radii) + 1e-6
    slack = coverage_slack(points, centers, radii)
    if not (slack >= delta).all():  # cannot happen by construction; the proof depends on it
        raise AssertionError("sphere fit does not cover its verification points")
    lo, hi = (centers - radii[:, None]).min(0), (centers + radii[:, None]).max(0)
    bound_center = (lo + hi) / 2
    bound_radius = float((np.linalg.norm(centers - bound_center, axis=1) + radii).max()) + 1e-6
    result = LinkSpheres(centers, radii, spacing, bound_center, bound_radius)
    _CACHE[key] = result
    _disk_store(key, result)
    return result


def link_fit_params(hull: trimesh.Trimesh, protrusion: float, protrusion_fraction: float, spacing: float) -> tuple[float, float]:
    """(protrusion, spacing) for one link: the grid at most 1/8 of the hull's smallest extent, the
    protrusion `protrusion_fraction` of that extent, clamped to [2.5 delta, protrusion]."""
    smallest = float(np.min(hull.extents))
    h = min(spacing, smallest / 8)
    delta = h * np.sqrt(3) / 2
    return float(min(protrusion, max(2.5 * delta, protrusion_fraction * smallest))), float(h)


# ---- the disk cache (the fit is a pure function of the hull and the parameters; a few seconds per robot)
_KIND = "spheres-v1"


def _disk_load(key: tuple) -> "LinkSpheres | None":
    data = load_arrays(_KIND, key)
    if data is None:
        return None
    try:
        return LinkSpheres(data["centers"], data["radii"], float(data["spacing"]), data["bound_center"],
                           float(data["bound_radius"]))
    except KeyError:
        return None


def _disk_store(key: tuple, value: "LinkSpheres") -> None:
    store_arrays(_KIND, key, {"centers": value.centers, "radii": value.radii, "spacing": np.float64(value.spacing),
                              "bound_center": value.bound_center, "bound_radius": np.float64(value.bound_radius)})
