"""A conservative signed distance field of the environment (obstacle + objects), as a torch grid.

What it gives: lower_bound(x) <= the signed distance from x to the environment, everywhere (positive
outside every mesh, <= 0 inside a closed one), so `lower_bound(c) > r` proves that the ball B(c, r)
touches no environment triangle and lies inside no closed environment mesh.

How (per mesh i, a lower bound lb_i at every grid node g, and the field is min_i lb_i; every term is
computed per grid axis and broadcast, so a term costs O(nodes), not O(nodes x 3) gathers):
- closed orthogonal meshes (every face normal along an axis: tables, boxes, shelves) are split into
  axis-aligned boxes (the cells between their distinct vertex coordinates, each wholly inside or
  outside, merged greedily); at the nodes lb_i is then exact: outside, the distance to the nearest
  solid box; inside, minus the distance to the nearest empty box or to the bounding box's boundary;
- other convex closed meshes: lb_i(g) = max over face planes of (n . g - d), which is <= the signed
  distance to a convex solid (exact on the faces' normal cones, smaller near edges), raised to the
  distance to the mesh's bounding box outside it;
- other meshes: within `band` of the mesh's box, the distance d_s(g) to surface samples dense enough
  that every surface point is within eps of one (each face cut into similar sub-triangles with edges
  <= eps), so the true distance is >= d_s - eps; inside a closed mesh (trimesh `contains`) the node gets
  -min(d_s, depth in the bounding box); farther out the distance to the mesh's bounding box;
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

from components.embree import contains

Axes = tuple[np.ndarray, np.ndarray, np.ndarray]  # grid node coordinates along x, y, z


@dataclass(frozen=True)
class SDFParams:
    spacing: float = 0.01  # metres between grid nodes
    pad: float = 0.1  # grid margin around the environment's box
    band: float = 0.05  # non-convex meshes: surface distances computed within this of their box
    sample_edge: float = 0.003  # eps: surface samples dense to this (face edges subdivided to <= eps)


def _outer(fx: np.ndarray, fy: np.ndarray, fz: np.ndarray, op) -> np.ndarray:
    return op(op(fx[:, None, None], fy[None, :, None]), fz[None, None, :])


def _box_distance(axes: Axes, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """[nx, ny, nz] distance from every node to the box [lo, hi] (0 inside)."""
    d = [np.maximum(np.maximum(lo[i] - axes[i], axes[i] - hi[i]), 0.0) ** 2 for i in range(3)]
    return np.sqrt(_outer(*d, np.add))


def _box_depth(axes: Axes, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """[nx, ny, nz] distance from every node to the box's boundary, positive inside, <= 0 outside."""
    return _outer(*[np.minimum(axes[i] - lo[i], hi[i] - axes[i]) for i in range(3)], np.minimum)


def _merge_cells(cells: np.ndarray, coords: list[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Greedy cover of the True cells of a [nx, ny, nz] grid by disjoint boxes (grown along x, y, z)."""
    free, boxes, shape = cells.copy(), [], cells.shape
    for i, j, k in np.argwhere(cells):
        if not free[i, j, k]:
            continue
        i1 = i + 1
        while i1 < shape[0] and free[i1, j, k]:
            i1 += 1
        j1 = j + 1
        while j1 < shape[1] and free[i:i1, j1, k].all():
            j1 += 1
        k1 = k + 1
        while k1 < shape[2] and free[i:i1, j:j1, k1].all():
            k1 += 1
        free[i:i1, j:j1, k:k1] = False
        boxes.append((np.array([coords[0][i], coords[1][j], coords[2][k]]),
                      np.array([coords[0][i1], coords[1][j1], coords[2][k1]])))
    return boxes


@dataclass
class OrthogonalSolid:
    """A closed mesh whose faces are all axis-aligned, as boxes: `solid` (their union is the mesh's
    solid) and `holes` (their union is the rest of the mesh's bounding box)."""

    solid: list[tuple[np.ndarray, np.ndarray]]
    holes: list[tuple[np.ndarray, np.ndarray]]
    lo: np.ndarray
    hi: np.ndarray


def orthogonal_boxes(mesh: trimesh.Trimesh, max_cells: int = 20000, closed: bool | None = None) -> OrthogonalSolid | None:
    """The mesh as boxes if it is a closed orthogonal solid, else None. Every cell between consecutive
    distinct vertex coordinates is wholly inside or outside (faces lie on those planes), so one generic
    point per cell decides it; the union's volume is checked against the mesh's. closed: the mesh's
    is_watertight where the caller knows it already."""
    if not (mesh.is_watertight if closed is None else closed) or len(mesh.faces) == 0:
        return None
    if not (np.abs(np.asarray(mesh.face_normals)).max(axis=1) > 1 - 1e-9).all():
        return None
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    coords = [np.unique(vertices[:, i]) for i in range(3)]
    shape = tuple(len(c) - 1 for c in coords)
    if min(shape) < 1 or int(np.prod(shape)) > max_cells:
        return None
    # Generic fractions: a probe on a face diagonal (where ray tests are fragile) is practically impossible.
    probes = [c[:-1] + f * np.diff(c) for c, f in zip(coords, (0.4142135, 0.3183098, 0.5772156))]
    points = np.stack(np.meshgrid(*probes, indexing="ij"), axis=-1).reshape(-1, 3)
    inside = contains(mesh, points).reshape(shape)
    solid = _merge_cells(inside, coords)
    volume = sum(float(np.prod(hi - lo)) for lo, hi in solid)
    if not solid or abs(volume - float(mesh.volume)) > 1e-6 * max(float(mesh.volume), 1e-12):
        return None
    return OrthogonalSolid(solid, _merge_cells(~inside, coords), vertices.min(axis=0), vertices.max(axis=0))


def _orthogonal_lower_bound(shape: OrthogonalSolid, axes: Axes) -> np.ndarray:
    """Exact signed distance at the nodes: outside, to the nearest solid box; inside, minus the distance
    to the nearest hole or to the bounding box's boundary."""
    outside = np.full(tuple(len(a) for a in axes), np.inf)
    for lo, hi in shape.solid:
        np.minimum(outside, _box_distance(axes, lo, hi), out=outside)
    block = [np.nonzero((axes[i] >= shape.lo[i]) & (axes[i] <= shape.hi[i]))[0] for i in range(3)]
    if min(len(b) for b in block) == 0:
        return outside
    sub = tuple(slice(b[0], b[-1] + 1) for b in block)
    sub_axes = tuple(axes[i][sub[i]] for i in range(3))
    depth = np.maximum(_box_depth(sub_axes, shape.lo, shape.hi), 0.0)
    for lo, hi in shape.holes:
        np.minimum(depth, _box_distance(sub_axes, lo, hi), out=depth)
    inner = outside[sub]
    outside[sub] = np.where(inner > 0, inner, -depth)
    return outside


def _convex_lower_bound(mesh: trimesh.Trimesh, axes: Axes) -> np.ndarray:
    normals = np.asarray(mesh.face_normals, dtype=np.float64)
    offsets = np.einsum("fi,fi->f", normals, np.asarray(mesh.triangles_center, dtype=np.float64))
    planes = np.unique(np.round(np.concatenate([normals, offsets[:, None]], axis=1), 12), axis=0)
    out = np.full(tuple(len(a) for a in axes), -np.inf)
    for n0, n1, n2, d in planes:
        np.maximum(out, _outer(axes[0] * n0 - d, axes[1] * n1, axes[2] * n2, np.add), out=out)
    lo, hi = mesh.bounds
    box = _box_distance(axes, lo, hi)
    return np.where(box > 0, np.maximum(box, out), out)


def dense_samples(mesh: trimesh.Trimesh, eps: float) -> np.ndarray:
    """Surface points such that every point of every face is within eps of one: each triangle cut into
    k^2 similar sub-triangles (k = ceil(longest edge / eps)), the lattice of their corners."""
    triangles = np.asarray(mesh.triangles, dtype=np.float64)  # [F, 3, 3]
    longest = np.linalg.norm(triangles - np.roll(triangles, 1, axis=1), axis=2).max(axis=1)
    cuts = np.maximum(np.ceil(longest / eps).astype(np.int64), 1)
    out = [np.asarray(mesh.vertices, dtype=np.float64)]
    for k in np.unique(cuts):
        i, j = np.nonzero(np.add.outer(np.arange(k + 1), np.arange(k + 1)) <= k)
        weights = np.stack([k - i - j, i, j], axis=1) / k  # [P, 3] barycentric
        out.append(np.einsum("pw,fwc->fpc", weights, triangles[cuts == k]).reshape(-1, 3))
    return np.concatenate(out)


def _mesh_lower_bound(mesh: trimesh.Trimesh, axes: Axes, params: SDFParams, frame=None) -> np.ndarray:
    """lb of one mesh (world frame) at the grid's nodes. frame: None, or the mesh in its own frame
    (objects.ObjectFrame): its surface samples, inside test and shape tests are then the object's, built once per
    process (the nodes taken into its frame), instead of this scene's world-frame copy's."""
    from scipy.spatial import cKDTree

    model = frame.model if frame is not None else None
    closed = model.closed if model is not None else bool(mesh.is_watertight)  # the same faces: the same edges
    if closed:
        solid = orthogonal_boxes(mesh, closed=closed)
        if solid is not None:
            return _orthogonal_lower_bound(solid, axes)
        if model.convex if model is not None else mesh.is_convex:
            return _convex_lower_bound(mesh, axes)
    lo, hi = mesh.bounds
    out = _box_distance(axes, lo, hi)
    # The block of nodes within `band` of the box along every axis (a superset of those within band).
    block = [np.nonzero((axes[i] >= lo[i] - params.band) & (axes[i] <= hi[i] + params.band))[0] for i in range(3)]
    if min(len(b) for b in block) == 0:
        return out
    sub = tuple(slice(b[0], b[-1] + 1) for b in block)
    sub_axes = tuple(axes[i][sub[i]] for i in range(3))
    nodes = np.stack(np.meshgrid(*sub_axes, indexing="ij"), axis=-1).reshape(-1, 3)
    box = out[sub].reshape(-1)
    eps = params.sample_edge
    if model is None:
        tree = cKDTree(dense_samples(mesh, eps), leafsize=64, balanced_tree=False, compact_nodes=False)
        inside_mesh, kept, query_nodes = mesh, None, nodes
    else:
        tree, inside_mesh, kept, query_nodes = model.surface_tree(eps), model.mesh, model.intersector, frame.to_object(nodes)
    d, _ = tree.query(query_nodes, distance_upper_bound=params.band + eps)
    value = np.maximum(np.where(np.isfinite(d), d, params.band + eps) - eps, box)  # none that close: >= band
    if closed:
        inside_box = np.nonzero(box == 0.0)[0]
        if inside_box.size:
            inside = np.zeros(len(nodes), dtype=bool)
            inside[inside_box] = contains(inside_mesh, query_nodes[inside_box], kept)
            depth = _box_depth(sub_axes, lo, hi).reshape(-1)
            value = np.where(inside, -np.minimum(d, np.maximum(depth, 0.0)), value)
    out[sub] = value.reshape(tuple(len(a) for a in sub_axes))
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
    def from_meshes(cls, meshes: list[trimesh.Trimesh], params: SDFParams | None = None, device="cpu",
                    frames: list | None = None) -> "SceneDistanceField":
        """meshes: world frame; frames: None, or one entry per mesh, None or the mesh in its own frame
        (objects.ObjectFrame), whose surface samples are then kept per process (_mesh_lower_bound)."""
        params = params or SDFParams()
        from components.collision.objects import nonempty_with_frames

        meshes, frames = nonempty_with_frames(meshes, frames)
        if not meshes:
            lo = hi = np.zeros(3)
            values = np.full((1, 1, 1), np.inf)
            return cls(values, lo, params.spacing, np.full(3, np.inf), np.full(3, -np.inf), device)
        env_lo = np.min([m.bounds[0] for m in meshes], axis=0)
        env_hi = np.max([m.bounds[1] for m in meshes], axis=0)
        origin = env_lo - params.pad
        shape = np.ceil((env_hi + params.pad - origin) / params.spacing).astype(int) + 1
        axes = tuple(origin[i] + params.spacing * np.arange(shape[i]) for i in range(3))
        values = np.full(tuple(shape), np.inf)
        for mesh, frame in zip(meshes, frames):
            np.minimum(values, _mesh_lower_bound(mesh, axes, params, frame), out=values)
        return cls(values, origin, params.spacing, env_lo, env_hi, device)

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
