"""Training settings (no torch import: the config check reads them before any task runs)."""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

ARCHITECTURES = ("vgg16_fcn", "pixel_mlp")
LR_SCHEDULES = ("constant", "cosine")  # cosine: lr * (1 + cos(pi * epoch / max_epochs)) / 2, per epoch
PRECISIONS = ("32", "bf16")  # training arithmetic: fp32, or bfloat16 autocast (AMX / AVX512-BF16 CPUs, recent GPUs)
BEST_METRICS = ("val_loss", "val_accuracy", "val_safety", "val_recall")  # the loss lowest, the others highest


@dataclass(frozen=True)
class TrainParams:
    width: float = 1.0  # channel multiplier of the VGG16 backbone
    arch: str = "vgg16_fcn"  # | "pixel_mlp" (the context-free baseline)
    pixel_path: bool = False  # vgg16_fcn: a per-pixel path from the inputs joined with the FCN's context
    context_channels: int = 1  # vgg16_fcn with pixel_path: channels of the upsampled context
    pixel_hidden: int = 64  # width of the pixel path (vgg16_fcn) or of the MLP (pixel_mlp)
    proposal_pixels: bool = False  # the per-pixel layers over proposal pixels only (their BatchNorms too)
    point_features: bool = False  # append (u' - 1/2) depth and (v' - 1/2) depth to the inputs
    scan_channels: int = 0  # vgg16_fcn with the pixel path on proposal pixels: directional-scan context (0 = off)
    scan_spread: int = 1  # the scans' band: +- this many stride-4 cells across the scan direction
    max_epochs: int = 30
    batch_size: int = 5
    lr: float = 0.01
    momentum: float = 0.9
    weight_decay: float = 5e-4
    alpha: float = 0.25  # focal-loss class weight of the positive ("reachable") class; < 0 disables it
    gamma: float = 2.0  # focal-loss focusing exponent
    targeted: bool = True  # loss on proposal pixels only; False = over all pixels (the ablation)
    seed: int = 0
    num_threads: int | None = None  # torch intra-op threads during training; None leaves torch's setting
    precision: str = "32"  # "32" | "bf16": the forward and backward under bfloat16 autocast (weights, loss fp32)
    lr_schedule: str = "constant"  # | "cosine": the rate annealed from lr towards 0 over max_epochs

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
        if self.num_threads is not None and self.num_threads < 1:
            raise ValueError(f"num_threads must be >= 1 or None, got {self.num_threads}")
        if self.scan_channels < 0 or self.scan_spread < 0:
            raise ValueError(f"model.scan_channels and model.scan_spread must be >= 0, got "
                             f"{self.scan_channels}, {self.scan_spread}")
        if self.scan_channels and (self.arch != "vgg16_fcn" or not (self.pixel_path and self.proposal_pixels)):
            raise ValueError("model.scan_channels > 0 needs arch vgg16_fcn with model.pixel_path=true and "
                             "model.proposal_pixels=true (model=fcn_pixel)")
        if self.arch == "vgg16_fcn" and not self.pixel_path and (self.context_channels != 1 or self.proposal_pixels):
            raise ValueError("model.context_channels > 1 and model.proposal_pixels need model.pixel_path=true")

    @classmethod
    def from_dict(cls, d: Mapping) -> "TrainParams":
        """Build from a config mapping; missing keys take defaults, unknown keys are an error."""
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - set(fields))
        if unknown:
            raise ValueError(f"unknown TrainParams key(s): {', '.join(map(repr, unknown))}; "
                             f"allowed: {', '.join(fields)}")
        kwargs = {}
        for key, value in d.items():
            kwargs[key] = _coerce(key, value)
        return cls(**kwargs)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


_INT_FIELDS = {"max_epochs", "batch_size", "seed", "context_channels", "pixel_hidden", "scan_channels",
               "scan_spread"}
_FLOAT_FIELDS = {"width", "lr", "momentum", "weight_decay", "alpha", "gamma"}


def _coerce(key: str, value):
    """Config files give ints where floats are meant (lr: 1) and vice versa; accept only lossless cases."""
    if key in ("targeted", "pixel_path", "proposal_pixels", "point_features"):
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(f"TrainParams.{key} must be a bool, got {value!r}")
        return bool(value)
    if key == "precision":
        if isinstance(value, int) and not isinstance(value, bool):
            value = str(value)  # `train.precision=32` on the command line is an int
        if value not in PRECISIONS:
            raise ValueError(f"train.precision must be one of {', '.join(PRECISIONS)}, got {value!r}")
        return str(value)
    if key == "lr_schedule":
        if value not in LR_SCHEDULES:
            raise ValueError(f"train.lr_schedule must be one of {', '.join(LR_SCHEDULES)}, got {value!r}")
        return str(value)
    if key == "arch":
        if value not in ARCHITECTURES:
            raise ValueError(f"TrainParams.arch must be one of {ARCHITECTURES}, got {value!r}")
        return str(value)
    if key == "num_threads" and value is None:
        return None
    if key in _INT_FIELDS or key == "num_threads":
        if isinstance(value, (bool, np.bool_)) or not float(value).is_integer():
            raise ValueError(f"TrainParams.{key} must be an integer, got {value!r}")
        return int(value)
    if key in _FLOAT_FIELDS:
        if isinstance(value, (bool, np.bool_)):
            raise ValueError(f"TrainParams.{key} must be a number, got {value!r}")
        return float(value)
    raise AssertionError(f"unhandled TrainParams field {key}")  # every field is listed above
