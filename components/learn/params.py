"""Training settings (no torch import: the config check reads them before any task runs)."""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field

from components.params import params_from_dict

ARCHITECTURES = ("vgg16_fcn", "pixel_mlp")
LR_SCHEDULES = ("constant", "cosine")  # cosine: lr * (1 + cos(pi * epoch / max_epochs)) / 2, per epoch
PRECISIONS = ("32", "bf16")  # training arithmetic: fp32, or bfloat16 autocast (AMX / AVX512-BF16 CPUs, recent GPUs)
REASON_CLASSES = 4  # the label reasons of plan_check: 0 reachable, 1 no IK, 2 gripper in collision, 3 path
BEST_METRICS = ("val_loss", "val_accuracy", "val_safety", "val_recall")  # the loss lowest, the others highest


def _key(config_key: str, default, choices: tuple[str, ...] | None = None):
    """A field read from another config subtree than `train`: errors name `config_key`."""
    return field(default=default, metadata={"key": config_key, **({"choices": choices} if choices else {})})


@dataclass(frozen=True)
class TrainParams:
    # `key`: the config key a field comes from (model / loss subtrees; the rest from train), named in errors
    width: float = _key("model.width", 1.0)  # channel multiplier of the VGG16 backbone
    arch: str = _key("model.arch", "vgg16_fcn", choices=ARCHITECTURES)  # | "pixel_mlp" (the context-free baseline)
    pixel_path: bool = _key("model.pixel_path", False)  # vgg16_fcn: a per-pixel path from the inputs joined with the FCN's context
    context_channels: int = _key("model.context_channels", 1)  # vgg16_fcn with pixel_path: channels of the upsampled context
    pixel_hidden: int = _key("model.pixel_hidden", 64)  # width of the pixel path (vgg16_fcn) or of the MLP (pixel_mlp)
    proposal_pixels: bool = _key("model.proposal_pixels", False)  # the per-pixel layers over proposal pixels only (their BatchNorms too)
    point_features: bool = _key("model.point_features", False)  # append (u' - 1/2) depth and (v' - 1/2) depth to the inputs
    scan_channels: int = _key("model.scan_channels", 0)  # vgg16_fcn with the pixel path on proposal pixels: directional-scan context (0 = off)
    scan_spread: int = _key("model.scan_spread", 1)  # the scans' band: +- this many stride-4 cells across the scan direction
    crop_size: int = _key("model.crop_size", 0)  # vgg16_fcn with the pixel path on proposal pixels: side of the oriented depth patch (0 = off)
    context_dropout: float = _key("model.context_dropout", 0.0)  # vgg16_fcn, as crop_size: chance a proposal's context is zeroed in training
    # the path channels' image points (model.path_points: 2 a quarter, their (u', v') the last input channels);
    # vgg16_fcn with the pixel path on proposal pixels reads its context at them, other networks read them as inputs
    path_points: bool = _key("model.path_points", False)
    max_epochs: int = 30
    batch_size: int = 5
    lr: float = 0.01
    momentum: float = 0.9
    weight_decay: float = 5e-4
    alpha: float = _key("loss.alpha", 0.25)  # focal-loss class weight of the positive ("reachable") class; < 0 disables it
    gamma: float = _key("loss.gamma", 2.0)  # focal-loss focusing exponent
    targeted: bool = _key("loss.targeted", True)  # loss on proposal pixels only; False = over all pixels (the ablation)
    seed: int = 0
    num_threads: int | None = None  # torch intra-op threads during training; None leaves torch's setting
    # "32" | "bf16": the forward and backward under bfloat16 autocast (weights, loss fp32)
    precision: str = field(default="32", metadata={"choices": PRECISIONS})
    # | "cosine": the rate annealed from lr towards 0 over max_epochs
    lr_schedule: str = field(default="constant", metadata={"choices": LR_SCHEDULES})
    # > 0: an exponential moving average of the weights (and BatchNorm statistics), updated after every
    # step with decay min(ema_decay, (1 + t) / (10 + t)); validation and the returned weights are the average's
    ema_decay: float = 0.0
    # > 0: an auxiliary loss, this weight times the cross-entropy of a second head that names each training
    # proposal's label reason (REASON_CLASSES: reachable, no IK, gripper, path); it needs the reasons
    reason_weight: float = 0.0

    def __post_init__(self):
        if not self.width > 0:
            raise ValueError(f"width must be > 0, got {self.width}")
        for name in ("max_epochs", "batch_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not self.lr > 0:
            raise ValueError(f"lr must be > 0, got {self.lr}")
        if not 0 <= self.momentum < 1:
            raise ValueError(f"momentum must be in [0, 1), got {self.momentum}")
        if self.weight_decay < 0:
            raise ValueError(f"weight_decay must be >= 0, got {self.weight_decay}")
        if self.alpha > 1:
            raise ValueError(f"alpha must be <= 1 (negative disables class weighting), got {self.alpha}")
        if self.gamma < 0:
            raise ValueError(f"gamma must be >= 0, got {self.gamma}")
        if not 0 <= self.ema_decay < 1:
            raise ValueError(f"train.ema_decay must be in [0, 1) (0 = off), got {self.ema_decay}")
        if not self.reason_weight >= 0:
            raise ValueError(f"train.reason_weight must be >= 0 (0 = off), got {self.reason_weight}")
        if self.reason_weight > 0 and not self.proposal_pixels:
            raise ValueError("train.reason_weight > 0 needs model.proposal_pixels=true (model=fcn_pixel or pixel_mlp)")
        if self.num_threads is not None and self.num_threads < 1:
            raise ValueError(f"num_threads must be >= 1 or None, got {self.num_threads}")
        if self.scan_channels < 0 or self.scan_spread < 0:
            raise ValueError(f"model.scan_channels and model.scan_spread must be >= 0, got "
                             f"{self.scan_channels}, {self.scan_spread}")
        if isinstance(self.crop_size, bool) or int(self.crop_size) != self.crop_size or self.crop_size < 0 \
                or 0 < self.crop_size < 4:
            raise ValueError(f"model.crop_size must be 0 (off) or an integer >= 4, got {self.crop_size!r}")
        if isinstance(self.context_dropout, bool) or not 0 <= self.context_dropout < 1:
            raise ValueError(f"model.context_dropout must be in [0, 1) (0 = off), got {self.context_dropout!r}")
        if not isinstance(self.path_points, bool):
            raise ValueError(f"model.path_points must be true or false, got {self.path_points!r}")
        for option in ("scan_channels", "crop_size", "context_dropout"):  # each extends the proposal pixels' head
            if getattr(self, option) and (self.arch != "vgg16_fcn" or not (self.pixel_path and self.proposal_pixels)):
                raise ValueError(f"model.{option} > 0 needs arch vgg16_fcn with model.pixel_path=true and "
                                 f"model.proposal_pixels=true (model=fcn_pixel), or model.{option}=0")
        if self.arch == "vgg16_fcn" and not self.pixel_path and (self.context_channels != 1 or self.proposal_pixels):
            raise ValueError("model.context_channels > 1 and model.proposal_pixels need model.pixel_path=true")

    @classmethod
    def from_dict(cls, d: Mapping) -> "TrainParams":
        """Build from a config mapping; missing keys take defaults, unknown keys are an error."""
        return params_from_dict(cls, d, "train", ignore=())

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)
