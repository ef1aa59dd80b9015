"""VGG16 backbone with an FCN-8s head predicting a per-pixel reachability logit.

Layout (Long et al. 2015, FCN-8s, on Simonyan & Zisserman's VGG16 conv layout):
    input BatchNorm -> pad to a multiple of 32
    block1: 2 x conv3x3(64w)  -> pool/2     (pool1)
    block2: 2 x conv3x3(128w) -> pool/2     (pool2)
    block3: 3 x conv3x3(256w) -> pool/2     (pool3, stride 8)
    block4: 3 x conv3x3(512w) -> pool/2     (pool4, stride 16)
    block5: 3 x conv3x3(512w) -> pool/2     (pool5, stride 32)
    score5 = 1x1(pool5); up2(score5) + 1x1(pool4) -> up2 -> + 1x1(pool3) -> up8 -> crop to H x W
Every conv is followed by ReLU then BatchNorm2d (the project's choice: normalise after each activation).

Upsampling uses transposed convolutions initialised to bilinear interpolation (the 2x ones learnable, the
final 8x one fixed) rather than F.interpolate, because bilinear interpolate has no deterministic CUDA
backward and training runs with torch.use_deterministic_algorithms(True) (for the same reason edges are
replicated by concatenation, not F.pad(mode="replicate")).

Two options beside the seed's layout (both off by default, which is the seed's network bit for bit):
- context_channels K > 1: the score layers and the 2x/8x upsampling carry K channels (depthwise, each
  initialised bilinear) instead of one score, so the decoder hands the head a K-channel context at every
  pixel rather than a finished logit;
- pixel_path: a per-pixel path from the normalised input channels (1x1 convolutions, so it sees only the
  proposal's own values) joined with that context by a 1x1 head. The proposal's own values decide most
  labels; the seed's layout must carry them through five pools and back, which costs accuracy there,
  while the context path is free to model only what the neighbourhood changes.

`PixelMLP` is the context-free baseline: the same inputs through 1x1 convolutions only, so no output
pixel can see any other pixel (and hence no other object).

proposal_pixels (both): the per-pixel layers run on the proposal pixels alone (gathered where the theta
channel, `proposal_channel`, is >= 0; it is -1 elsewhere), so their BatchNorms normalise over proposals.
Over whole images ~99% of the pixels are background, whose sentinel values (theta = sigma = -1, normal 0)
swamp the statistics and crush the proposals' own spread (sigma varies by millimetres beside a -1 step):
a whole-image 1x1 MLP trained like the FCN reached 70.9% on tabletop_mugs, the same MLP on the proposal
pixels 89.8%. Pixels off-proposal get logit 0; the loss and every metric read proposal pixels only.

scan_channels S > 0 (vgg16_fcn with pixel_path and proposal_pixels): a directional-context path beside
the FCN's. A 1x1 convolution maps the backbone's stride-4 features (pool2) to S channels; four
cumulative-max scans carry each of them along the rows and columns of that grid (down, up, right, left:
for every cell the strongest response between it and each image edge, over a band of +-`scan_spread`
cells across the scan), and the head reads the S features and the four scans of each proposal pixel's
cell. An arm that reaches a target sweeps the space between the robot and it, and with a camera rigid on
the robot that space lies on one side of the target's pixel: a scan answers "is there something tall
between this pixel and the image's robot side?" in one layer, where the FCN has to learn it through
five pools from few labels. The scans run in all four directions, so no camera placement is assumed (the
idea of the Inside-Outside Net's four directional recurrent passes, Bell et al. 2016, with a max in place
of the recurrence). On the stride-4 grid they cost ~1/16 of full-resolution scans.

crop_size S > 0 (vgg16_fcn with pixel_path and proposal_pixels): a local-geometry path beside the FCN's
context. For each proposal pixel an S x S patch of the raw depth image is read around it on axes turned by
the proposal's roll theta (the gripper's closing direction in the image when the approach faces the
camera), as depth relative to the proposal's own (clipped at +-CROP_DEPTH_RANGE metres) with a flag for
pixels that have a return; a small CNN (two stride-2 stages) turns it into CROP_FEATURES values the head
reads. The FCN's finest context is its stride-8 skip, coarser than a finger (~1-2 pixels at 160x120); the
patch, at full resolution and in the gripper's own orientation, shows where the target's surfaces lie
around the fingers (GQ-CNN's gripper-aligned crops, Mahler et al. 2017). Patches are built from the input
without a gradient (nearest-pixel sampling: a gather, deterministic on every device).

context_dropout p > 0 (vgg16_fcn with pixel_path and proposal_pixels): in training, each proposal's
context features (the FCN's K channels, the scans, the patch) are zeroed together with probability p
(the rest scaled by 1 / (1 - p)), so that the head learns to predict from the pixel path alone as well and
reads the context as a correction: with the per-pixel path reading the path channels, the FCN fits its
training scenes better than the per-pixel model and predicts test scenes no better (docs/experiments.md,
session 20), the mark of a context that overfits.

path_points n > 0 (vgg16_fcn with pixel_path and proposal_pixels): the context read where the path goes. The
last 2 n input channels hold, at each proposal pixel, n image points ((u + 0.5) / W, (v + 0.5) / H): the path
channels' fourth group (`model.path_points=true`, components/learn/path_channels.py), where each quarter's arm and
hand spheres come nearest the visible surfaces. The FCN's K context channels are read at those pixels, each
point's through one Linear + ReLU (shared), and the largest over the points joins the head (dropped with the
rest of the context under context_dropout). The per-pixel twin gets the same numbers but cannot look there:
the context at the proposal's own pixel has to learn forward kinematics and the projection to know which of
its neighbours the path meets, and this hands it the place.

reason_classes C > 0 (both, on proposal pixels): an auxiliary head beside the reachability head, trained to
name each proposal's label reason (reachable, no IK solution, gripper in collision, path in collision;
`+train.reason_weight`). It reads what the reachability head reads and sends its gradient into the shared
layers only: "unreachable" lumps three causes, of which only the path collision is decided by the rest of
the scene, and the binary label alone never says which cause it was. `forward(x)` still returns the
reachability logits alone; `forward(x, with_reasons=True)` adds the reason logits of the proposal pixels.

point_features (both): two channels appended to the input, (u' - 1/2) d and (v' - 1/2) d from the depth d
(channel 0) and the pixel channels u', v' (1, 2: (u + 0.5) / W, (v + 0.5) / H). With the principal point
at the image centre, a pixel's camera-frame point is linear in (those two, d), so the first layer can
form robot-frame coordinates (the height of the table beside an object, say) as a linear map, a
product a ReLU network could only approximate.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from components.learn.params import ARCHITECTURES

VGG16_BLOCKS: tuple[tuple[int, int], ...] = ((2, 64), (2, 128), (3, 256), (3, 512), (3, 512))  # (n_convs, channels)
TOTAL_STRIDE = 32  # five 2x2 pools
MIN_CHANNELS = 4
SCAN_STRIDE = 4  # the directional scans run on pool2's grid
CROP_FEATURES = 32  # what the oriented depth patch's CNN hands the head
CROP_DEPTH_RANGE = 0.15  # metres: relative depth of the patch clipped to +- this, then scaled to +-1


def scaled_channels(channels: int, width: float) -> int:
    return max(MIN_CHANNELS, int(round(channels * width)))


def bilinear_kernel(factor: int) -> Tensor:
    """[2f, 2f] kernel that, as conv_transpose(stride=f, padding=f/2), is half-pixel bilinear upsampling."""
    size = 2 * factor
    center = factor - 0.5  # even kernel: the centre lies between two taps
    taps = 1.0 - torch.abs(torch.arange(size, dtype=torch.float32) - center) / factor
    return taps[:, None] * taps[None, :]


class VGG16FCN(nn.Module):
    """Fully convolutional reachability net: x [B, in_channels, H, W] (raw units) -> logits [B, 1, H, W]."""

    def __init__(self, in_channels: int = 8, width: float = 1.0, context_channels: int = 1, pixel_path: bool = False,
                 pixel_hidden: int = 64, proposal_pixels: bool = False, proposal_channel: int = 3,
                 point_features: bool = False, scan_channels: int = 0, scan_spread: int = 1,
                 reason_classes: int = 0, crop_size: int = 0, context_dropout: float = 0.0, path_points: int = 0):
        super().__init__()
        if in_channels < 1:
            raise ValueError(f"in_channels must be >= 1, got {in_channels}")
        if not width > 0:
            raise ValueError(f"width must be > 0, got {width}")
        if context_channels < 1 or pixel_hidden < 1:
            raise ValueError(f"context_channels and pixel_hidden must be >= 1, got {context_channels}, {pixel_hidden}")
        if pixel_path is False and context_channels != 1:
            raise ValueError("context_channels > 1 needs pixel_path=True (the head that reads the context)")
        self.in_channels = int(in_channels)
        self.width = float(width)
        self.context_channels = int(context_channels)
        self.pixel_path = bool(pixel_path)
        self.pixel_hidden = int(pixel_hidden)
        self.proposal_pixels = bool(proposal_pixels)
        self.proposal_channel = int(proposal_channel)
        self.point_features = bool(point_features)
        self.scan_channels, self.scan_spread = int(scan_channels), int(scan_spread)
        if self.scan_channels < 0 or self.scan_spread < 0:
            raise ValueError(f"scan_channels and scan_spread must be >= 0, got {scan_channels}, {scan_spread}")
        self.reason_classes = _check_reason_classes(reason_classes, self.proposal_pixels)
        if isinstance(crop_size, bool) or int(crop_size) != crop_size or crop_size < 0 or 0 < crop_size < 4:
            raise ValueError(f"crop_size must be 0 (off) or an integer >= 4, got {crop_size!r}")
        self.crop_size = int(crop_size)
        if isinstance(context_dropout, bool) or not 0 <= context_dropout < 1:
            raise ValueError(f"context_dropout must be in [0, 1) (0 = off), got {context_dropout!r}")
        self.context_dropout = float(context_dropout)
        if isinstance(path_points, bool) or int(path_points) != path_points or path_points < 0 \
                or (path_points and 2 * path_points > in_channels - 4):
            raise ValueError(f"path_points must be 0 (off) or a count whose 2 channels each end the inputs after the "
                             f"seed's first 4, got {path_points!r} with in_channels {in_channels}")
        self.path_points = int(path_points)
        for option in ("scan_channels", "crop_size", "context_dropout", "path_points"):  # each extends the proposal pixels' head
            if getattr(self, option) and not (self.pixel_path and self.proposal_pixels):
                raise ValueError(f"{option} > 0 needs pixel_path=True and proposal_pixels=True (the head that reads it)")
        features = self.in_channels + (2 if self.point_features else 0)
        if self.proposal_pixels and not self.pixel_path:
            raise ValueError("proposal_pixels needs pixel_path=True")
        if not 0 <= self.proposal_channel < self.in_channels:
            raise ValueError(f"proposal_channel must index an input channel, got {proposal_channel}")
        k = self.context_channels
        # Raw metres / radians / sentinel values go in; a BatchNorm learns per-channel centring and scale
        # from the data, so no hand-tuned constants are needed (and it stays right if channel ranges change).
        self.input_norm = nn.BatchNorm2d(features)

        blocks = []
        c_in = features
        for n_convs, channels in VGG16_BLOCKS:
            c_out = scaled_channels(channels, self.width)
            layers: list[nn.Module] = []
            for _ in range(n_convs):
                layers += [nn.Conv2d(c_in, c_out, 3, padding=1), nn.ReLU(inplace=True), nn.BatchNorm2d(c_out)]
                c_in = c_out
            layers.append(nn.MaxPool2d(2, 2))
            blocks.append(nn.Sequential(*layers))
        self.blocks = nn.ModuleList(blocks)

        c3, c4, c5 = (scaled_channels(c, self.width) for _, c in VGG16_BLOCKS[2:])
        self.score_pool3 = nn.Conv2d(c3, k, 1)
        self.score_pool4 = nn.Conv2d(c4, k, 1)
        self.score_pool5 = nn.Conv2d(c5, k, 1)
        self.up2_pool5 = nn.ConvTranspose2d(k, k, 4, stride=2, padding=1, bias=False, groups=k)
        self.up2_pool4 = nn.ConvTranspose2d(k, k, 4, stride=2, padding=1, bias=False, groups=k)
        self.register_buffer("up8_kernel", bilinear_kernel(8)[None, None].repeat(k, 1, 1, 1),
                             persistent=False)  # [K, 1, 16, 16]
        if self.pixel_path and self.proposal_pixels:
            h = self.pixel_hidden
            self.pixel = proposal_mlp(features, h, 2)
            scan = self.scan_channels
            if scan:  # from pool2 (stride 4)
                c2 = scaled_channels(VGG16_BLOCKS[1][1], self.width)
                self.scan_local = nn.Sequential(nn.Conv2d(c2, scan, 1), nn.ReLU(inplace=True), nn.BatchNorm2d(scan))
            # with the patch this head is replaced by a wider one after the others are drawn (below); built
            # here all the same, so that the backbone's draws are those of the model without the patch
            self.head = nn.Sequential(nn.Linear(h + k + 5 * scan, h), nn.ReLU(inplace=True),
                                      nn.BatchNorm1d(h), nn.Linear(h, 1))
        elif self.pixel_path:
            h = self.pixel_hidden
            self.pixel = nn.Sequential(nn.Conv2d(features, h, 1), nn.ReLU(inplace=True), nn.BatchNorm2d(h),
                                       nn.Conv2d(h, h, 1), nn.ReLU(inplace=True), nn.BatchNorm2d(h))
            self.head = nn.Sequential(nn.Conv2d(h + k, h, 1), nn.ReLU(inplace=True), nn.BatchNorm2d(h),
                                      nn.Conv2d(h, 1, 1))
        self._init_weights()
        # what the proposal pixels' heads read: the pixel path, the context (K), the scans' 5 S, the patch's features
        h = self.pixel_hidden
        joined = h + k + 5 * self.scan_channels + (CROP_FEATURES if self.crop_size else 0) + (k if self.path_points else 0)
        if self.crop_size or self.path_points:  # built after the other weights are drawn: those stay as without it
            self.head = nn.Sequential(nn.Linear(joined, h), nn.ReLU(inplace=True), nn.BatchNorm1d(h), nn.Linear(h, 1))
        if self.crop_size:
            self.crop = oriented_patch_cnn(self.crop_size)
            kaiming_init_convs(self.crop)
        if self.path_points:  # each point's K context values -> K, the largest over the points
            self.path_point_mlp = nn.Sequential(nn.Linear(k, k), nn.ReLU(inplace=True))
        if self.reason_classes:  # built after the other weights are drawn: those stay as without it
            self.reason_head = nn.Sequential(nn.Linear(joined, h), nn.ReLU(inplace=True), nn.BatchNorm1d(h),
                                             nn.Linear(h, self.reason_classes))

    def _init_weights(self) -> None:
        kaiming_init_convs(self)
        # FCN-8s: skip scores start at zero so training begins from the coarse (pool5) prediction.
        for score in (self.score_pool3, self.score_pool4):
            nn.init.zeros_(score.weight)
        nn.init.normal_(self.score_pool5.weight, std=0.01)
        with torch.no_grad():
            for up in (self.up2_pool5, self.up2_pool4):
                up.weight.copy_(bilinear_kernel(2)[None, None].repeat(self.context_channels, 1, 1, 1))


    def config(self) -> dict:
        """JSON-safe constructor arguments: `VGG16FCN(**model.config())` rebuilds the architecture."""
        config = {"in_channels": self.in_channels, "width": self.width}
        if self.pixel_path:  # the seed's layout keeps its two-key config
            config.update(context_channels=self.context_channels, pixel_path=True, pixel_hidden=self.pixel_hidden)
        if self.scan_channels:  # absent when off: older configs hold
            config.update(scan_channels=self.scan_channels, scan_spread=self.scan_spread)
        if self.crop_size:
            config["crop_size"] = self.crop_size
        if self.context_dropout:
            config["context_dropout"] = self.context_dropout
        if self.path_points:
            config["path_points"] = self.path_points
        return {**config, **input_options_config(self)}

    def forward(self, x: Tensor, with_reasons: bool = False):
        """Logits [B, 1, H, W]; with_reasons: (logits, reason logits [P, C] of the P proposal pixels in
        mask order or None where a training batch has fewer than 2, proposal mask [B, H, W])."""
        if with_reasons and not self.reason_classes:
            raise ValueError("with_reasons=True needs a model built with reason_classes > 0")
        h, w = x.shape[-2:]
        x = prepared_input(self, x)  # [B, C (+ 2), H, W]
        raw = x
        x = self.input_norm(x)  # [B, C, H, W]
        pixel = self.pixel(x) if self.pixel_path and not self.proposal_pixels else None  # [B, hidden, H, W]
        # Pad after normalising so the padding is 0 = the channel mean, i.e. an uninformative value.
        pad_h, pad_w = (-h) % TOTAL_STRIDE, (-w) % TOTAL_STRIDE
        x = F.pad(x, (0, pad_w, 0, pad_h))  # [B, C, Hp, Wp], Hp, Wp multiples of 32

        pools = []
        for block in self.blocks:
            x = block(x)
            pools.append(x)
        pool3, pool4, pool5 = pools[2:]  # strides 8, 16, 32
        scans = None
        if self.scan_channels:  # on the stride-4 cells that hold image pixels (not the padding)
            cells = self.scan_local(pools[1])[..., :-(-h // SCAN_STRIDE), :-(-w // SCAN_STRIDE)]  # [B, S, h', w']
            scans = directional_scans(cells, self.scan_spread)  # [B, 5S, h', w']

        score: Tensor = upsample_edge_clamped(self.up2_pool5, self.score_pool5(pool5), 2)  # [B, 1, Hp/16, Wp/16]
        score = upsample_edge_clamped(self.up2_pool4, score + self.score_pool4(pool4), 2)  # [B, 1, Hp/8, Wp/8]
        score = score + self.score_pool3(pool3)
        up8 = lambda s: F.conv_transpose2d(s, self.up8_kernel, stride=8, padding=4, groups=s.shape[1])  # noqa: E731
        score = upsample_edge_clamped(up8, score, 8)  # [B, K, Hp, Wp]
        score = score[..., :h, :w]  # [B, K, H, W]
        if self.proposal_pixels:
            mask = raw[:, self.proposal_channel] >= 0  # [B, H, W]
            rows = _gather(raw, mask)  # [P, C]
            context = _gather(score, mask)  # [P, K]
            if scans is not None:  # each proposal pixel reads its cell
                context = torch.cat([context, _gather(_cells_to_pixels(scans, SCAN_STRIDE, h, w), mask)], dim=1)

            def joined():  # [P, hidden + K (+ 5 scans) (+ CROP_FEATURES)], run only where _scatter asks
                parts = [context]
                if self.crop_size:
                    parts.append(self.crop(oriented_depth_patches(raw[:, 0], mask, rows[:, self.proposal_channel],
                                                                  self.crop_size)))
                if self.path_points:
                    parts.append(self._path_point_context(raw, score, mask))
                around = torch.cat(parts, dim=1)  # [P, K (+ ...)]: what the proposal's neighbourhood says
                if self.training and self.context_dropout:  # whole rows: the head must also do without it
                    keep = torch.rand(around.shape[0], 1, device=around.device) >= self.context_dropout
                    around = around * keep.to(around.dtype) / (1 - self.context_dropout)
                return torch.cat([self.pixel(rows), around], dim=1)
            if not with_reasons:
                return _scatter(lambda: self.head(joined()), mask, rows, self.training, anchor=score)
            return _with_reasons(joined, self.head, self.reason_head, mask, rows, self.training, anchor=score)
        if pixel is None:
            return score  # [B, 1, H, W]
        return self.head(torch.cat([pixel, score], dim=1))  # [B, 1, H, W]


    def _path_point_context(self, raw: Tensor, score: Tensor, mask: Tensor) -> Tensor:
        """[P, K]: the context score [B, K, H, W] read at each proposal's path points (the last 2 path_points
        input channels of raw, (u + 0.5) / W and (v + 0.5) / H each), through path_point_mlp, the largest
        over the points. The pixels are whole (a gather: deterministic on every device)."""
        h, w = score.shape[-2:]
        n, k = self.path_points, score.shape[1]
        index = mask.nonzero()  # [P, 3] (batch, v, u), the order of _gather
        xy = _gather(raw[:, self.in_channels - 2 * n:self.in_channels], mask).reshape(-1, n, 2)  # [P, n, 2]
        u = torch.floor(xy[..., 0] * w).long().clamp(0, w - 1)
        v = torch.floor(xy[..., 1] * h).long().clamp(0, h - 1)
        flat = (index[:, 0, None] * h + v) * w + u  # [P, n]
        features = score.permute(0, 2, 3, 1).reshape(-1, k)[flat]  # [P, n, K]
        return self.path_point_mlp(features).amax(dim=1)


class PixelMLP(nn.Module):
    """The context-free baseline: x [B, C, H, W] -> logits [B, 1, H, W] through 1x1 convolutions only
    (an MLP applied to each pixel's own channel values), with the FCN's input BatchNorm and its
    conv -> ReLU -> BatchNorm pattern."""

    def __init__(self, in_channels: int = 8, hidden: int = 128, layers: int = 3, proposal_pixels: bool = False,
                 proposal_channel: int = 3, point_features: bool = False, reason_classes: int = 0):
        super().__init__()
        if in_channels < 1 or hidden < 1 or layers < 1:
            raise ValueError(f"in_channels, hidden and layers must be >= 1, got {in_channels}, {hidden}, {layers}")
        self.in_channels, self.hidden, self.layers = int(in_channels), int(hidden), int(layers)
        self.proposal_pixels, self.proposal_channel = bool(proposal_pixels), int(proposal_channel)
        self.point_features = bool(point_features)
        features = self.in_channels + (2 if self.point_features else 0)
        if not 0 <= self.proposal_channel < self.in_channels:
            raise ValueError(f"proposal_channel must index an input channel, got {proposal_channel}")
        self.reason_classes = _check_reason_classes(reason_classes, self.proposal_pixels)
        if self.proposal_pixels:  # the same MLP as Linear layers over the gathered proposal pixels
            self.mlp = nn.Sequential(proposal_mlp(features, self.hidden, self.layers),
                                     nn.Linear(self.hidden, 1))
            if self.reason_classes:  # its own last layer on the shared hidden layers
                self.reason_out = nn.Linear(self.hidden, self.reason_classes)
            return
        self.input_norm = nn.BatchNorm2d(features)
        body: list[nn.Module] = []
        c_in = features
        for _ in range(self.layers):
            body += [nn.Conv2d(c_in, self.hidden, 1), nn.ReLU(inplace=True), nn.BatchNorm2d(self.hidden)]
            c_in = self.hidden
        self.body = nn.Sequential(*body)
        self.out = nn.Conv2d(self.hidden, 1, 1)
        kaiming_init_convs(self)

    def config(self) -> dict:
        config = {"arch": "pixel_mlp", "in_channels": self.in_channels, "hidden": self.hidden, "layers": self.layers}
        return {**config, **input_options_config(self)}

    def forward(self, x: Tensor, with_reasons: bool = False):
        """As VGG16FCN.forward."""
        if with_reasons and not self.reason_classes:
            raise ValueError("with_reasons=True needs a model built with reason_classes > 0")
        x = prepared_input(self, x)  # [B, C (+ 2), H, W]
        if self.proposal_pixels:
            mask = x[:, self.proposal_channel] >= 0  # [B, H, W]
            rows = _gather(x, mask)  # [P, C]
            if not with_reasons:
                return _scatter(lambda: self.mlp(rows), mask, rows, self.training, anchor=self.mlp[-1].bias)
            return _with_reasons(lambda: self.mlp[0](rows), self.mlp[1], self.reason_out, mask, rows, self.training,
                                 anchor=self.mlp[-1].bias)
        return self.out(self.body(self.input_norm(x)))  # [B, 1, H, W]


def _check_reason_classes(reason_classes: int, proposal_pixels: bool) -> int:
    if isinstance(reason_classes, bool) or int(reason_classes) != reason_classes or reason_classes < 0:
        raise ValueError(f"reason_classes must be an integer >= 0, got {reason_classes!r}")
    if reason_classes and not proposal_pixels:
        raise ValueError("reason_classes > 0 needs proposal_pixels=True (the reason head reads proposal pixels)")
    return int(reason_classes)


def _with_reasons(features_fn, head, reason_head, mask: Tensor, rows: Tensor, training: bool, anchor: Tensor):
    """(logits [B, 1, H, W], reason logits [P, C] or None, mask): both heads on the same features, computed
    once; None where _scatter leaves a training batch at 0 (fewer than 2 proposals for the BatchNorms)."""
    shared = {}

    def logits_fn():
        shared["features"] = features_fn()
        return head(shared["features"])

    logits = _scatter(logits_fn, mask, rows, training, anchor)
    reasons = reason_head(shared["features"]) if "features" in shared else None
    return logits, reasons, mask


def input_options_config(model) -> dict:
    """The config keys of the input options both networks share (absent when off: older configs hold)."""
    config = {}
    if model.proposal_pixels:
        config.update(proposal_pixels=True, proposal_channel=model.proposal_channel)
    if model.point_features:
        config["point_features"] = True
    if model.reason_classes:
        config["reason_classes"] = model.reason_classes
    return config


def prepared_input(model, x: Tensor) -> Tensor:
    """x [B, C, H, W] checked against the model's in_channels, with the point features where it asks."""
    if x.ndim != 4 or x.shape[1] != model.in_channels:
        raise ValueError(f"expected input [B, {model.in_channels}, H, W], got {tuple(x.shape)}")
    return with_point_features(x) if model.point_features else x


def with_point_features(x: Tensor) -> Tensor:
    """x [B, C, H, W] (channel 0 depth, 1 and 2 the pixel's (u + 0.5) / W and (v + 0.5) / H) ->
    [B, C + 2, H, W] with (u' - 1/2) d and (v' - 1/2) d appended."""
    depth = x[:, :1]
    return torch.cat([x, (x[:, 1:2] - 0.5) * depth, (x[:, 2:3] - 0.5) * depth], dim=1)


def proposal_mlp(in_channels: int, hidden: int, layers: int) -> nn.Sequential:
    """[P, C] -> [P, hidden]: input BatchNorm, then `layers` x (Linear -> ReLU -> BatchNorm), the FCN's
    normalise-after-activation pattern, over proposal pixels."""
    body: list[nn.Module] = [nn.BatchNorm1d(in_channels)]
    c_in = in_channels
    for _ in range(layers):
        body += [nn.Linear(c_in, hidden), nn.ReLU(inplace=True), nn.BatchNorm1d(hidden)]
        c_in = hidden
    return nn.Sequential(*body)


def _cells_to_pixels(cells: Tensor, stride: int, h: int, w: int) -> Tensor:
    """[B, C, h', w'] cell values -> [B, C, h, w], each pixel its cell's (nearest-neighbour upsampling by
    expansion: its backward is a sum, deterministic on every device)."""
    b, c, hc, wc = cells.shape
    up = cells[:, :, :, None, :, None].expand(b, c, hc, stride, wc, stride).reshape(b, c, hc * stride, wc * stride)
    return up[..., :h, :w]


def directional_scans(local: Tensor, spread: int) -> Tensor:
    """local [B, S, H, W] -> [B, 5 S, H, W]: the local features, then for each of the four directions (down,
    up, right, left) the running maximum of the features from the pixel to that image edge, taken over a
    band of +-spread columns (rows for the left/right scans) around it.

    The running maximum is a Hillis-Steele scan (ceil(log2 n) shifted maxima) rather than torch.cummax,
    whose backward scatters and has no deterministic CUDA version; max has a plain gradient."""
    if spread:
        band_v = F.max_pool2d(local, (1, 2 * spread + 1), stride=1, padding=(0, spread))  # widened along u
        band_u = F.max_pool2d(local, (2 * spread + 1, 1), stride=1, padding=(spread, 0))  # widened along v
    else:
        band_v = band_u = local
    return torch.cat([local, _running_max(band_v, -2, True), _running_max(band_v, -2, False),
                      _running_max(band_u, -1, True), _running_max(band_u, -1, False)], dim=1)


def _running_max(x: Tensor, dim: int, towards_end: bool) -> Tensor:
    """out[..., i, ...] = max of x over indices i..n-1 along dim (towards_end) or 0..i (not)."""
    n = x.shape[dim]
    shift = 1
    while shift < n:
        if towards_end:  # pull values from index i + shift; past the end, the last value (already in the max)
            edge = x.narrow(dim, n - 1, 1).expand_as(x.narrow(dim, 0, shift))
            moved = torch.cat([x.narrow(dim, shift, n - shift), edge], dim=dim)
        else:  # from i - shift; before the start, the first value
            edge = x.narrow(dim, 0, 1).expand_as(x.narrow(dim, 0, shift))
            moved = torch.cat([edge, x.narrow(dim, 0, n - shift)], dim=dim)
        x = torch.maximum(x, moved)
        shift *= 2
    return x


def kaiming_init_convs(module: nn.Module) -> None:
    """Every Conv2d under `module`, in module order: He-normal weights (fan out, ReLU), zero biases."""
    for conv in module.modules():
        if isinstance(conv, nn.Conv2d):
            nn.init.kaiming_normal_(conv.weight, mode="fan_out", nonlinearity="relu")
            nn.init.zeros_(conv.bias)


def oriented_patch_cnn(size: int) -> nn.Sequential:
    """[P, 2, S, S] patches -> [P, CROP_FEATURES]: two stride-2 conv3x3 stages (16, 32 channels) -> a linear
    layer, each followed by ReLU then BatchNorm (the FCN's pattern). A full-resolution first stage costs 4x as
    much: forward and backward of 1,000 patches (a batch's proposals) at S = 20, one thread, 0.25 s against 0.06 s."""
    cells = -(-(-(-size // 2)) // 2)  # ceil(ceil(S / 2) / 2): the side after two stride-2 convs
    layers: list[nn.Module] = []
    for c_in, c_out, stride in ((2, 16, 2), (16, 32, 2)):
        layers += [nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1), nn.ReLU(inplace=True), nn.BatchNorm2d(c_out)]
    layers += [nn.Flatten(), nn.Linear(32 * cells * cells, CROP_FEATURES), nn.ReLU(inplace=True),
               nn.BatchNorm1d(CROP_FEATURES)]
    return nn.Sequential(*layers)


@torch.no_grad()
def oriented_depth_patches(depth: Tensor, mask: Tensor, theta: Tensor, size: int) -> Tensor:
    """depth [B, H, W] metres (0 = no return), mask [B, H, W] (P proposal pixels), theta [P] rad ->
    [P, 2, S, S]: around each proposal pixel (in mask order), the nearest pixels on axes (cos theta, sin theta)
    and (-sin theta, cos theta) in (u, v), one pixel apart, at whole offsets -S//2 .. S - 1 - S//2 (the
    proposal's own pixel at [S//2, S//2]; half offsets would land on .5 at theta = 0 and read every other
    pixel twice); channel 0 their depth minus the proposal's, clipped to +-CROP_DEPTH_RANGE and scaled to +-1
    (0 where there is no return), channel 1 1 where a pixel is inside the image and has a return (and so has
    the proposal's), else 0. Positions in float32 whatever the depth's dtype."""
    h, w = depth.shape[-2:]
    index = mask.nonzero()  # [P, 3] (batch, v, u), the order of _gather
    offsets = (torch.arange(size, device=depth.device) - size // 2).to(torch.float32)  # [S]
    along, across = offsets[None, :], offsets[:, None]  # [1, S] columns along the closing axis, [S, 1] rows
    theta = theta.to(torch.float32)
    cos_t, sin_t = torch.cos(theta)[:, None, None], torch.sin(theta)[:, None, None]  # [P, 1, 1]
    u = torch.round(index[:, 2, None, None] + cos_t * along - sin_t * across).long()  # [P, S, S]
    v = torch.round(index[:, 1, None, None] + sin_t * along + cos_t * across).long()
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    flat = (index[:, 0, None, None] * h + v.clamp(0, h - 1)) * w + u.clamp(0, w - 1)  # [P, S, S]
    values = depth.reshape(-1)[flat]  # [P, S, S]
    centre = depth[index[:, 0], index[:, 1], index[:, 2]][:, None, None]  # [P, 1, 1]
    valid = inside & (values > 0) & (centre > 0)
    relative = ((values - centre).clamp(-CROP_DEPTH_RANGE, CROP_DEPTH_RANGE) / CROP_DEPTH_RANGE) * valid
    return torch.stack([relative, valid.to(depth.dtype)], dim=1)


def _gather(x: Tensor, mask: Tensor) -> Tensor:
    """x [B, C, H, W], mask [B, H, W] -> [P, C], the channel vectors of the P masked pixels in order."""
    return x.permute(0, 2, 3, 1)[mask]


def _scatter(values_fn, mask: Tensor, rows: Tensor, training: bool, anchor: Tensor) -> Tensor:
    """Logits [B, 1, H, W]: values_fn() [P, 1] at the masked pixels, 0 elsewhere. A BatchNorm in training
    needs two proposals at least: a batch with fewer gets 0 everywhere (a zero gradient from it; `anchor`,
    a tensor of the graph, keeps the output attached to it so that backward still runs)."""
    out = rows.new_zeros(mask.shape) + 0.0 * anchor.sum()  # [B, H, W]
    if rows.shape[0] >= 2 or (rows.shape[0] == 1 and not training):
        values = values_fn()[:, 0]
        out = out.to(values.dtype).masked_scatter(mask, values)  # bf16 under autocast: the values' dtype
    return out[:, None]


def upsample_edge_clamped(transposed_conv, score: Tensor, factor: int) -> Tensor:
    """Apply a stride-`factor` transposed conv to score [B, C, h, w] -> [B, C', factor h, factor w].

    A plain transposed conv sees zeros beyond the border and so shrinks the outermost output pixels towards
    0; padding by one replicated pixel first and cropping it away reproduces edge-clamped bilinear
    interpolation (F.interpolate, align_corners=False) exactly when the kernel is bilinear.
    """
    h, w = score.shape[-2:]
    # Edge replication by concatenation: F.pad(mode="replicate") has no deterministic CUDA backward.
    score = torch.cat([score[..., :1, :], score, score[..., -1:, :]], dim=-2)
    score = torch.cat([score[..., :1], score, score[..., -1:]], dim=-1)  # [B, C, h+2, w+2]
    up = transposed_conv(score)  # [B, C', factor (h+2), factor (w+2)]
    return up[..., factor:factor * (h + 1), factor:factor * (w + 1)]




def build_model(model_config) -> nn.Module:
    """The network a model config names: {"arch": "pixel_mlp", ...} or VGG16FCN's keys (arch optional)."""
    config = dict(model_config)
    arch = config.pop("arch", "vgg16_fcn")
    classes = {"vgg16_fcn": VGG16FCN, "pixel_mlp": PixelMLP}
    if arch not in classes:
        raise ValueError(f"model arch {arch!r} is not one of {ARCHITECTURES}")
    import inspect

    allowed = set(inspect.signature(classes[arch]).parameters)
    unknown = sorted(set(config) - allowed)
    if unknown:
        raise ValueError(f"unknown model_config key(s) for {arch}: {', '.join(map(repr, unknown))}; "
                         f"allowed: {sorted(allowed)}")
    return classes[arch](**config)
