import math

import re

import numpy as np
import pytest
import yaml
from scipy import ndimage

from components.render import noise as N
from tests.conftest import CONF

H, W = 120, 160


def _step_scene() -> np.ndarray:
    """A wall at 1 m with a 40 x 40 px block at 0.6 m in front of it and a no-return patch."""
    depth = np.full((H, W), 1.0, np.float32)
    depth[40:80, 60:100] = 0.6
    depth[5:15, 5:25] = 0.0
    return depth


def _image_sized(name: str) -> dict:
    """A model's config that runs on the given image itself (kinect: sensor_width_px 0, not the 640 px sensor)."""
    return {"name": name, "sensor_width_px": 0} if name == "kinect" else {"name": name}


KINECT_AT_IMAGE = _image_sized("kinect")


def _config(name: str) -> dict:
    cfg = yaml.safe_load((CONF / "noise" / f"{name}.yaml").read_text())
    cfg.pop("defaults", None)  # the option's schema (pipeline/schema.py), not a noise setting
    return cfg


# ---------------------------------------------------------------- params


@pytest.mark.parametrize("name", ["kinect", "dexnet"])
def test_yaml_lists_every_parameter_and_resolves_to_itself(name):
    cfg = _config(name)
    params = N.noise_params(cfg)
    assert params.to_dict() == cfg  # every dataclass field is a config key, with the same default
    assert N.resolve_noise({"name": name}) == cfg


def test_none_resolves_to_null_and_returns_the_clean_image():
    assert N.resolve_noise(_config("none")) is None
    depth = _step_scene()
    out = N.apply_noise(depth, {"name": "none"}, 0)
    assert out.dtype == np.float32 and np.array_equal(out, depth) and out is not depth


@pytest.mark.parametrize("cfg, where", [
    ({"name": "kinect", "foo": 1}, "noise: unknown keys ['foo']"),
    ({"name": "dexnet", "gamma_shap": 1}, "noise: unknown keys ['gamma_shap']"),
    ({"name": "none", "gp_rate": 0.5}, "noise.gp_rate"),
    ({"name": "kinect", "window_px": 8}, "noise.window_px"),
    ({"name": "kinect", "window_px": 9.5}, "noise.window_px"),
    ({"name": "kinect", "scale_focal_with_width": "yes"}, "noise.scale_focal_with_width"),
    ({"name": "dexnet", "gp_rate": 1.5}, "noise.gp_rate"),
    ({"name": "dexnet", "gamma_shape": -1.0}, "noise.gamma_shape"),
    ({"name": "dexnet", "gp_sigma_m": "big"}, "noise.gp_sigma_m"),
    ({"name": "gauss"}, "noise.name"),
    ({"name": "kinect", "sensor_width_px": -640}, "noise.sensor_width_px"),
    ({"name": "kinect", "sensor_width_px": 400}, "noise.sensor_width_px"),  # not a multiple of the 160 px image
    ({"name": "kinect", "sensor_width_px": 80}, "noise.sensor_width_px"),  # coarser than the image
])
def test_bad_keys_and_values_name_the_key(cfg, where):
    with pytest.raises(ValueError, match=re.escape(where)):
        N.apply_noise(_step_scene(), cfg, 0)


def test_focal_scales_with_width_unless_told_not_to():
    p = N.KinectParams()
    assert p.focal_for_width(640) == 480.0 and p.focal_for_width(160) == 120.0
    assert N.KinectParams(scale_focal_with_width=False).focal_for_width(160) == 480.0


# ---------------------------------------------------------------- every model


@pytest.mark.parametrize("name", ["kinect", "dexnet"])
def test_deterministic_per_seed_and_seeds_differ(name):
    depth = _step_scene()
    a, b = N.apply_noise(depth, _image_sized(name), 7), N.apply_noise(depth, _image_sized(name), 7)
    assert np.array_equal(a, b)
    others = [N.apply_noise(depth, _image_sized(name), s) for s in (8, 9, 2**62 + 5)]
    assert all(not np.array_equal(a, o) for o in others)


@pytest.mark.parametrize("name", ["kinect", "dexnet"])
@pytest.mark.parametrize("shape, dtype", [((48, 64), np.float32), ((37, 53), np.float64), ((480, 640), np.float32)])
def test_shape_and_dtype(name, shape, dtype):
    depth = np.random.default_rng(0).uniform(0.5, 1.5, shape).astype(dtype)
    out = N.apply_noise(depth, _image_sized(name), 3)
    assert out.shape == shape and out.dtype == np.float32 and np.isfinite(out).all()


@pytest.mark.parametrize("name", ["kinect", "dexnet"])
def test_zeros_stay_zero(name):
    rng = np.random.default_rng(1)
    depth = _step_scene()
    depth[rng.random(depth.shape) < 0.05] = 0.0  # scattered holes too
    for seed in range(5):
        out = N.apply_noise(depth, _image_sized(name), seed)
        assert (out[depth == 0] == 0).all()
        assert (out >= 0).all()


# ---------------------------------------------------------------- dexnet


def test_dexnet_statistics_over_seeds():
    p = N.DexnetParams()
    n = 1000
    alphas, fields = [], []
    for seed in range(n):
        alpha, field = N.dexnet_draws((48, 64), p, np.random.default_rng(seed))
        alphas.append(alpha)
        if field is not None:
            assert field.shape == (48, 64)
            fields.append(field)
    alphas = np.asarray(alphas)
    assert abs(alphas.mean() - 1.0) < 3 * (1 / math.sqrt(1000)) / math.sqrt(n)  # mean k * theta = 1
    assert alphas.std() == pytest.approx(1 / math.sqrt(1000), rel=0.1)  # std sqrt(k) * theta
    assert abs(len(fields) / n - 0.5) < 0.05  # applied with probability 0.5 (binomial sd 0.016)
    fields = np.asarray(fields)
    # N(0, 5 mm) on the coarse grid; the bicubic upsampling smooths between grid points (measured 0.88 sigma).
    assert 0.8 * 0.005 < fields.std() < 1.0 * 0.005
    assert abs(fields.mean()) < 2e-4
    # Correlated: neighbours nearly equal, a coarse cell or more apart nearly independent.
    near = np.corrcoef(fields[:, 20, 30], fields[:, 20, 31])[0, 1]
    apart = np.corrcoef(fields[:, 20, 30], fields[:, 20, 38])[0, 1]
    assert near > 0.8 and abs(apart) < 0.2


def test_dexnet_is_scale_times_depth_plus_field_where_depth_positive():
    depth = _step_scene()
    p = N.DexnetParams()
    applied = 0
    for seed in range(6):
        alpha, field = N.dexnet_draws(depth.shape, p, np.random.default_rng(seed))
        out = N.apply_noise(depth, {"name": "dexnet"}, seed)
        expected = depth.astype(np.float64) * alpha + (0 if field is None else field)
        expected[depth == 0] = 0
        np.testing.assert_allclose(out, expected, atol=1e-6)
        applied += field is not None
    assert 0 < applied < 6


def test_dexnet_gp_rate_bounds():
    depth = _step_scene()
    ratio = N.apply_noise(depth, {"name": "dexnet", "gp_rate": 0.0}, 0) / np.where(depth > 0, depth, 1)
    assert np.ptp(ratio[depth > 0]) < 1e-6  # one factor per image, nothing else
    out = N.apply_noise(depth, {"name": "dexnet", "gp_rate": 1.0, "gamma_shape": 1e9, "gamma_scale": 1e-9}, 0)
    assert 0.003 < np.std((out - depth)[depth > 0]) < 0.006


# ---------------------------------------------------------------- kinect


def test_kinect_values_lie_on_the_banding_ladder():
    """z' = C / k cm for an integer k, so 351.30 / z (metres) is an integer at every return."""
    depth = _step_scene()
    yy = np.arange(H)[:, None] * np.ones(W)
    depth = np.where(depth > 0, depth + 0.002 * yy, 0).astype(np.float32)  # a range of depths
    out = N.apply_noise(depth, KINECT_AT_IMAGE, 0)
    k = 351.30 / out[out > 0].astype(np.float64)
    assert np.abs(k - np.round(k)).max() < 1e-3  # float32 rounding only; the rungs are 1 apart
    assert len(np.unique(np.round(k))) > 10


def test_kinect_disparity_is_quantised_to_eighth_pixels():
    p = N.KinectParams()
    depth = np.random.default_rng(0).uniform(0.5, 2.0, (H, W))
    valid = np.ones((H, W), bool)
    disparity = N.quantised_disparity(depth, valid, p.focal_for_width(W), p)
    np.testing.assert_allclose(disparity * 8, np.round(disparity * 8), atol=1e-9)
    np.testing.assert_allclose(disparity, 120 * 0.075 / depth, atol=1 / 16 + 1e-12)
    # the filter keeps values from the same ladder
    kept, ok = N.dot_pattern_filter(disparity, valid, p)
    np.testing.assert_allclose(kept[ok] * 8, np.round(kept[ok] * 8), atol=1e-9)


def test_kinect_invalidates_depth_discontinuities_and_keeps_flat_surfaces():
    depth = _step_scene()
    block = np.zeros((H, W), bool)
    block[40:80, 60:100] = True
    edge = ndimage.binary_dilation(block, iterations=2) & ~ndimage.binary_erosion(block, iterations=2)
    flat = ~ndimage.binary_dilation(edge | (depth == 0), iterations=6)
    flat[:6], flat[-6:], flat[:, :6], flat[:, -6:] = False, False, False, False
    for seed in range(3):
        out = N.apply_noise(depth, KINECT_AT_IMAGE, seed)
        assert (out[edge] == 0).mean() > 0.6
        assert (out[flat] > 0).mean() > 0.99
        # where kept, the depth is close to the truth (banding steps of ~3 mm at 1 m, disparity steps ~1 cm)
        both = flat & (out > 0)
        assert np.abs(out - depth)[both].max() < 0.03


def test_kinect_flat_wall_error_is_small_at_full_resolution():
    depth = np.full((480, 640), 1.0, np.float32)
    out = N.apply_noise(depth, {"name": "kinect"}, 0)
    inner = out[10:-10, 10:-10]
    assert (inner > 0).mean() > 0.995
    assert np.abs(inner[inner > 0] - 1.0).max() < 0.01


def _reference_filter(disparity, valid, p):
    """The filter as simkinect describes it, one pixel at a time in raster order (slow, for small images)."""
    h, w = disparity.shape
    c = p.window_px // 2
    pattern = N.dot_pattern(h + 2 * c, w + 2 * c, p.dot_density, p.pattern_seed)
    vp = np.zeros(pattern.shape, bool)
    vp[c:c + h, c:c + w] = valid
    dp = np.zeros(pattern.shape)
    dp[c:c + h, c:c + w] = np.where(valid, disparity, 0)
    yy, xx = np.mgrid[-c:c + 1, -c:c + 1]
    r2 = yy ** 2 + xx ** 2
    weights = 1.0 / np.where(r2 == 0, 1.0, r2 * p.inlier_radius_scale ** 2)
    fill_weights = np.where(r2 <= p.fill_radius_px ** 2, 1.0 / (1.0 + r2), -1.0)
    out = np.zeros((h + 2 * c, w + 2 * c))
    filled = np.zeros(out.shape, bool)
    interpolation = np.zeros(out.shape)
    for i in range(h):
        for j in range(w):
            if not (pattern[i + c, j + c] and vp[i + c, j + c]):
                continue
            win_d, win_v, win_dots = (a[i:i + 2 * c + 1, j:j + 2 * c + 1] for a in (dp, vp, pattern))
            n_thresh = win_dots.sum()
            if not win_dots[win_v].sum() > n_thresh * p.min_valid_fraction:
                continue
            mean = win_d[win_v].mean()
            inliers = win_dots & win_v & (np.abs(win_d - mean) < p.inlier_distance_px / weights)
            if not inliers.sum() > n_thresh * p.min_valid_fraction:
                continue
            value = win_d[c, c]
            win_i = interpolation[i:i + 2 * c + 1, j:j + 2 * c + 1]
            sub = win_i < fill_weights
            win_i[sub] = fill_weights[sub]
            out[i:i + 2 * c + 1, j:j + 2 * c + 1][sub] = value
            filled[i:i + 2 * c + 1, j:j + 2 * c + 1][sub] = True
    return out[c:c + h, c:c + w], filled[c:c + h, c:c + w]


def test_kinect_filter_matches_a_pixel_by_pixel_reference():
    p = N.KinectParams()
    h, w = 30, 40
    yy = np.arange(h)[:, None] * np.ones(w)
    depth = 0.9 + 0.004 * yy
    depth[8:20, 10:22] = 0.55
    depth[22:, 30:] = 0.0
    shifted, valid = N.shift_resample(depth, 0.5, np.random.default_rng(0))
    disparity = N.quantised_disparity(shifted, valid, p.focal_for_width(640), p)  # f = 480: sharper steps
    fast, fast_ok = N.dot_pattern_filter(disparity, valid, p)
    ref, ref_ok = _reference_filter(disparity, valid, p)
    assert 0.3 < fast_ok.mean() < 0.99  # the case exercises both outcomes
    assert np.array_equal(fast_ok, ref_ok)
    np.testing.assert_allclose(fast[fast_ok], ref[ref_ok], atol=1e-12)


def test_kinect_shift_only_resamples_between_returns():
    depth = _step_scene().astype(np.float64)
    shifted, valid = N.shift_resample(depth, 0.5, np.random.default_rng(0))
    assert not valid[depth == 0].any()
    assert valid.mean() > 0.95
    # a bilinear sample lies between the depths around it
    assert (shifted[valid] >= 0.6 - 1e-9).all() and (shifted[valid] <= 1.0 + 1e-9).all()
    same, _ = N.shift_resample(depth, 0.0, np.random.default_rng(0))
    np.testing.assert_allclose(same, depth)


# ---------------------------------------------------------------- a sensor finer than the image


def test_block_median_takes_the_lower_middle_return_and_needs_half_the_block():
    depth = np.array([[1, 2, 0, 0, 4, 4],
                      [3, 4, 0, 5, 0, 9],
                      [0, 0, 1, 1, 2, 0],
                      [0, 7, 1, 0, 0, 0]], dtype=np.float64)
    out = N.block_median(depth, 2)
    # blocks: {1,2,3,4} -> 2 (lower middle); {5} of 4 -> none; {4,4,9} -> 4; {7} -> none; {1,1,1} -> 1; {2} -> none
    np.testing.assert_array_equal(out, [[2, 0, 4], [0, 1, 0]])
    np.testing.assert_array_equal(N.block_median(depth, 1), depth)
    with pytest.raises(ValueError, match="multiple"):
        N.block_median(depth, 4)


def test_sensor_factor_and_its_errors():
    assert N.sensor_factor({"name": "kinect"}, 160) == 4  # the default: a Kinect's 640 px
    assert N.sensor_factor({"name": "kinect"}, 640) == 1 and N.sensor_factor(KINECT_AT_IMAGE, 160) == 1
    assert N.sensor_factor({"name": "kinect", "sensor_width_px": 160}, 160) == 1
    assert N.sensor_factor({"name": "kinect", "sensor_width_px": 640}, 160) == 4
    assert N.sensor_factor({"name": "dexnet"}, 160) == 1 and N.sensor_factor({"name": "none"}, 160) == 1


def test_a_finer_sensor_runs_the_model_at_its_size_then_reduces():
    """With sensor_width_px = 2 W the model runs on the [2H, 2W] image (with the full-size focal length) and
    the result is its block median, masked to the image's returns; without the sensor image it refuses."""
    depth = _step_scene()
    fine = np.kron(depth, np.ones((2, 2), np.float32))  # the same scene, sampled twice as finely
    cfg = {"name": "kinect", "sensor_width_px": 2 * W}
    out = N.apply_noise(depth, cfg, 5, sensor_depth=fine)
    p = N.noise_params(cfg)
    expected = N.block_median(N.apply_kinect(fine.astype(np.float64), p, np.random.default_rng(5)), 2)
    np.testing.assert_array_equal(out, np.where(depth > 0, expected, 0.0).astype(np.float32))
    assert out.dtype == np.float32 and out.shape == depth.shape and (out[depth == 0] == 0).all()
    with pytest.raises(ValueError, match=re.escape("noise.sensor_width_px=320: needs the scene rendered at 320x240")):
        N.apply_noise(depth, cfg, 5)
    with pytest.raises(ValueError, match="noise.sensor_width_px"):
        N.apply_noise(depth, cfg, 5, sensor_depth=depth)


def test_a_finer_sensor_loses_fewer_returns_at_a_depth_edge():
    """The point of the option: the 9x9 window of a 160 px wide image spans four times the scene that it
    spans on a 640 px sensor, so the image-sized model drops more of the returns along the block's edges."""
    depth = _step_scene()
    fine = np.kron(depth, np.ones((4, 4), np.float32))
    lost = {}
    for sensor in (0, 4 * W):
        lost[sensor] = np.mean([((N.apply_noise(depth, {"name": "kinect", "sensor_width_px": sensor}, seed,
                                                sensor_depth=fine) == 0) & (depth > 0)).sum() for seed in range(3)])
    assert lost[4 * W] < 0.5 * lost[0], lost
