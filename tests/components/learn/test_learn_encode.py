import numpy as np
import pytest

from components.learn.encode import encode_scene

H, W = 4, 6


def proposals():
    uv = np.array([[0, 0], [5, 3], [2, 1]], dtype=np.int32)  # (u, v)
    theta = np.array([0.5, -1.0, 3.0], dtype=np.float32)  # -1 on purpose: a real value equal to the sentinel
    sigma = np.array([0.02, 0.05, 0.08], dtype=np.float32)
    normal = np.array([[0, 0, 1], [1, 0, 0], [0, -0.6, 0.8]], dtype=np.float32)
    reachable = np.array([True, False, True])
    return uv, theta, sigma, normal, reachable


def depth_image():
    return np.arange(H * W, dtype=np.float32).reshape(H, W) / 10.0


def test_channels():
    depth = depth_image()
    uv, theta, sigma, normal, reachable = proposals()
    e = encode_scene(depth, uv, theta, sigma, normal, reachable)
    assert e.x.shape == (8, H, W) and e.x.dtype == np.float32
    assert e.y.shape == (H, W) and e.y.dtype == np.uint8
    assert e.mask.shape == (H, W) and e.mask.dtype == np.bool_

    np.testing.assert_array_equal(e.x[0], depth)
    np.testing.assert_allclose(e.x[1], np.tile((np.arange(W) + 0.5) / W, (H, 1)), rtol=1e-6)
    np.testing.assert_allclose(e.x[2], np.tile(((np.arange(H) + 0.5) / H)[:, None], (1, W)), rtol=1e-6)
    assert np.all(np.diff(e.x[1], axis=1) > 0) and np.all(np.diff(e.x[2], axis=0) > 0)

    u, v = uv[:, 0], uv[:, 1]
    off = np.ones((H, W), dtype=bool)
    off[v, u] = False
    np.testing.assert_array_equal(e.x[3][v, u], theta)
    np.testing.assert_array_equal(e.x[4][v, u], sigma)
    assert np.all(e.x[3][off] == -1) and np.all(e.x[4][off] == -1)
    for k in range(3):
        np.testing.assert_array_equal(e.x[5 + k][v, u], normal[:, k])
        assert np.all(e.x[5 + k][off] == 0)

    expected_y = np.zeros((H, W), dtype=np.uint8)
    expected_y[0, 0] = expected_y[1, 2] = 1
    np.testing.assert_array_equal(e.y, expected_y)
    np.testing.assert_array_equal(e.mask, ~off)
    assert e.mask.sum() == 3


def test_no_proposals():
    empty = np.zeros((0,), dtype=np.float32)
    e = encode_scene(depth_image(), np.zeros((0, 2), np.int32), empty, empty, np.zeros((0, 3), np.float32),
                     np.zeros(0, bool))
    assert not e.mask.any() and not e.y.any()
    assert np.all(e.x[3] == -1) and np.all(e.x[5:] == 0)


def test_inputs_are_not_modified():
    depth = depth_image()
    args = proposals()
    copies = [a.copy() for a in (depth, *args)]
    encode_scene(depth, *args)
    for a, b in zip((depth, *args), copies):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("change,message", [
    (lambda a: a.update(depth=np.zeros((2, 3, 4), np.float32)), "depth must be"),
    (lambda a: a.update(depth=np.full((H, W), np.nan, np.float32)), "NaN"),
    (lambda a: a.update(uv=a["uv"][:, :1]), r"uv must have shape \(m, 2\)"),
    (lambda a: a.update(uv=a["uv"].astype(np.float32)), "integer"),
    (lambda a: a.update(theta=a["theta"][:2]), r"theta must have shape \(3,\)"),
    (lambda a: a.update(sigma=a["sigma"][None]), "sigma must have shape"),
    (lambda a: a.update(normal=a["normal"][:, :2]), r"normal must have shape \(3, 3\)"),
    (lambda a: a.update(reachable=a["reachable"][:1]), "reachable must have shape"),
    (lambda a: a.update(normal=a["normal"] * 2), "not a unit vector"),
    (lambda a: a["uv"].__setitem__((1, 0), W), "outside the 6x4 image"),
    (lambda a: a["uv"].__setitem__((1, 1), -1), "outside"),
    (lambda a: a["uv"].__setitem__(2, [0, 0]), r"more than one proposal, e.g. \(u, v\) = \(0, 0\)"),
])
def test_invalid_inputs_raise(change, message):
    uv, theta, sigma, normal, reachable = proposals()
    args = dict(depth=depth_image(), uv=uv, theta=theta, sigma=sigma, normal=normal, reachable=reachable)
    change(args)
    with pytest.raises(ValueError, match=message):
        encode_scene(**args)


def test_blank_depth_channel_zeroes_depth_only_for_one_image_and_a_batch():
    from components.learn.encode import blank_depth_channel

    rng = np.random.default_rng(0)
    for shape in ((8, 3, 4), (2, 8, 3, 4)):
        x = rng.uniform(0.1, 1.0, size=shape).astype(np.float32)
        before = x.copy()
        out = blank_depth_channel(x)
        assert out is x  # in place
        assert np.all(x[..., 0, :, :] == 0.0)
        np.testing.assert_array_equal(x[..., 1:, :, :], before[..., 1:, :, :])
    with pytest.raises(ValueError, match=r"\[\.\.\., 8, H, W\]"):
        blank_depth_channel(np.zeros((7, 3, 4), np.float32))


def test_ik_channels_hold_each_solved_goal_at_its_pixel():
    from components.learn.encode import ik_channels

    uv = np.array([[0, 0], [3, 2], [1, 1]])
    q = np.array([[np.pi, -np.pi / 2], [1.0, 2.0], [0.5, 0.5]], dtype=np.float32)
    out = ik_channels((3, 4), uv, q, np.array([True, False, True]))
    assert out.shape == (3, 3, 4) and out.dtype == np.float32
    np.testing.assert_allclose(out[:, 0, 0], [1.0, -0.5, 1.0])  # q / pi, then solved
    np.testing.assert_array_equal(out[:, 2, 3], 0.0)  # unsolved: nothing, as at pixels without a proposal
    np.testing.assert_allclose(out[:, 1, 1], [0.5 / np.pi, 0.5 / np.pi, 1.0])
    assert np.count_nonzero(out[-1]) == 2
    with pytest.raises(ValueError, match="q must have shape"):
        ik_channels((3, 4), uv, q[:2], np.ones(3, bool))
    with pytest.raises(ValueError, match="outside the 4x3 image"):
        ik_channels((3, 4), [[4, 0]], q[:1], np.ones(1, bool))
