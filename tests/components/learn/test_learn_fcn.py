import pytest
import torch
import torch.nn.functional as F
from torch import nn

from components.learn.fcn import VGG16FCN, bilinear_kernel, scaled_channels, upsample_edge_clamped


@pytest.mark.parametrize("h,w", [(64, 48), (61, 47), (32, 32), (5, 3), (97, 130)])
def test_output_shape_any_size(h, w):
    torch.manual_seed(0)
    model = VGG16FCN(in_channels=8, width=0.125)
    logits = model(torch.randn(2, 8, h, w))  # [B, 1, H, W]
    assert logits.shape == (2, 1, h, w)
    assert torch.all(torch.isfinite(logits))


def test_vgg16_layout_and_batchnorm_after_every_relu():
    model = VGG16FCN(width=0.125)
    convs = [m for block in model.blocks for m in block if isinstance(m, nn.Conv2d)]
    assert [c.kernel_size for c in convs] == [(3, 3)] * 13
    assert [c.out_channels for c in convs] == [8, 8, 16, 16, 32, 32, 32, 64, 64, 64, 64, 64, 64]
    for block, n_convs in zip(model.blocks, (2, 2, 3, 3, 3)):
        layers = list(block)
        assert [type(m) for m in layers] == [nn.Conv2d, nn.ReLU, nn.BatchNorm2d] * n_convs + [nn.MaxPool2d]
    full = VGG16FCN(width=1.0)
    assert [m.out_channels for b in full.blocks for m in b if isinstance(m, nn.Conv2d)][::3] == [64, 128, 256, 512, 512]


def test_width_rounding_and_minimum():
    assert scaled_channels(64, 0.0625) == 4 and scaled_channels(64, 0.01) == 4
    assert scaled_channels(512, 0.25) == 128 and scaled_channels(64, 0.3) == 19
    convs = [m for b in VGG16FCN(width=0.005).blocks for m in b if isinstance(m, nn.Conv2d)]
    assert all(c.out_channels == 4 for c in convs)
    with pytest.raises(ValueError):
        VGG16FCN(width=0)


def test_config_rebuilds_and_input_checked():
    model = VGG16FCN(in_channels=8, width=0.25)
    assert VGG16FCN(**model.config()).config() == {"in_channels": 8, "width": 0.25}
    with pytest.raises(ValueError, match="expected input"):
        model(torch.zeros(1, 7, 32, 32))


def test_all_parameters_get_gradients_and_eval_is_batch_independent():
    torch.manual_seed(0)
    model = VGG16FCN(width=0.0625)
    x = torch.randn(3, 8, 40, 33) * 2 + 1  # raw, uncentred input
    model(x).mean().backward()
    for name, p in model.named_parameters():
        assert p.grad is not None and torch.any(p.grad != 0), name
    model.eval()
    with torch.no_grad():
        together = model(x)
        alone = torch.cat([model(x[i:i + 1]) for i in range(3)])
    torch.testing.assert_close(together, alone, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("factor", [2, 8])
def test_upsampling_is_edge_clamped_bilinear(factor):
    score = torch.randn(2, 1, 5, 7)
    kernel = bilinear_kernel(factor)[None, None]
    up = upsample_edge_clamped(lambda s: F.conv_transpose2d(s, kernel, stride=factor, padding=factor // 2),
                               score, factor)
    ref = F.interpolate(score, scale_factor=factor, mode="bilinear", align_corners=False)
    torch.testing.assert_close(up, ref, rtol=1e-5, atol=1e-5)


def test_fresh_model_upsamplers_start_bilinear():
    model = VGG16FCN(width=0.0625)
    for up in (model.up2_pool5, model.up2_pool4):
        torch.testing.assert_close(up.weight[0, 0], bilinear_kernel(2))


def test_context_free_model_sees_only_its_own_pixel():
    from components.learn.fcn import PixelMLP, build_model

    torch.manual_seed(0)
    model = build_model({"arch": "pixel_mlp", "in_channels": 8, "hidden": 16}).eval()
    assert isinstance(model, PixelMLP)
    x = torch.randn(1, 8, 12, 16)
    changed = x.clone()
    changed[:, :, :, 8:] = torch.randn(1, 8, 12, 8)  # every other object changes
    with torch.no_grad():
        a, b = model(x), model(changed)
    assert a.shape == (1, 1, 12, 16)
    assert torch.equal(a[..., :8], b[..., :8]) and not torch.equal(a[..., 8:], b[..., 8:])


def test_pixel_path_model_sees_its_neighbourhood_and_keeps_the_seed_default():
    from components.learn.fcn import build_model

    torch.manual_seed(0)
    model = build_model({"in_channels": 8, "width": 0.125, "pixel_path": True, "context_channels": 4,
                         "pixel_hidden": 8}).eval()
    x = torch.randn(1, 8, 40, 48)
    changed = x.clone()
    changed[:, :, :, 32:] = 0.0
    with torch.no_grad():
        a, b = model(x), model(changed)
    assert a.shape == (1, 1, 40, 48)
    assert not torch.equal(a[..., :8], b[..., :8])  # far pixels reach it through the context
    assert build_model(model.config()).config() == model.config()
    seed = VGG16FCN(in_channels=8, width=0.125)
    assert seed.config() == {"in_channels": 8, "width": 0.125}  # the seed's layout: same config, same weights
    assert not hasattr(seed, "pixel") and seed.score_pool5.out_channels == 1
    with pytest.raises(ValueError, match="pixel_path"):
        VGG16FCN(context_channels=4)
    with pytest.raises(ValueError, match="arch"):
        build_model({"arch": "resnet", "in_channels": 8})


@pytest.mark.parametrize("config", [
    {"arch": "pixel_mlp", "in_channels": 8, "hidden": 16, "proposal_pixels": True},
    {"in_channels": 8, "width": 0.125, "pixel_path": True, "context_channels": 4, "pixel_hidden": 8,
     "proposal_pixels": True}])
def test_proposal_pixel_layers_read_proposals_only(config):
    from components.learn.fcn import build_model

    torch.manual_seed(0)
    model = build_model(config)
    x = torch.randn(2, 8, 40, 48)
    x[:, 3] = -1.0  # theta: -1 off-proposal
    mask = torch.zeros(2, 40, 48, dtype=torch.bool)
    mask[:, 5:9, 10:20] = True
    x[:, 3][mask] = 1.0
    model(x).sum().backward()  # training mode: BatchNorm over the 80 proposal pixels
    model.eval()
    with torch.no_grad():
        a = model(x)
        changed = x.clone()
        changed[:, 1:3][~mask[:, None].expand(-1, 2, -1, -1)] = 5.0  # background values change
        b = model(changed)
    assert a.shape == (2, 1, 40, 48) and (a[~mask[:, None]] == 0).all()
    if config.get("arch") == "pixel_mlp":  # context-free: background never reaches a proposal
        assert torch.equal(a[mask[:, None]], b[mask[:, None]])
    assert build_model(model.config()).config() == model.config()


def test_point_features_are_the_camera_frame_products():
    from components.learn.fcn import build_model, with_point_features

    x = torch.zeros(1, 8, 2, 2)
    x[:, 0] = 2.0  # depth
    x[:, 1] = torch.tensor([[0.25, 0.75], [0.25, 0.75]])
    x[:, 2] = torch.tensor([[0.25, 0.25], [0.75, 0.75]])
    out = with_point_features(x)
    assert out.shape == (1, 10, 2, 2)
    assert torch.equal(out[0, 8], torch.tensor([[-0.5, 0.5], [-0.5, 0.5]]))
    assert torch.equal(out[0, 9], torch.tensor([[-0.5, -0.5], [0.5, 0.5]]))
    for config in ({"arch": "pixel_mlp", "in_channels": 8, "hidden": 8, "proposal_pixels": True, "point_features": True},
                   {"in_channels": 8, "width": 0.125, "pixel_path": True, "context_channels": 2, "pixel_hidden": 8,
                    "proposal_pixels": True, "point_features": True}):
        model = build_model(config)
        x = torch.randn(2, 8, 32, 32)
        x[:, 3] = torch.where(torch.rand(2, 32, 32) < 0.1, 1.0, -1.0)
        assert model(x).shape == (2, 1, 32, 32) and build_model(model.config()).config() == model.config()


@pytest.mark.parametrize("dim, towards_end", [(-2, True), (-2, False), (-1, True), (-1, False)])
def test_running_max_is_the_cumulative_max_towards_an_edge(dim, towards_end):
    from components.learn.fcn import _running_max

    x = torch.randn(2, 3, 7, 9)
    flip = [dim] if towards_end else []
    expected = torch.flip(torch.cummax(torch.flip(x, flip), dim).values, flip)
    assert torch.equal(_running_max(x, dim, towards_end), expected)


def test_directional_scans_see_along_their_rows_and_columns_only():
    from components.learn.fcn import directional_scans

    local = torch.zeros(1, 1, 20, 20)
    local[0, 0, 15, 10] = 1.0  # one response, below-centre
    scans = directional_scans(local, spread=1)  # [1, 5, 20, 20]: local, down, up, right, left
    down, up = scans[0, 1], scans[0, 2]
    assert down[5, 10] == 1 and down[5, 11] == 1 and down[5, 12] == 0  # above it, within +-1 column
    assert down[16, 10] == 0 and up[16, 10] == 1 and up[5, 10] == 0
    right, left = scans[0, 3], scans[0, 4]
    assert right[15, 3] == 1 and right[14, 3] == 1 and right[12, 3] == 0 and left[15, 3] == 0


def test_scan_context_reaches_a_proposal_from_far_along_its_column_and_is_configurable():
    from components.learn.fcn import build_model

    torch.manual_seed(0)
    config = {"in_channels": 8, "width": 0.125, "pixel_path": True, "context_channels": 2, "pixel_hidden": 8,
              "proposal_pixels": True, "scan_channels": 4, "scan_spread": 1}
    model = build_model(config)
    x = torch.randn(2, 8, 64, 64)
    x[:, 3] = -1.0
    x[:, 3, 2:4, 30:34] = 0.5  # proposals near the top edge
    model(x).sum().backward()
    assert all(p.grad is not None for p in model.scan_local.parameters())
    assert build_model(model.config()).config() == model.config() and model.config()["scan_channels"] == 4
    with pytest.raises(ValueError, match="scan_channels"):
        build_model({"in_channels": 8, "width": 0.125, "pixel_path": True, "scan_channels": 4})


def test_cells_to_pixels_gives_every_pixel_its_cell():
    from components.learn.fcn import _cells_to_pixels

    cells = torch.arange(6.0).reshape(1, 1, 2, 3)
    pixels = _cells_to_pixels(cells, 4, 7, 10)  # an image that does not fill the last cells
    assert pixels.shape == (1, 1, 7, 10)
    assert pixels[0, 0, 3, 3] == 0 and pixels[0, 0, 4, 0] == 3 and pixels[0, 0, 6, 9] == 5
