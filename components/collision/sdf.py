"""A conservative signed distance field of the environment (obstacle + objects), as a torch grid.

What it gives: lower_bound(x) <= the signed distance from x to the environment, everywhere (positive
outside every mesh, <= 0 inside a closed one), so `lower_bound(c) > r` proves that the ball B(c, r)
touches no environment triangle and lies inside no closed environment mesh.

How (per mesh i, a lower bound lb_i at every grid node g, and the field is min_i lb_i):
- convex closed meshes (the table): lb_i(g) = max over face planes of (n . g - d), which is <= the
  signed distance to a convex solid (exact on the faces' normal cones, smaller near edges);
- other meshes: within `band` of the mesh's box, the distance d_s(g) to surface samples dense enough
  that every surface point is within eps of one (faces subdivided to edges <= eps), so the true distance
  is >= d_s - eps; inside a closed mesh (trimesh `contains`) the node gets -d_s (<= minus the true
  distance); farther out the distance to the mesh's bounding box;
- lookup at any x: nearest grid node g (clamped into the grid), lb(x) = field(g) - |x - g| (the
  signed distance is 1-Lipschitz), raised to the distance from x to the environment's bounding box
  where x is outside that box. No interpolation error to bound: the Lipschitz step |x - g| is exact.
Open (non-watertight) meshes have no inside: their distance is unsigned.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import trimesh


@dataclass(frozen=True)
class SDFParams:
    spacing: float = 0.01  # metres between grid nodes
    pad: float = 0.1  # grid margin around the environment's box
    band: float = 0.05  # non-convex meshes: surface distances computed within this of their box
    sample_edge: float = 0.003  # eps: surface samples dense to this (face edges subdivided to <= eps)


def _box_distance(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.maximum(np.maximum(lo - points, points - hi), 0.0), axis=-1)


def _convex_lower_bound(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    normals = np.asarray(mesh.face_normals, dtype=np.float64)
    offsets = np.einsum("fi,fi->f", normals, np.asarray(mesh.triangles_center, dtype=np.float64))
    planes = np.unique(np.round(np.concatenate([normals, offsets[:, None]], axis=1), 12), axis=0)
    out = np.full(len(points), -np.inf)
    for n0, n1, n2, d in planes:
        np.maximum(out, points[:, 0] * n0 + points[:, 1] * n1 + points[:, 2] * n2 - d, out=out)
    return out


def _dense_samples(mesh: trimesh.Trimesh, eps: float) -> np.ndarray:
    """Surface points such that every point of every face is within eps of one (edges <= eps)."""
    vertices, faces = trimesh.remesh.subdivide_to_size(np.asarray(mesh.vertices, dtype=np.float64),
                                                       np.asarray(mesh.faces), max_edge=eps, max_iter=64)
    return np.asarray(vertices)


def _mesh_lower_bound(mesh: trimesh.Trimesh, points: np.ndarray, params: SDFParams) -> np.ndarray:
    from scipy.spatial import cKDTree

    lo, hi = mesh.bounds
    out = _box_distance(points, lo, hi)
    closed = bool(mesh.is_watertight)
    if closed and mesh.is_convex:
        # Exact-on-faces signed lower bound; outside the box, the box distance is one too.
        planes = _convex_lower_bound(mesh, points)
        return np.where(out > 0, np.maximum(out, planes), planes)
    near = np.nonzero(out <= params.band)[0]
    if near.size:
        tree = cKDTree(_dense_samples(mesh, params.sample_edge))
        d, _ = tree.query(points[near], distance_upper_bound=params.band + params.sample_edge)
        d = np.where(np.isfinite(d), d, params.band + params.sample_edge)  # nothing that close: >= band
        value = np.maximum(d - params.sample_edge, out[near])
        if closed:
            inside_box = np.nonzero(out[near] == 0.0)[0]
            if inside_box.size:
                inside = np.zeros(near.size, dtype=bool)
                inside[inside_box] = mesh.contains(points[near[inside_box]])
                value = np.where(inside, -d, value)
        out[near] = value
    return out


class SceneDistanceField:
    """The grid on a torch device; `lower_bound(x)` for points [..., 3] (see the module docstring)."""

    def __init__(self, values: np.ndarray, origin: np.ndarray, spacing: float, env_lo: np.ndarray, env_hi: np.ndarray,
                 device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32):
        self.shape = tuple(int(n) for n in values.shape)
        self.spacing = float(spacing)
        self.device = torch.device(device)
        # float32 rounding of the stored values: round them down so they stay lower bounds.
        stored = values.astype(np.float32)
        stored = np.where(stored.astype(np.float64) > values, np.nextafter(stored, np.float32(-np.inf)), stored)
        self.values_np = stored
        self.values = torch.as_tensor(stored.reshape(-1), device=self.device, dtype=dtype)
        self.origin = torch.as_tensor(origin, device=self.device, dtype=dtype)
        self.env_lo = torch.as_tensor(env_lo, device=self.device, dtype=dtype)
        self.env_hi = torch.as_tensor(env_hi, device=self.device, dtype=dtype)
        self._max_index = torch.as_tensor(np.array(self.shape) - 1, device=self.device)
        self._strides = torch.as_tensor([self.shape[1] * self.shape[2], self.shape[2], 1], device=self.device)

    @classmethod
    def from_meshes(cls, meshes: list[trimesh.Trimesh], params: SDFParams | None = None, device="cpu") -> "SceneDistanceField":
        params = params or SDFParams()
        meshes = [m for m in meshes if len(m.faces) > 0]
        if not meshes:
            lo = hi = np.zeros(3)
            values = np.full((1, 1, 1), np.inf)
            return cls(values, lo, params.spacing, np.full(3, np.inf), np.full(3, -np.inf), device)
        env_lo = np.min([m.bounds[0] for m in meshes], axis=0)
        env_hi = np.max([m.bounds[1] for m in meshes], axis=0)
        origin = env_lo - params.pad
        shape = np.ceil((env_hi + params.pad - origin) / params.spacing).astype(int) + 1
        axes = [origin[i] + params.spacing * np.arange(shape[i]) for i in range(3)]
        nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        values = np.full(len(nodes), np.inf)
        for mesh in meshes:
            np.minimum(values, _mesh_lower_bound(mesh, nodes, params), out=values)
        return cls(values.reshape(shape), origin, params.spacing, env_lo, env_hi, device)

    def lower_bound(self, points: torch.Tensor) -> torch.Tensor:
        """[..., 3] -> [...]: a lower bound of the signed distance to the environment.

        Written per component: reductions over a last axis of size 3 are slow on CPU."""
        x, y, z = (points - self.origin).unbind(-1)
        h = self.spacing
        ix = torch.round(x / h).clamp(0, self.shape[0] - 1)
        iy = torch.round(y / h).clamp(0, self.shape[1] - 1)
        iz = torch.round(z / h).clamp(0, self.shape[2] - 1)
        dx, dy, dz = x - ix * h, y - iy * h, z - iz * h
        flat = (ix.long() * self.shape[1] + iy.long()) * self.shape[2] + iz.long()
        grid = self.values[flat] - (dx * dx + dy * dy + dz * dz).sqrt()
        lo, hi = self.env_lo - self.origin, self.env_hi - self.origin
        ox = torch.clamp_min(torch.maximum(lo[0] - x, x - hi[0]), 0)
        oy = torch.clamp_min(torch.maximum(lo[1] - y, y - hi[1]), 0)
        oz = torch.clamp_min(torch.maximum(lo[2] - z, z - hi[2]), 0)
        box = (ox * ox + oy * oy + oz * oz).sqrt()
        return torch.where(box > 0, torch.maximum(grid, box), grid)
