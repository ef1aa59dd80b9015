"""Turn one rendered scene plus its labelled grasp proposals into the network's 8-channel image.

Channel layout of `EncodedScene.x` ([8, H, W] float32):
    0  depth in metres (0 = no return)
    1  (u + 0.5) / W  pixel-centre column coordinate in (0, 1), the same for every scene
    2  (v + 0.5) / H  pixel-centre row coordinate in (0, 1)
    3  proposal approach angle theta in radians at proposal pixels, -1 elsewhere
    4  proposal width sigma in metres at proposal pixels, -1 elsewhere
    5  proposal normal nx at proposal pixels, 0 elsewhere
    6  proposal normal ny at proposal pixels, 0 elsewhere
    7  proposal normal nz at proposal pixels, 0 elsewhere

The coordinate channels give a translation-equivariant FCN access to absolute image position,
which matters because reachability depends on where in the workspace a pixel lies.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N_CHANNELS = 8
CH_DEPTH, CH_U, CH_V, CH_THETA, CH_SIGMA, CH_NX, CH_NY, CH_NZ = range(N_CHANNELS)
NO_PROPOSAL_THETA = -1.0
NO_PROPOSAL_SIGMA = -1.0
UNIT_NORMAL_TOL = 1e-2  # normals are unit vectors; this only catches unnormalised or zero ones


@dataclass(frozen=True)
class EncodedScene:
    x: np.ndarray  # [8, H, W] float32 network input
    y: np.ndarray  # [H, W] uint8, 1 at reachable proposal pixels, 0 elsewhere
    mask: np.ndarray  # [H, W] bool, True at proposal pixels (where y is a real label)


def blank_depth_channel(x: np.ndarray) -> np.ndarray:
    """Zero the depth channel of encoded images x [..., 8, H, W] in place and return x: the input of the
    depth-blanked baseline (`model.blank_depth`), the same in training, evaluation and deployment."""
    if x.ndim < 3 or x.shape[-3] != N_CHANNELS:
        raise ValueError(f"encoded images must have shape [..., {N_CHANNELS}, H, W], got {x.shape}")
    x[..., CH_DEPTH, :, :] = 0.0
    return x


def _as_array(name: str, a, dtype, shape: tuple) -> np.ndarray:
    """Check a per-proposal array's shape (None = any size on that axis) and cast it."""
    arr = np.asarray(a)
    if arr.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, arr.shape)):
        dims = ["m" if s is None else str(s) for s in shape]
        want = f"({dims[0]},)" if len(dims) == 1 else "(" + ", ".join(dims) + ")"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    return arr.astype(dtype, copy=False)


def encode_scene(depth, uv, theta, sigma, normal, reachable) -> EncodedScene:
    """Rasterise m proposals (at most one per pixel) onto the depth image; see the module doc for channels.

    depth: [H, W] metres; uv: [m, 2] int (column u, row v); theta: [m] rad; sigma: [m] m;
    normal: [m, 3] unit normals; reachable: [m] bool labels.
    """
    depth = np.asarray(depth)
    if depth.ndim != 2 or depth.shape[0] < 1 or depth.shape[1] < 1:
        raise ValueError(f"depth must be a non-empty (H, W) image, got shape {depth.shape}")
    depth = depth.astype(np.float32, copy=False)
    if not np.all(np.isfinite(depth)):
        raise ValueError("depth contains NaN or inf; use 0 for pixels with no return")
    h, w = depth.shape

    uv_arr = np.asarray(uv)
    if uv_arr.size == 0:
        uv_arr = uv_arr.reshape(0, 2)
    uv_arr = _as_array("uv", uv_arr, uv_arr.dtype, (None, 2))
    if uv_arr.size and not np.issubdtype(uv_arr.dtype, np.integer):
        raise ValueError(f"uv must be integer pixel indices, got dtype {uv_arr.dtype}")
    uv_arr = uv_arr.astype(np.int64)
    m = uv_arr.shape[0]
    theta = _as_array("theta", theta, np.float32, (m,))
    sigma = _as_array("sigma", sigma, np.float32, (m,))
    normal = _as_array("normal", normal, np.float32, (m, 3))
    reachable = _as_array("reachable", reachable, np.bool_, (m,))
    for name, arr in (("theta", theta), ("sigma", sigma), ("normal", normal)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or inf")
    norm_error = np.abs(np.linalg.norm(normal, axis=1) - 1.0) if m else np.zeros(0)
    if np.any(norm_error > UNIT_NORMAL_TOL):
        i = int(np.argmax(norm_error))
        raise ValueError(f"normal[{i}] = {normal[i].tolist()} is not a unit vector (|n| - 1 = {norm_error[i]:.3g})")

    u, v = uv_arr[:, 0], uv_arr[:, 1]
    out_of_range = (u < 0) | (u >= w) | (v < 0) | (v >= h)
    if np.any(out_of_range):
        i = int(np.flatnonzero(out_of_range)[0])
        raise ValueError(f"uv[{i}] = ({u[i]}, {v[i]}) lies outside the {w}x{h} image "
                         f"(need 0 <= u < {w}, 0 <= v < {h}); {int(out_of_range.sum())} proposal(s) out of range")
    flat = v * w + u
    unique, counts = np.unique(flat, return_counts=True)
    if np.any(counts > 1):
        dup = int(unique[counts > 1][0])
        raise ValueError(f"{int((counts > 1).sum())} pixel(s) hold more than one proposal, e.g. (u, v) = "
                         f"({dup % w}, {dup // w}); the encoding allows at most one proposal per pixel")

    x = np.empty((N_CHANNELS, h, w), dtype=np.float32)
    x[CH_DEPTH] = depth
    x[CH_U] = ((np.arange(w, dtype=np.float32) + 0.5) / w)[None, :]
    x[CH_V] = ((np.arange(h, dtype=np.float32) + 0.5) / h)[:, None]
    x[CH_THETA] = NO_PROPOSAL_THETA
    x[CH_SIGMA] = NO_PROPOSAL_SIGMA
    x[CH_NX:CH_NZ + 1] = 0.0
    x[CH_THETA, v, u] = theta
    x[CH_SIGMA, v, u] = sigma
    x[CH_NX:CH_NZ + 1, v, u] = normal.T  # [3, m]

    y = np.zeros((h, w), dtype=np.uint8)
    y[v, u] = reachable.astype(np.uint8)
    mask = np.zeros((h, w), dtype=bool)
    mask[v, u] = True
    return EncodedScene(x=x, y=y, mask=mask)


def ik_channels(shape: tuple[int, int], uv, q, ok) -> np.ndarray:
    """[J + 1, H, W] float32: each proposal's IK solution at its pixel, q / pi per joint (J channels), and 1
    where IK solved the goal (the last channel); 0 elsewhere and for unsolved goals.

    The extra input of `model.ik_channels`: the configuration the snap path ends in, which the proposal's
    own values give only through an IK map the network would otherwise have to learn. It costs one batched
    IK solve per scene at prediction time (no planner); the collisions along the path remain the scene's.
    uv: [m, 2] int (column u, row v), within the image; q: [m, J] rad; ok: [m] bool."""
    h, w = shape
    uv = np.asarray(uv, dtype=np.int64).reshape(-1, 2)
    m = len(uv)
    q = np.asarray(q, dtype=np.float32)
    if q.ndim != 2 or q.shape[0] != m or q.shape[1] < 1:
        raise ValueError(f"q must have shape (m, J) with m = {m} proposals, got {q.shape}")
    ok = _as_array("ik ok", ok, np.bool_, (m,))
    if not np.all(np.isfinite(q[ok])):
        raise ValueError("q contains NaN or inf for a solved goal")
    u, v = uv[:, 0], uv[:, 1]
    if m and (u.min() < 0 or u.max() >= w or v.min() < 0 or v.max() >= h):
        raise ValueError(f"uv lies outside the {w}x{h} image")
    out = np.zeros((q.shape[1] + 1, h, w), dtype=np.float32)
    solved = np.flatnonzero(ok)
    out[:-1, v[solved], u[solved]] = (q[solved] / np.pi).T
    out[-1, v[solved], u[solved]] = 1.0
    return out
