"""The straight joint path as the depth image sees it: input channels for `model.path_channels`.

The errors left at 2,400 varied_tabletop scenes lie between "reachable" and "the straight joint path
collides" on goals IK solves. The path's sweep is a function of the goal's IK solution and the robot (a
fixed start), and whether it meets something is a question about the depth image along that sweep: an
FCN has to learn forward kinematics, the camera projection and the comparison with depth at once. These
channels hand it the raw comparison, no threshold and no collision decision: the robot's spheres (the
same conservative fit as collision=fast and depth_snap) at `samples` configurations evenly along the
path (the start excluded, the goal included), each sphere's centre projected into the image, and there

    gap   = depth at its pixel - centre's depth - radius  (> 0: the sphere lies in front of the surface)
    shell = 1 if the sphere overlaps [surface, surface + shell_depth] along the ray, else 0

(no return, behind the camera or outside the view: gap = +clip, shell = 0). With `footprint` "all", the gap
reads the nearest surface over the sphere's footprint in the image (a square of half-width >= the projected
radius, from min-pooled depth) instead of the centre's pixel alone, so a sphere passing beside a thin
object sees it; gap > 0 then says the whole sphere lies in front of every surface it covers, which is
free space. With "arm", only the arm's spheres read their footprint and the hand's read their centre: near
the goal the hand's footprint covers the grasp target itself, which the hand is meant to touch. Per quarter
of the path:
the smallest gap over its samples and spheres (clipped to +-clip, divided by clip) and the largest share
of the spheres in a shell at one of its samples;
so 2 x `segments` channels at each solved proposal's pixel, 0 elsewhere and for unsolved goals. With
`clearance`, a third group of `segments` channels: per quarter, the smallest 3D clearance of a sphere from the
visible surfaces (the depth planner's occupancy, components/planning/depth.py: voxels of `clearance_voxel`
on every surface and `clearance_thickness` behind it, their Euclidean distance transform) less its radius,
clipped and scaled as the gap. The gap reads along the camera ray, so it misses a surface beside a sphere and
cannot tell a sphere hidden behind an object from one inside it; the clearance is a distance in space, and
space more than `clearance_thickness` behind a surface counts as free, as in the depth planner. Only
the depth image, the camera, the robot and the IK solution go in: what the predictor has at deployment,
no meshes and no planner. A blanked depth image gives every solved proposal gap 1, shell 0.

With `points`, a fourth group says where to look: per quarter, the arm's sphere and the hand's sphere nearest
the surfaces (smallest clearance, or smallest gap without `clearance`; the first of equals), each as its
centre's pixel ((u + 0.5) / W, (v + 0.5) / H, clamped into the image): 4 x `segments` channels, the last of
them, for a network that reads its own features at those pixels (components/learn/fcn.py, path_points); a
per-pixel model reads them as plain numbers.

Cost: the spheres sit in balls of a few neighbours (one link each); a ball whose bound (its anchor's clearance or
the nearest return around its anchor's pixel, less its reach) already shows every sphere's value clipped at a
configuration is left out of that lookup, so the channels are the same values computed with fewer lookups
(path_channel_values(bounds=False) computes every sphere's, the reference the tests hold them to)."""
from __future__ import annotations

import numpy as np
import torch

from components.learn.path_params import FOOTPRINT_MODES, PathChannelParams  # noqa: F401  (re-exported)


# half-widths (pixels) of the min-pooled depth images the footprint gap reads: a sphere reads the first one at
# least as wide as its projected radius (conservative: never narrower than the sphere)
FOOTPRINT_HALF_WIDTHS = (0, 1, 2, 3, 4, 6, 8, 11, 16, 23, 32, 45, 64)
# path configurations a chunk: [1024, S] tensors of ~290 spheres, ~1.2 MB each. Chunks are a speed setting only (every
# value is a sphere's own or an exact minimum): 1024 runs the main job's path tasks in 0.155 s against 0.18 at 256, fewer
# launches of the same ops; 2048 gains no more (docs/benchmarks.md, session 32)
PATH_CHUNK_CONFIGS = 1024
# Bounds that skip lookups (the same values, fewer of them): metres and pixels left to float32 rounding where a
# bound decides that a ball's spheres all have their value clipped; the balls' largest reach (metres); the pooled
# depth levels the gap bound reads (the nearest return within at most 23 pixels of a ball's anchor)
BOUND_SLACK = 1e-4
BALL_REACH = 0.08
GAP_BOUND_LEVELS = 10
# a bound that leaves more than this share of a chunk's spheres to compute costs more than it saves (its own work
# and the gathers): that lookup then computes every sphere for the rest of the image
BOUND_KEEP_LIMIT = 0.6


class _SphereBalls:
    """The robot's spheres in balls, each a few neighbouring spheres of one link around one of them (its anchor), for
    bounds that skip a ball at a configuration where none of its spheres can change a clipped minimum: anchor [B]
    (indices into the spheres), reach [B] (the farthest sphere centre from the anchor plus BOUND_SLACK: a rigid
    distance, one link), radius [B] (the ball's largest sphere), sphere_ball [S]. Farthest-point clusters of at most
    `target` metres per link: the bounds loosen with the reach, and cost more with the number of balls (0.08 m:
    31 balls for the Panda's 289 spheres)."""

    def __init__(self, robot, target: float):
        self.target = target
        names = np.array(robot.sphere_links)
        local = torch.cat([points for _, points in robot.groups]).double().cpu()  # [S, 3], one frame per link
        radii = robot.radii.double().cpu()
        sphere_ball = np.empty(len(names), dtype=np.int64)
        anchor, reach, radius = [], [], []
        for link in dict.fromkeys(names.tolist()):
            rows = np.flatnonzero(names == link)
            apart = torch.cdist(local[rows], local[rows])  # [k, k]
            chosen = [int(apart.amax(dim=1).argmin())]  # the link's most central sphere first
            while True:  # farthest-point clustering: the next anchor is the sphere farthest from every anchor
                nearest = apart[:, chosen].amin(dim=1)
                if float(nearest.max()) <= target:
                    break
                chosen.append(int(nearest.argmax()))
            member = apart[:, chosen].argmin(dim=1).numpy()
            for b, a in enumerate(chosen):
                inside = member == b
                sphere_ball[rows[inside]] = len(anchor)
                anchor.append(int(rows[a]))
                reach.append(float(apart[inside, a].max()))
                radius.append(float(radii[rows[inside]].max()))
        device, dtype = robot.radii.device, robot.radii.dtype
        self.anchor = torch.as_tensor(anchor, device=device)
        self.reach = torch.as_tensor(reach, device=device, dtype=dtype) + BOUND_SLACK
        self.radius = torch.as_tensor(radius, device=device, dtype=dtype)
        self.sphere_ball = torch.as_tensor(sphere_ball, device=device)


def _sphere_balls(robot) -> _SphereBalls:
    """The robot's balls, built once per robot (and again if BALL_REACH changed)."""
    balls = getattr(robot, "_path_sphere_balls", None)
    if balls is None or balls.target != BALL_REACH:
        balls = robot._path_sphere_balls = _SphereBalls(robot, BALL_REACH)
    return balls


def _gap_clipped_balls(far_pooled, anchors, balls, rot, origin, camera, clip):
    """[n, B] bool: balls whose every sphere has gap >= clip at the configuration, hence shell 0 (footprint "none").
    anchors [n, B, 3] world; far_pooled [levels, H, W] (_min_pooled_depth). A sphere of a ball (anchor a, reach rho,
    largest radius r) has z <= z_a + rho, and its centre's pixel lies within k of the anchor's, k = floor(f rho
    (z_a + |x_a|) / (z_a (z_a - rho))) + 1 (the projection's spread, +1 for the floors); so its gap is at least the
    nearest return within k of the anchor's pixel less z_a + rho + r, and a sphere outside the view or without a
    return has gap = clip anyway."""
    n_levels, h, w = far_pooled.shape
    cam = (anchors - origin) @ rot
    x, y, z = cam[..., 0], cam[..., 1], cam[..., 2]
    reach = balls.reach[None]
    depth_ok = z - reach > 0.05  # the whole ball well in front of the camera
    zs = torch.where(depth_ok, z, torch.ones_like(z))
    scale = reach / (zs * (zs - torch.where(depth_ok, reach, torch.zeros_like(reach))))
    spread = torch.maximum(camera.fx * (zs + x.abs()), camera.fy * (zs + y.abs())) * scale
    k = torch.floor(spread + 1e-3) + 1
    widths = torch.as_tensor(FOOTPRINT_HALF_WIDTHS, dtype=k.dtype, device=k.device)
    level = torch.searchsorted(widths, k.contiguous())
    usable = depth_ok & (level < n_levels)
    # the anchor's pixel clamped into the image: the square around it still covers the ball's pixels inside it
    u = torch.floor(x / zs * camera.fx + camera.cx).clamp(-1, w).long().clamp(0, w - 1)
    v = torch.floor(y / zs * camera.fy + camera.cy).clamp(-1, h).long().clamp(0, h - 1)
    nearest = far_pooled.reshape(-1)[(level.clamp_max(n_levels - 1) * h + v) * w + u]
    return usable & (nearest - z - reach - balls.radius[None] >= clip + BOUND_SLACK)


def _min_pooled_depth(image, levels: int = len(FOOTPRINT_HALF_WIDTHS)):
    """[levels, H, W]: the nearest return within each of the first `levels` FOOTPRINT_HALF_WIDTHS squares around
    every pixel (inf: none). A square's minimum is separable (rows, then columns), and each level is the previous
    one pooled over the difference of their half-widths (a minimum of minima: the same values), so
    O(H W max width) in all rather than O(H W sum of widths)."""
    import torch.nn.functional as F

    far = torch.where(image > 0, image, torch.full_like(image, float("inf")))[None, None]
    out, previous, pooled = [], 0, far
    for k in FOOTPRINT_HALF_WIDTHS[:levels]:
        step = k - previous
        if step:
            rows = -F.max_pool2d(-pooled, (1, 2 * step + 1), stride=1, padding=(0, step))
            pooled = -F.max_pool2d(-rows, (2 * step + 1, 1), stride=1, padding=(step, 0))
        out.append(pooled[0, 0])
        previous = k
    return torch.stack(out)


def _nearest_surface_over_footprint(pooled, u, v, z, radius, inside, camera):
    """The nearest return over each sphere's footprint: pooled [L, H, W] (_min_pooled_depth), u, v, z [N, S]
    (pixel and camera depth of the centres), radius [1, S]; only where inside. Returns (depth [N, S], seen
    [N, S] bool: some pixel of the footprint has a return)."""
    n_levels, h, w = pooled.shape
    rho = radius * max(camera.fx, camera.fy) / torch.where(inside, z, torch.ones_like(z))  # projected radius, px
    widths = torch.as_tensor(FOOTPRINT_HALF_WIDTHS, dtype=rho.dtype, device=rho.device)
    level = torch.searchsorted(widths, rho.contiguous()).clamp_max(n_levels - 1)
    index = (level * h + v.clamp(0, h - 1)) * w + u.clamp(0, w - 1)
    near = torch.where(inside, pooled.reshape(-1)[index], torch.full_like(z, float("inf")))
    seen = torch.isfinite(near)
    return torch.where(seen, near, torch.zeros_like(near)), seen


def fill_depth_holes(depth: np.ndarray, window: int) -> np.ndarray:
    """depth [H, W] (0 = no return) with its holes filled: a pixel without a return that the closing of the
    returns' mask (a window x window square) covers, i.e. one enclosed by returns within the window, takes the
    nearest (smallest) depth among the returns in its window; open no-return regions wider than the window (the
    background beyond a table) stay empty. Nearest, so that a hole at an object's edge reads as the object (the
    conservative side for clearance)."""
    from scipy.ndimage import binary_closing, minimum_filter

    depth = np.asarray(depth, dtype=np.float32)
    valid = depth > 0
    if window <= 1 or valid.all() or not valid.any():
        return depth
    pad = window // 2  # closing near the image border: pad with returns' mask values mirrored, not with holes
    closed = binary_closing(np.pad(valid, pad, mode="edge"), structure=np.ones((window, window), dtype=bool))
    holes = closed[pad:-pad, pad:-pad] & ~valid
    nearest = minimum_filter(np.where(valid, depth, np.float32(np.inf)), size=window, mode="nearest")
    fill = holes & np.isfinite(nearest)
    out = depth.copy()
    out[fill] = nearest[fill]
    return out


def path_channels(depth: np.ndarray, camera, robot, q_start, uv, q, ok,
                  params: PathChannelParams | None = None) -> np.ndarray:
    """[params.n_channels, H, W] float32 (see the module doc): path_channel_values at each proposal's pixel."""
    params = params or PathChannelParams()
    depth = np.asarray(depth)
    out = np.zeros((params.n_channels, *depth.shape[-2:]), dtype=np.float32)
    place_path_values(out, uv, path_channel_values(depth, camera, robot, q_start, uv, q, ok, params))
    return out


def place_path_values(out: np.ndarray, uv, values: np.ndarray) -> None:
    """Write each proposal's path channel values (values [m, C]) at its pixel (uv [m, 2], column and row) of out
    [C, H, W], in place; the other pixels are left as they are."""
    uv = np.asarray(uv, dtype=np.int64).reshape(-1, 2)
    out[:, uv[:, 1], uv[:, 0]] = np.asarray(values).T


def path_channel_values(depth: np.ndarray, camera, robot, q_start, uv, q, ok,
                        params: PathChannelParams | None = None, bounds: bool = True) -> np.ndarray:
    """[m, params.n_channels] float32: each proposal's path channels (see the module doc; 0 for a goal without
    IK solution). depth [H, W] metres (0 = no return); camera: its intrinsics and world_from_camera; robot: a
    components.planning.depth.DepthRobot (spheres and model); q_start [J]; uv [m, 2] int (column, row) inside
    the image; q [m, J] rad; ok [m] bool. bounds=False: every sphere's values are computed (the same values:
    the reference that the bounds' skipping is tested against)."""
    params = params or PathChannelParams()
    depth = np.asarray(depth, dtype=np.float32)
    if params.hole_window:
        depth = fill_depth_holes(depth, params.hole_window)
    h, w = depth.shape
    uv = np.asarray(uv, dtype=np.int64).reshape(-1, 2)
    q = np.asarray(q, dtype=np.float32)
    ok = np.asarray(ok, dtype=bool)
    if q.ndim != 2 or len(q) != len(uv) or ok.shape != (len(uv),):
        raise ValueError(f"path channels: q {q.shape} and ok {ok.shape} must have one row per proposal ({len(uv)})")
    if len(uv) and (uv[:, 0].min() < 0 or uv[:, 0].max() >= w or uv[:, 1].min() < 0 or uv[:, 1].max() >= h):
        raise ValueError(f"path channels: uv lies outside the {w}x{h} image")
    out = np.zeros((len(uv), params.n_channels), dtype=np.float32)
    solved = np.flatnonzero(ok)
    if not solved.size:
        return out
    if not np.isfinite(q[solved]).all():
        raise ValueError("path channels: q contains NaN or inf for a solved goal")
    model = robot.model
    dtype = model.dtype
    n, per = len(solved), params.samples // params.segments
    gap_min = np.empty((n, params.segments), dtype=np.float32)
    shell_share = np.empty((n, params.segments), dtype=np.float32)

    def clipped_min(values):  # [c, segments, ...] -> [c, segments]: each part's smallest, clipped to +-clip, / clip
        return (values.amin(dim=2).clamp(-params.clip, params.clip) / params.clip).cpu().numpy()

    with torch.no_grad():
        fractions = torch.arange(1, params.samples + 1, dtype=torch.float64) / params.samples  # [K]
        start = torch.as_tensor(np.asarray(q_start, dtype=np.float64).reshape(1, 1, -1))
        world_from_camera = torch.as_tensor(np.asarray(camera.world_from_camera), dtype=dtype, device=model.device)
        rot, origin = world_from_camera[:3, :3], world_from_camera[:3, 3]
        image = torch.as_tensor(depth, device=model.device, dtype=dtype)
        flat_image = image.reshape(-1)
        radius = robot.radii.to(dtype)[None]  # [1, S]
        if params.footprint != "none":
            pooled = _min_pooled_depth(image)  # once per image, shared by every chunk
            # the spheres that read their footprint: all, or the arm's only (the hand's read their centre)
            wide = (torch.ones_like(robot.gripper_mask) if params.footprint == "all" else ~robot.gripper_mask)[None]
        # proposals in chunks: the [chunk K, S] tensors stay small (S is ~290 spheres for the Panda)
        chunk = max(1, PATH_CHUNK_CONFIGS // params.samples)

        def chunk_centers(lo: int):  # [c K, S, 3] world centres of the spheres along the chunk's paths
            goal = torch.as_tensor(q[solved[lo:lo + chunk]].astype(np.float64))[:, None]  # [c, 1, J]
            configs = (start + fractions[None, :, None] * (goal - start)).reshape(-1, q.shape[1])  # [c K, J]
            return model.points_on_links(configs.to(device=model.device, dtype=dtype), robot.groups)

        occupancy, kept = None, {}
        if params.clearance:
            from components.planning.depth import DepthOccupancy, DepthSnapParams

            # the surfaces within clip of some sphere are all the clipped clearance can see: the grid spans the
            # box of this image's path spheres grown by that much (a table's far end stays out of it)
            lows, highs = [], []
            for lo in range(0, n, chunk):
                kept[lo] = chunk_centers(lo)
                lows.append(kept[lo].amin(dim=1).amin(dim=0))  # the same minimum, in a faster order
                highs.append(kept[lo].amax(dim=1).amax(dim=0))
            margin = float(radius.max()) + params.clip + params.clearance_voxel
            crop = ((torch.stack(lows).amin(0) - margin).cpu().numpy(), (torch.stack(highs).amax(0) + margin).cpu().numpy())
            occupancy = DepthOccupancy(depth, camera, DepthSnapParams(voxel=params.clearance_voxel,
                                                                      thickness=params.clearance_thickness, pad=0.0),
                                       device=model.device, dtype=dtype, crop=crop)
            clearance_min = np.empty((n, params.segments), dtype=np.float32)
        if params.points:
            point_xy = np.empty((n, params.segments, 2, 2), dtype=np.float32)  # [n, quarter, arm | hand, (u', v')]
        # A ball whose bound shows every sphere's gap (or clearance) clipped at a configuration adds nothing to the
        # clipped minima, nor to the shell share: its spheres are left out of those lookups (the same values; on
        # tabletop_mugs 26% of the gaps and 37% of the clearances are computed; on varied_tabletop's clutter 67% and
        # 79%, where the bounds cost more than they save: see BOUND_KEEP_LIMIT). The fourth group reads every
        # sphere's value (its argmin), so it computes them all.
        skip = bounds and not params.points
        gap_bound = skip and params.footprint == "none"
        clear_bound = skip and occupancy is not None
        if skip:
            balls = _sphere_balls(robot)
            if gap_bound:
                far_pooled = _min_pooled_depth(image, GAP_BOUND_LEVELS)
        flat_radius_all = radius.expand(chunk * params.samples, radius.shape[1]).reshape(-1)  # a chunk's points' radii
        points_at = (lambda rows, values: values if rows is None else values.index_select(0, rows))  # noqa: E731
        for lo in range(0, n, chunk):
            centers = kept.pop(lo) if lo in kept else chunk_centers(lo)  # [c K, S, 3]
            c = centers.shape[0] // params.samples
            n_points = centers.shape[0] * centers.shape[1]
            flat_centers = centers.reshape(-1, 3)
            flat_radius = flat_radius_all[:n_points]
            gap_rows = clear_rows = None  # the flat points whose values are computed (None: all)
            if gap_bound or clear_bound:
                anchors = centers[:, balls.anchor]  # [c K, B, 3]
            if gap_bound:
                clipped = _gap_clipped_balls(far_pooled, anchors, balls, rot, origin, camera, params.clip)
                gap_rows = torch.nonzero(~clipped.index_select(1, balls.sphere_ball).reshape(-1)).squeeze(1)
                if gap_rows.numel() > BOUND_KEEP_LIMIT * n_points:
                    gap_rows, gap_bound = None, False
            if clear_bound:
                bound = occupancy.clearance_bound(anchors, balls.reach[None].expand(anchors.shape[:2]))
                clipped = bound - balls.radius[None] >= params.clip + BOUND_SLACK
                clear_rows = torch.nonzero(~clipped.index_select(1, balls.sphere_ball).reshape(-1)).squeeze(1)
                if clear_rows.numel() > BOUND_KEEP_LIMIT * n_points:
                    clear_rows, clear_bound = None, False
            r = points_at(gap_rows, flat_radius)
            cam = (points_at(gap_rows, flat_centers) - origin) @ rot  # camera frame: R^T (p - t), row vectors
            z = cam[..., 2]
            front = z > 1e-3
            zs = torch.where(front, z, torch.ones_like(z))
            u = torch.floor(cam[..., 0] / zs * camera.fx + camera.cx).long()
            v = torch.floor(cam[..., 1] / zs * camera.fy + camera.cy).long()
            inside = front & (u >= 0) & (u < w) & (v >= 0) & (v < h)
            surface = torch.where(inside, flat_image[v.clamp(0, h - 1) * w + u.clamp(0, w - 1)], torch.zeros_like(z))
            seen = surface > 0  # inside the view, with a return
            if params.footprint != "none":
                near, near_seen = _nearest_surface_over_footprint(pooled, u, v, z, r, inside, camera)
                wide_at = points_at(gap_rows, wide.expand(centers.shape[:2]).reshape(-1))
                nearest, nearest_seen = torch.where(wide_at, near, surface), torch.where(wide_at, near_seen, seen)
            else:
                nearest, nearest_seen = surface, seen
            gap = torch.where(nearest_seen, nearest - z - r, torch.full_like(z, params.clip))
            shell = seen & (z + r >= surface) & (z - r <= surface + params.shell_depth)
            if gap_rows is not None:  # the balls left out: gap clipped, no sphere in a shell
                gap = torch.full((n_points,), params.clip, dtype=dtype, device=gap.device).index_put_((gap_rows,), gap)
                shell = torch.zeros(n_points, dtype=torch.bool, device=shell.device).index_put_((gap_rows,), shell)
            gap = gap.reshape(c, params.segments, -1)
            shell = shell.reshape(c, params.segments, per, -1)
            gap_min[lo:lo + c] = clipped_min(gap)
            shell_share[lo:lo + c] = shell.to(dtype).mean(dim=3).amax(dim=2).cpu().numpy()  # the worst sample's share
            clear = None
            if occupancy is not None:
                clear = occupancy.clearance(points_at(clear_rows, flat_centers)) - points_at(clear_rows, flat_radius)
                if clear_rows is not None:
                    clear = torch.full((n_points,), params.clip, dtype=dtype, device=clear.device).index_put_(
                        (clear_rows,), clear)
                clear = clear.reshape(c, params.segments, -1)
                clearance_min[lo:lo + c] = clipped_min(clear)
            if params.points:  # the arm's and the hand's sphere nearest the surfaces, per quarter: their pixels
                near = clear if clear is not None else gap  # [c, segments, per S]
                for part, spheres in enumerate((~robot.gripper_mask, robot.gripper_mask)):
                    chosen = torch.where(spheres.repeat(per)[None, None], near, torch.full_like(near, float("inf")))
                    index = chosen.argmin(dim=2, keepdim=True)  # [c, segments, 1]: the first of equals
                    for axis, (coord, size) in enumerate(((u, w), (v, h))):
                        at = coord.reshape(c, params.segments, -1).gather(2, index)[..., 0].clamp(0, size - 1)
                        point_xy[lo:lo + c, :, part, axis] = ((at.to(torch.float64) + 0.5) / size).cpu().numpy()
    out[solved, : params.segments] = gap_min
    out[solved, params.segments:2 * params.segments] = shell_share
    if params.clearance:
        out[solved, 2 * params.segments:3 * params.segments] = clearance_min
    if params.points:  # the last 2 n_points channels: (u', v') of point 2 quarter + (0 arm, 1 hand)
        out[solved, params.n_channels - 2 * params.n_points:] = point_xy.reshape(n, -1)
    return out
