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


def test_oriented_depth_patches_read_along_the_roll_and_flag_missing_pixels():
    from components.learn.fcn import CROP_DEPTH_RANGE, oriented_depth_patches

    depth = torch.full((1, 20, 20), 1.0)
    depth[0, 10, 14] = 1.05  # 4 pixels right of the proposal (+u)
    depth[0, 0, :] = 0.0  # the top row has no return
    mask = torch.zeros(1, 20, 20, dtype=torch.bool)
    mask[0, 10, 10] = True
    patch = oriented_depth_patches(depth, mask, torch.tensor([0.0]), 9)  # [1, 2, 9, 9]: rows across, columns along
    assert patch.shape == (1, 2, 9, 9)
    assert patch[0, 0, 4, 8] == pytest.approx(0.05 / CROP_DEPTH_RANGE) and patch[0, 0, 4, :8].abs().max() == 0
    turned = oriented_depth_patches(depth, mask, torch.tensor([torch.pi / 2]), 9)  # closing axis along +v
    assert turned[0, 0, 0, 4] == pytest.approx(0.05 / CROP_DEPTH_RANGE)  # +u is now the patch's first row
    assert turned[0, 0, 4, 8] == 0
    edge = torch.zeros_like(mask)
    edge[0, 2, 1] = True  # near the corner: part of its patch lies outside the image or on the top row
    flags = oriented_depth_patches(depth, edge, torch.tensor([0.0]), 9)[0, 1]
    assert flags[0].sum() == 0 and flags[:, :3].sum() == 0 and flags[4, 4] == 1  # row v = -2, columns u < 0
    assert flags[2].sum() == 0  # row v = 0: no return
    far = torch.tensor([[[5.0]]]).expand(1, 20, 20).clone()
    far[0, 10, 10] = 1.0
    clipped = oriented_depth_patches(far, mask, torch.tensor([0.3]), 5)[0, 0]
    assert clipped.max() == 1.0 and clipped[2, 2] == 0  # clipped at +-CROP_DEPTH_RANGE


def test_even_patches_read_every_pixel_once_with_the_proposal_at_their_centre():
    from components.learn.fcn import CROP_DEPTH_RANGE, oriented_depth_patches

    depth = 1.0 + 0.001 * torch.arange(20.0)[None, None, :].expand(1, 20, 20)  # depth grows 1 mm a column
    for u in (10, 11):  # both parities
        mask = torch.zeros(1, 20, 20, dtype=torch.bool)
        mask[0, 10, u] = True
        for theta in (0.0, torch.pi / 2):
            patch = oriented_depth_patches(depth, mask, torch.tensor([theta]), 8)[0, 0] * CROP_DEPTH_RANGE * 1000
            line = patch[4] if theta == 0.0 else -patch[:, 4]  # along +u at theta 0; +u is the rows' -v side at pi / 2
            assert torch.allclose(line, torch.arange(-4.0, 4.0), atol=1e-3), (u, theta, line)


def test_a_crop_model_starts_from_the_default_models_backbone():
    from components.learn.fcn import build_model

    config = {"in_channels": 8, "width": 0.125, "pixel_path": True, "context_channels": 2, "pixel_hidden": 8,
              "proposal_pixels": True}
    torch.manual_seed(0)
    plain = build_model(config).state_dict()
    torch.manual_seed(0)
    crop = build_model({**config, "crop_size": 12}).state_dict()
    shared = [name for name in plain if not name.startswith("head.")]
    assert shared and all(torch.equal(plain[name], crop[name]) for name in shared)


def test_crop_path_trains_and_is_configurable():
    from components.learn.fcn import CROP_FEATURES, build_model

    torch.manual_seed(0)
    config = {"in_channels": 8, "width": 0.125, "pixel_path": True, "context_channels": 2, "pixel_hidden": 8,
              "proposal_pixels": True, "crop_size": 12}
    model = build_model(config)
    assert model.head[0].in_features == 8 + 2 + CROP_FEATURES
    x = torch.randn(2, 8, 40, 48)
    x[:, 0] = x[:, 0].abs() + 0.5
    x[:, 3] = -1.0
    x[:, 3, 5:9, 0:3] = 0.5  # proposals at the left edge: their patches leave the image
    model(x).sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in model.crop.parameters())
    assert build_model(model.config()).config() == model.config() and model.config()["crop_size"] == 12
    model.eval()
    near = x.clone()
    near[:, 0, 6, 6] += 0.05  # inside a proposal's patch
    with torch.no_grad():
        assert not torch.equal(model(near), model(x))
    one = x.clone()
    one[:, 3] = -1.0
    one[0, 3, 5, 1] = 0.5
    model.train()
    assert model(one).abs().sum() == 0  # fewer than two proposals in training: 0 (the crop's BatchNorms not run)
    for bad in ({"crop_size": 3}, {"crop_size": True}, {"crop_size": 12, "proposal_pixels": False}):
        with pytest.raises(ValueError, match="crop_size"):
            build_model({**config, **bad})


def test_train_params_refuse_a_crop_without_the_proposal_pixel_path():
    from components.learn.params import TrainParams

    assert TrainParams(arch="vgg16_fcn", pixel_path=True, proposal_pixels=True, crop_size=16).crop_size == 16
    with pytest.raises(ValueError, match="model.crop_size"):
        TrainParams(arch="pixel_mlp", proposal_pixels=True, crop_size=16)
    with pytest.raises(ValueError, match="model.crop_size"):
        TrainParams(arch="vgg16_fcn", pixel_path=True, proposal_pixels=True, crop_size=2)


def test_context_dropout_zeroes_whole_context_rows_in_training_only():
    from components.learn.fcn import build_model

    torch.manual_seed(0)
    config = {"in_channels": 8, "width": 0.125, "pixel_path": True, "context_channels": 4, "pixel_hidden": 8,
              "proposal_pixels": True, "context_dropout": 0.5}
    model = build_model(config)
    assert build_model(model.config()).config() == model.config() and model.config()["context_dropout"] == 0.5
    seen = []
    model.head.register_forward_hook(lambda module, args, out: seen.append(args[0].detach().clone()))
    x = torch.randn(2, 8, 32, 32)
    x[:, 3] = -1.0
    x[:, 3, 10:20, 10:20] = 0.5  # 200 proposals
    model(x).sum().backward()
    context = seen[-1][:, 8:]  # [P, 4] after the pixel path's 8
    dropped = (context == 0).all(dim=1)
    assert 0.3 < dropped.float().mean() < 0.7 and not (context[~dropped] == 0).all(dim=1).any()
    model.eval()
    with torch.no_grad():
        model(x)
    assert not (seen[-1][:, 8:] == 0).all(dim=1).any()  # evaluation: every row's context
    for bad in (1.0, -0.1, True):
        with pytest.raises(ValueError, match="context_dropout"):
            build_model({**config, "context_dropout": bad})


def test_path_points_read_the_context_at_each_proposals_points():
    """path_points: the context map read at the points of the last input channels ((u + 0.5) / W, (v + 0.5) / H),
    through the shared Linear + ReLU, the largest over the points; a point moved elsewhere changes the prediction;
    the backbone's draws are those of the model without it."""
    from components.learn.fcn import build_model

    config = {"in_channels": 12, "width": 0.125, "pixel_path": True, "context_channels": 4, "pixel_hidden": 8,
              "proposal_pixels": True}
    torch.manual_seed(0)
    plain = build_model(config).state_dict()
    torch.manual_seed(0)
    model = build_model({**config, "path_points": 2})
    shared = [name for name in plain if not name.startswith("head.")]
    assert shared and all(torch.equal(plain[name], model.state_dict()[name]) for name in shared)
    assert model.head[0].in_features == 8 + 4 + 4 and build_model(model.config()).config() == model.config()
    b, h, w = 2, 24, 32
    raw = torch.randn(b, 12, h, w)
    raw[:, 3] = -1.0
    raw[0, 3, 3, 4] = raw[1, 3, 7, 9] = raw[1, 3, 20, 30] = 0.5
    points = torch.tensor([[5, 2, 31, 23], [0, 0, 10, 11], [17, 6, 3, 3]], dtype=torch.float32)  # (u, v) x 2 each
    mask = raw[:, 3] >= 0
    index = mask.nonzero()
    for row, (bi, vi, ui) in enumerate(index.tolist()):
        raw[bi, 8:12, vi, ui] = (points[row] + 0.5) / torch.tensor([w, h, w, h])
    score = torch.randn(b, 4, h, w)
    with torch.no_grad():
        got = model._path_point_context(raw, score, mask)
        for row, (bi, _, _) in enumerate(index.tolist()):
            u0, v0, u1, v1 = points[row].long().tolist()
            want = model.path_point_mlp(torch.stack([score[bi, :, v0, u0], score[bi, :, v1, u1]])).amax(dim=0)
            torch.testing.assert_close(got[row], want)
    model.eval()
    moved = raw.clone()
    moved[0, 8, 3, 4] = (20 + 0.5) / w  # proposal 0's first point 15 columns to the right
    with torch.no_grad():
        assert not torch.equal(model(moved)[0, 0, 3, 4], model(raw)[0, 0, 3, 4])
    for bad in ({"path_points": 5}, {"path_points": True}, {"path_points": 2, "proposal_pixels": False}):
        with pytest.raises(ValueError, match="path_points"):
            build_model({**config, **bad})
