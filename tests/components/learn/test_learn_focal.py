import math

import numpy as np
import pytest
import torch

from components.learn.focal import sigmoid_focal_loss, sigmoid_focal_loss_elementwise


def focal_numpy(x, t, alpha, gamma):
    """Direct float64 transcription of Lin et al. 2017 / torchvision's sigmoid_focal_loss formula."""
    x = x.astype(np.float64)
    t = t.astype(np.float64)
    p = 1.0 / (1.0 + np.exp(-x))
    ce = -(t * np.log(p) + (1 - t) * np.log(1 - p))
    p_t = p * t + (1 - p) * (1 - t)
    loss = ce * (1 - p_t) ** gamma
    if alpha >= 0:
        loss = loss * (alpha * t + (1 - alpha) * (1 - t))
    return loss


@pytest.mark.parametrize("alpha,gamma", [(0.25, 2.0), (0.5, 0.0), (0.75, 1.0), (-1.0, 2.0), (0.25, 3.5)])
def test_matches_numpy_formula(alpha, gamma):
    rng = np.random.default_rng(0)
    x = rng.normal(scale=3.0, size=(3, 7, 9)).astype(np.float32)
    t = (rng.random((3, 7, 9)) < 0.4).astype(np.float32)
    mask = rng.random((3, 7, 9)) < 0.3
    ref = focal_numpy(x, t, alpha, gamma)
    xt, tt = torch.from_numpy(x), torch.from_numpy(t)

    elementwise = sigmoid_focal_loss_elementwise(xt, tt, alpha, gamma).numpy()
    np.testing.assert_allclose(elementwise, ref, rtol=1e-5, atol=1e-7)
    unmasked = sigmoid_focal_loss(xt, tt, alpha, gamma).item()
    assert unmasked == pytest.approx(ref.mean(), rel=1e-5)
    masked = sigmoid_focal_loss(xt, tt, alpha, gamma, mask=torch.from_numpy(mask)).item()
    assert masked == pytest.approx(ref[mask].mean(), rel=1e-5)


def test_hand_computed_values():
    # x = 0: p = 0.5, ce = ln 2, (1 - p_t)^2 = 0.25; alpha weight 0.25 for t = 1 and 0.75 for t = 0.
    x = torch.zeros(2)
    t = torch.tensor([1.0, 0.0])
    loss = sigmoid_focal_loss_elementwise(x, t, alpha=0.25, gamma=2.0)
    assert loss.tolist() == pytest.approx([math.log(2) * 0.25 * 0.25, math.log(2) * 0.25 * 0.75])
    # x = ln 3, t = 1: p = 0.75, ce = ln(4/3), (1 - p_t)^2 = 1/16, weight 0.25.
    v = sigmoid_focal_loss(torch.tensor([math.log(3.0)]), torch.tensor([1.0])).item()
    assert v == pytest.approx(math.log(4 / 3) / 16 * 0.25)
    # Mask picks the first element only.
    v = sigmoid_focal_loss(x, t, mask=torch.tensor([True, False])).item()
    assert v == pytest.approx(math.log(2) * 0.25 * 0.25)


def test_gamma_zero_without_alpha_is_bce():
    rng = np.random.default_rng(1)
    x = torch.from_numpy(rng.normal(size=50).astype(np.float32))
    t = torch.from_numpy((rng.random(50) < 0.5).astype(np.float32))
    bce = torch.nn.functional.binary_cross_entropy_with_logits(x, t)
    assert sigmoid_focal_loss(x, t, alpha=-1, gamma=0).item() == pytest.approx(bce.item(), rel=1e-6)


def test_large_logits_stay_finite():
    x = torch.tensor([80.0, -80.0, 80.0, -80.0])
    t = torch.tensor([1.0, 0.0, 0.0, 1.0])
    loss = sigmoid_focal_loss_elementwise(x, t)
    assert torch.all(torch.isfinite(loss))
    assert loss[:2].tolist() == pytest.approx([0.0, 0.0], abs=1e-30)
    assert loss[2].item() == pytest.approx(80.0 * 0.75) and loss[3].item() == pytest.approx(80.0 * 0.25)


def test_empty_mask_gives_zero_with_gradient():
    x = torch.randn(2, 4, 5, requires_grad=True)
    t = torch.ones(2, 4, 5)
    loss = sigmoid_focal_loss(x, t, mask=torch.zeros(2, 4, 5, dtype=torch.bool))
    assert loss.item() == 0.0
    loss.backward()
    assert x.grad is not None and torch.all(x.grad == 0)


def test_gradient_only_on_mask_pixels():
    x = torch.randn(1, 3, 3, requires_grad=True)
    mask = torch.zeros(1, 3, 3, dtype=torch.bool)
    mask[0, 1, 2] = True
    sigmoid_focal_loss(x, torch.zeros(1, 3, 3), mask=mask).backward()
    assert torch.count_nonzero(x.grad) == 1 and x.grad[0, 1, 2] != 0


def test_shape_mismatch_raises():
    with pytest.raises(ValueError, match="targets shape"):
        sigmoid_focal_loss(torch.zeros(2, 3), torch.zeros(3, 2))
    with pytest.raises(ValueError, match="mask shape"):
        sigmoid_focal_loss(torch.zeros(2, 3), torch.zeros(2, 3), mask=torch.ones(2, 1, 3, dtype=torch.bool))
