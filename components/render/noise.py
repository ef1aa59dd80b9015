"""Depth-sensor noise models applied to a clean depth image [H, W] (metres along camera z, 0 = no return).

- `none`: the clean image.
- `kinect`: a structured-light sensor after Handa et al. 2014 ("simkinect"): random pixel shifts with
  bilinear resampling, disparity quantised to sub-pixel steps, the 9x9 dot-pattern invalidation filter
  and the Kinect's depth banding z_cm' = 35130 / round(35130 / round(z_cm) + N(0, 1) / 6 + 0.5).
- `dexnet`: Dex-Net 2.0 / gqcnn's training noise: one multiplicative Gamma factor per image and, with
  probability 0.5, smooth (bicubic-upsampled low-resolution) Gaussian noise on every return.

Every model is a pure function of (depth, params, seed): it draws only from
np.random.default_rng(seed), never invents a return where the clean image has none (0 stays 0), and
returns float32 of the input's shape. The parameters are plain dataclasses built from the Hydra `noise`
subtree; an unknown or bad key raises ValueError naming `noise.<key>`. See docs/noise.md.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np

from components.params import params_from_dict


class _Params:
    """from_dict / to_dict shared by the noise parameter dataclasses."""

    name: str

    @classmethod
    def from_dict(cls, d: Mapping | None):
        d = dict(d or {})
        if d.get("name", cls.name) != cls.name:
            raise ValueError(f"noise.name: {d['name']!r} does not name {cls.__name__} ({cls.name!r})")
        return params_from_dict(cls, d, "noise")

    def to_dict(self) -> dict:
        return asdict(self)

    def _bad(self, name: str, why: str):
        raise ValueError(f"noise.{name}: {why}, got {getattr(self, name)!r}")

    def _positive(self, *names: str):
        for name in names:
            if getattr(self, name) <= 0:
                self._bad(name, "must be positive")


@dataclass(frozen=True)
class KinectParams(_Params):
    name: str = "kinect"
    # Pixel shifts: each pixel resamples the clean image (bilinear) at an offset ~ N(0, shift_std_px) per axis.
    shift_std_px: float = 0.5
    # Disparity d = f * baseline / z in pixels. f = focal_px, times width / reference_width_px when
    # scale_focal_with_width (so every pixel-unit quantity means the same at any resolution; exactly
    # simkinect at 640 px wide). Disparity is quantised to disparity_step_px.
    focal_px: float = 480.0
    scale_focal_with_width: bool = True
    reference_width_px: int = 640
    baseline_m: float = 0.075
    disparity_step_px: float = 0.125
    # Dot-pattern invalidation. The projector's pattern: a fixed pseudo-random binary image (density
    # dot_density, drawn from pattern_seed, the same for every scene). A dot pixel keeps its disparity when,
    # in its window_px x window_px neighbourhood, more than min_valid_fraction of the dots have a return,
    # and more than min_valid_fraction of the dots also lie within inlier_distance_px of the window's mean
    # disparity, the distance weighted by 1 / (inlier_radius_scale * r)^2 at r pixels from the centre (1 at
    # the centre). Every pixel then takes the disparity of the nearest kept dot within fill_radius_px
    # (ties: the dot first in raster order); a pixel with none is no return.
    dot_density: float = 0.2
    pattern_seed: int = 0
    window_px: int = 9
    min_valid_fraction: float = 1.0 / 1.2
    inlier_distance_px: float = 0.1
    inlier_radius_scale: float = 1.2
    fill_radius_px: float = 3.0
    # Banding: z_cm' = C / round(C / round(z_cm) + N(0, 1) * banding_noise_std + banding_offset).
    banding_constant_cm: float = 35130.0
    banding_noise_std: float = 1.0 / 6.0
    banding_offset: float = 0.5
    # The sensor's own width in pixels: a Kinect's 640. Where it is k times the image's width, the model runs
    # on the scene rendered at k times the image's size (k = 4 for a 160x120 image, so every constant means
    # what it means for the real sensor) and each image pixel then takes the median of its k x k block's
    # returns (block_median). 0: the model runs on the image itself (a Kinect-like sensor of the image's
    # resolution, whose 9x9 window spans k times as much of the scene; the only choice before session 25).
    sensor_width_px: int = 640

    def __post_init__(self):
        if self.sensor_width_px < 0:
            self._bad("sensor_width_px", "must be 0 (the image's width) or the sensor's width in pixels")
        self._positive("focal_px", "reference_width_px", "baseline_m", "disparity_step_px", "inlier_distance_px",
                       "inlier_radius_scale", "banding_constant_cm")
        for name in ("shift_std_px", "banding_noise_std", "fill_radius_px"):
            if getattr(self, name) < 0:
                self._bad(name, "must be non-negative")
        if not 0.0 < self.dot_density <= 1.0:
            self._bad("dot_density", "must be in (0, 1]")
        if not 0.0 <= self.min_valid_fraction < 1.0:
            self._bad("min_valid_fraction", "must be in [0, 1)")
        if self.window_px < 1 or self.window_px % 2 == 0:
            self._bad("window_px", "must be an odd positive integer")

    def focal_for_width(self, width: int) -> float:
        return self.focal_px * (width / self.reference_width_px if self.scale_focal_with_width else 1.0)

    def sensor_factor(self, width: int) -> int:
        """k: the sensor's pixels per image pixel along each axis (1 where the model runs at the image's size)."""
        if self.sensor_width_px in (0, width):
            return 1
        if self.sensor_width_px < width or self.sensor_width_px % width:
            raise ValueError(f"noise.sensor_width_px: must be 0 or a multiple of camera.width ({width}), "
                             f"got {self.sensor_width_px!r} (noise.sensor_width_px=0 runs the model at the image's size)")
        return self.sensor_width_px // width


@dataclass(frozen=True)
class DexnetParams(_Params):
    name: str = "dexnet"
    # Per image: depth *= alpha, alpha ~ Gamma(shape = gamma_shape, scale = gamma_scale) (mean 1, std 1/sqrt(1000)).
    gamma_shape: float = 1000.0
    gamma_scale: float = 0.001
    # With probability gp_rate: N(0, gp_sigma_m) on a grid gp_downscale times coarser (ceil), upsampled
    # to the image by spline interpolation of order gp_order (3: bicubic), added where depth > 0.
    gp_rate: float = 0.5
    gp_sigma_m: float = 0.005
    gp_downscale: int = 4
    gp_order: int = 3

    def __post_init__(self):
        self._positive("gamma_shape", "gamma_scale", "gp_downscale")
        if self.gp_sigma_m < 0:
            self._bad("gp_sigma_m", "must be non-negative")
        if not 0.0 <= self.gp_rate <= 1.0:
            self._bad("gp_rate", "must be in [0, 1]")
        if not 0 <= self.gp_order <= 5:
            self._bad("gp_order", "must be a spline order in 0..5")


MODELS = {"kinect": KinectParams, "dexnet": DexnetParams}


def noise_params(config: Mapping) -> KinectParams | DexnetParams | None:
    """The parameters a `noise` config subtree selects (None for `none`)."""
    config = dict(config or {})
    name = config.get("name")
    if name == "none":
        extra = sorted(set(config) - {"name"})
        if extra:
            raise ValueError(f"noise.{extra[0]}: unknown key for noise='none' (it has no parameters)")
        return None
    if name not in MODELS:
        raise ValueError(f"noise.name: {name!r} is not a noise model; choose one of {['none', *MODELS]}")
    return MODELS[name].from_dict(config)


def sensor_factor(config: Mapping, width: int) -> int:
    """The noise model's sensor pixels per image pixel along each axis (1: it runs on the image itself)."""
    params = noise_params(config)
    return params.sensor_factor(width) if isinstance(params, KinectParams) else 1


def block_median(depth: np.ndarray, k: int) -> np.ndarray:
    """[H k, W k] -> [H, W]: each k x k block's median return (the lower middle one of an even count, so a
    value the sensor gave); no return where fewer than half of the block's pixels have one. A median keeps
    depth edges sharp and never blends a surface with the background, as a mean would."""
    hk, wk = depth.shape
    if hk % k or wk % k:
        raise ValueError(f"block_median: {depth.shape} is not a multiple of {k}")
    blocks = depth.reshape(hk // k, k, wk // k, k).transpose(0, 2, 1, 3).reshape(hk // k, wk // k, k * k)
    has_return = blocks > 0
    count = has_return.sum(axis=2)
    ordered = np.sort(np.where(has_return, blocks, np.inf), axis=2)
    middle = np.take_along_axis(ordered, np.maximum(count - 1, 0)[..., None] // 2, axis=2)[..., 0]
    return np.where(2 * count >= k * k, middle, 0.0)


def resolve_noise(config: Mapping) -> dict | None:
    """The noise model's resolved config (every parameter, defaults filled in), or None for `none`."""
    params = noise_params(config)
    return None if params is None else params.to_dict()


# ---------------------------------------------------------------- kinect


def dot_pattern(height: int, width: int, density: float, seed: int) -> np.ndarray:
    """The projector's fixed binary dot pattern [height, width] bool (a pseudo-random stand-in for the
    Kinect's speckle image, which is not redistributed here)."""
    return np.random.default_rng(seed).random((height, width)) < density


def shift_resample(depth: np.ndarray, shift_std_px: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Each pixel samples the image bilinearly at its position plus N(0, std) per axis (clamped to the image).

    Returns (depth [H, W] float64, valid [H, W] bool). A sample is valid only when every pixel it
    interpolates (non-zero weight) has a return, so that no depth is blended with "no return"."""
    from scipy import ndimage  # here: validating a config imports this module, and scipy is slow to import

    h, w = depth.shape
    shifts = rng.normal(0.0, shift_std_px, size=(2, h, w))
    rows, cols = np.mgrid[0:h, 0:w].astype(np.float64)
    coords = [np.clip(rows + shifts[1], 0, h - 1), np.clip(cols + shifts[0], 0, w - 1)]
    has_return = depth > 0
    sampled = ndimage.map_coordinates(np.where(has_return, depth, 0.0).astype(np.float64), coords, order=1,
                                      mode="nearest")
    coverage = ndimage.map_coordinates(has_return.astype(np.float64), coords, order=1, mode="nearest")
    valid = coverage > 1.0 - 1e-9
    return np.where(valid, sampled, 0.0), valid


def quantised_disparity(depth: np.ndarray, valid: np.ndarray, focal_px: float, p: KinectParams) -> np.ndarray:
    """f * b / z rounded to multiples of disparity_step_px; 0 where not valid."""
    disparity = np.divide(focal_px * p.baseline_m, depth, out=np.zeros_like(depth, dtype=np.float64), where=valid)
    return np.where(valid, np.round(disparity / p.disparity_step_px) * p.disparity_step_px, 0.0)


def _offsets(half: int):
    return [(dy, dx) for dy in range(-half, half + 1) for dx in range(-half, half + 1)]


def dot_pattern_filter(disparity: np.ndarray, valid: np.ndarray, p: KinectParams) -> tuple[np.ndarray, np.ndarray]:
    """simkinect's invalidation filter, vectorised over pixels (one array pass per window offset).

    Returns (disparity [H, W], valid [H, W] bool) after the filter and the nearest-dot fill."""
    h, w = disparity.shape
    c = p.window_px // 2
    pattern = dot_pattern(h + 2 * c, w + 2 * c, p.dot_density, p.pattern_seed)  # outside the image: no return
    valid_pad = np.zeros_like(pattern)
    valid_pad[c:c + h, c:c + w] = valid
    disp_pad = np.zeros(pattern.shape, dtype=np.float64)
    disp_pad[c:c + h, c:c + w] = np.where(valid, disparity, 0.0)
    dots_valid = pattern & valid_pad

    def window(a: np.ndarray, dy: int, dx: int) -> np.ndarray:
        return a[c + dy:c + dy + h, c + dx:c + dx + w]

    k = p.window_px

    def window_sum(a: np.ndarray) -> np.ndarray:
        # Integral image: exact for the integer counts, one pass whatever the window size.
        s = np.zeros((a.shape[0] + 1, a.shape[1] + 1), dtype=np.float64 if a.dtype.kind == "f" else np.int64)
        s[1:, 1:] = a.cumsum(0).cumsum(1)
        return s[k:k + h, k:k + w] - s[:h, k:k + w] - s[k:k + h, :w] + s[:h, :w]

    n_dots = window_sum(pattern)
    n_dots_valid = window_sum(dots_valid)
    n_valid = window_sum(valid_pad)
    mean = window_sum(disp_pad) / np.maximum(n_valid, 1)
    n_inliers = np.zeros((h, w), dtype=np.int32)
    for dy, dx in _offsets(c):
        r2 = dy * dy + dx * dx
        # |d - mean| * weight < distance, with weight = 1 / (scale * r)^2 (1 at the centre)
        limit = p.inlier_distance_px * (1.0 if r2 == 0 else p.inlier_radius_scale ** 2 * r2)
        close = np.abs(window(disp_pad, dy, dx) - mean) < limit
        close &= window(dots_valid, dy, dx)
        n_inliers += close
    threshold = p.min_valid_fraction * n_dots
    kept = window(pattern, 0, 0) & valid & (n_dots_valid > threshold) & (n_inliers > threshold)

    # Fill: every pixel takes the disparity of the nearest kept dot within fill_radius_px; among equally near
    # dots the one first in raster order (the order in which simkinect's loop would have written it).
    r = int(math.floor(p.fill_radius_px))
    r2_max = p.fill_radius_px ** 2
    fill = sorted((dy * dy + dx * dx, dy, dx) for dy, dx in _offsets(r) if dy * dy + dx * dx <= r2_max)
    kept_pad = np.zeros((h + 2 * r, w + 2 * r), dtype=bool)
    kept_pad[r:r + h, r:r + w] = kept
    value_pad = np.zeros(kept_pad.shape)
    value_pad[r:r + h, r:r + w] = np.where(kept, disparity, 0.0)
    out = np.zeros((h, w))
    filled = np.zeros((h, w), dtype=bool)
    for _, dy, dx in fill:
        source = kept_pad[r + dy:r + dy + h, r + dx:r + dx + w] & ~filled
        out[source] = value_pad[r + dy:r + dy + h, r + dx:r + dx + w][source]
        filled |= source
    return out, filled


def kinect_banding(depth: np.ndarray, valid: np.ndarray, p: KinectParams, rng: np.random.Generator) -> np.ndarray:
    """z_cm' = C / round(C / round(z_cm) + N(0, 1) * std + offset), in metres; 0 where not valid."""
    noise = rng.standard_normal(depth.shape)
    z_cm = np.round(np.where(valid, depth, 1.0) * 100.0)
    valid = valid & (z_cm > 0)
    k = np.round(p.banding_constant_cm / np.where(valid, z_cm, 1.0) + noise * p.banding_noise_std + p.banding_offset)
    valid = valid & (k > 0)
    return np.where(valid, p.banding_constant_cm / np.where(valid, k, 1.0) / 100.0, 0.0)


def apply_kinect(depth: np.ndarray, p: KinectParams, rng: np.random.Generator) -> np.ndarray:
    focal = p.focal_for_width(depth.shape[1])
    shifted, valid = shift_resample(depth, p.shift_std_px, rng)
    disparity = quantised_disparity(shifted, valid, focal, p)
    disparity, valid = dot_pattern_filter(disparity, valid, p)
    z = np.divide(focal * p.baseline_m, disparity, out=np.zeros_like(disparity), where=valid)
    out = kinect_banding(z, valid, p, rng)
    return np.where(depth > 0, out, 0.0)


# ---------------------------------------------------------------- dexnet


def dexnet_draws(shape: tuple[int, int], p: DexnetParams, rng: np.random.Generator) -> tuple[float, np.ndarray | None]:
    """(alpha, field [H, W] or None): the multiplicative factor and the correlated noise, if drawn."""
    h, w = shape
    alpha = float(rng.gamma(p.gamma_shape, p.gamma_scale))
    if rng.random() >= p.gp_rate:
        return alpha, None
    from scipy import ndimage

    gh, gw = math.ceil(h / p.gp_downscale), math.ceil(w / p.gp_downscale)
    grid = rng.normal(0.0, p.gp_sigma_m, size=(gh, gw))
    field = ndimage.zoom(grid, (h / gh, w / gw), order=p.gp_order, mode="reflect", grid_mode=True)
    assert field.shape == (h, w), (field.shape, (h, w))
    return alpha, field


def apply_dexnet(depth: np.ndarray, p: DexnetParams, rng: np.random.Generator) -> np.ndarray:
    alpha, field = dexnet_draws(depth.shape, p, rng)
    out = depth.astype(np.float64) * alpha
    if field is not None:
        out = out + field
    return np.where(depth > 0, out, 0.0)


# ---------------------------------------------------------------- entry point


def apply_noise(depth: np.ndarray, params: Mapping, seed: int, sensor_depth: np.ndarray | None = None) -> np.ndarray:
    """The noisy image [H, W] float32 for a noise config (`name` plus parameters) and a seed. A Kinect whose
    sensor is k times the image's width (sensor_factor) needs the clean scene at its size too, `sensor_depth`
    [H k, W k]: the model runs there and the result is reduced to [H, W] (block_median), with no return where
    `depth` has none."""
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f"depth must be [H, W], got shape {depth.shape}")
    model = noise_params(params)
    if model is None:
        return depth.astype(np.float32, copy=True)
    rng = np.random.default_rng(seed)

    def cleaned(image):
        return np.where(np.isfinite(image) & (image > 0), image, 0.0).astype(np.float64)

    clean = cleaned(depth)
    if isinstance(model, KinectParams):
        k = model.sensor_factor(depth.shape[1])
        if k == 1:
            noisy = apply_kinect(clean, model, rng)
        else:
            expected = (depth.shape[0] * k, depth.shape[1] * k)
            if sensor_depth is None or np.shape(sensor_depth) != expected:
                raise ValueError(f"noise.sensor_width_px={model.sensor_width_px}: needs the scene rendered at "
                                 f"{expected[1]}x{expected[0]}, got {None if sensor_depth is None else np.shape(sensor_depth)}")
            noisy = np.where(clean > 0, block_median(apply_kinect(cleaned(sensor_depth), model, rng), k), 0.0)
    else:
        noisy = apply_dexnet(clean, model, rng)
    return noisy.astype(np.float32)
