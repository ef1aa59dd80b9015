"""Train the reachability FCN on in-memory encoded scenes, serialise weights, and predict probabilities."""
from __future__ import annotations

import io
import logging
import os
import time
import warnings
from collections.abc import Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from components.learn.fcn import build_model  # noqa: F401  (re-exported for the predictor)
from components.learn.params import BEST_METRICS, REASON_CLASSES, TrainParams  # noqa: F401  (BEST_METRICS: re-exported)

DEVICES = ("cpu", "cuda")
log = logging.getLogger("components.learn.train")


@dataclass
class TrainResult:
    state_dict: dict[str, np.ndarray]  # model weights and BatchNorm buffers, on CPU
    model_config: dict  # build_model(model_config) rebuilds the architecture
    history: list[dict]  # one dict per epoch: epoch, train_loss (+ val_loss, val_accuracy, ... with val)
    seconds: float  # wall time of Trainer.fit
    params: dict = field(default_factory=dict)  # the TrainParams used
    metrics_csv: str | None = None  # the CSV logger's training curves
    best_epoch: int | None = None  # with keep_best: the epoch whose weights state_dict holds
    best_metric: str | None = None  # with keep_best: the history key that chose it

    @property
    def val_history(self) -> list[dict]:
        """The validation metrics per epoch ({epoch, val_loss, val_accuracy, val_safety, ...}); [] without val."""
        return [{k: v for k, v in h.items() if k == "epoch" or k.startswith("val_")} for h in self.history
                if "val_loss" in h]


def state_dict_to_bytes(state_dict: Mapping, metadata: Mapping[str, str] | None = None) -> bytes:
    """The weights {name: tensor or array} as one safetensors file (bytes): portable, and loaded without
    unpickling anything (safetensors.numpy.load, safetensors.torch.load, or any safetensors reader).
    `metadata`: str -> str pairs kept in the file's header (e.g. the model config as JSON)."""
    from safetensors.numpy import save

    # .copy(order="C"), not np.ascontiguousarray: that makes 0-d arrays (BatchNorm's counters) 1-d
    arrays = {str(k): (v.detach().cpu().numpy() if isinstance(v, torch.Tensor) else np.asarray(v)).copy(order="C")
              for k, v in state_dict.items()}
    return save(arrays, metadata=None if metadata is None else {str(k): str(v) for k, v in metadata.items()})


def load_state_dict_bytes(b: bytes) -> dict[str, np.ndarray]:
    """Inverse of state_dict_to_bytes. Train artifacts written before the safetensors format hold a
    torch.save blob (a zip): those load with weights_only=True, which refuses anything but tensors."""
    b = bytes(b)
    if b[:2] == b"PK":  # the earlier format
        loaded = torch.load(io.BytesIO(b), map_location="cpu", weights_only=True)
        if not isinstance(loaded, dict) or not all(isinstance(v, torch.Tensor) for v in loaded.values()):
            raise ValueError("bytes do not hold a {name: tensor} state dict")
        return {k: v.numpy() for k, v in loaded.items()}
    from safetensors.numpy import load

    try:
        return dict(load(b))
    except Exception as err:  # safetensors raises its own error types for a bad header
        raise ValueError(f"bytes are neither a safetensors file nor a weights-only torch state dict: {err}") from err


def _state_dict_numpy(model: nn.Module) -> dict[str, np.ndarray]:
    return {k: v.detach().cpu().numpy().copy() for k, v in model.state_dict().items()}


def parse_device(device: str) -> tuple[str, int | None]:
    """'cpu' -> ('cpu', None); 'cuda' -> ('cuda', None: the current device); 'cuda:N' -> ('cuda', N).
    Anything else is a ValueError naming the value (no CUDA check here: see check_device)."""
    text = str(device)
    if text in DEVICES:
        return text, None
    kind, _, index = text.partition(":")
    if kind == "cuda" and index.isdigit():
        return "cuda", int(index)
    raise ValueError(f"device must be 'cpu', 'cuda' or 'cuda:N' (N = 0, 1, ...), got {device!r}")


def check_device(device: str) -> str:
    """The device, checked against this machine: CUDA must be there and 'cuda:N' must name one of its GPUs."""
    kind, index = parse_device(device)
    if kind == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device={device!r} requested but torch.cuda.is_available() is False")
        count = torch.cuda.device_count()
        if index is not None and index >= count:
            raise ValueError(f"device={device!r}: this machine has {count} CUDA device(s) (cuda:0 ... cuda:{count - 1})")
    return str(device)


def _lightning_devices(device: str) -> tuple[str, int | list[int]]:
    kind, index = parse_device(device)
    return ("cpu", 1) if kind == "cpu" else ("gpu", [index if index is not None else torch.cuda.current_device()])


@contextmanager
def _torch_global_state(num_threads: int | None):
    """Lightning's deterministic=True and set_num_threads are process-wide; put them back afterwards.

    Inside, torch.utils.deterministic.fill_uninitialized_memory is off: with deterministic algorithms on,
    torch otherwise fills every torch.empty (each activation and gradient buffer) with NaN, a debugging
    aid against kernels that read memory they never wrote; no kernel used here does, the weights are the
    same bit for bit, and the fills cost ~6% of a CPU step (benchmarks/bench_train_step.py)."""
    threads = torch.get_num_threads()
    deterministic = torch.are_deterministic_algorithms_enabled()
    warn_only = torch.is_deterministic_algorithms_warn_only_enabled()
    cudnn_benchmark = torch.backends.cudnn.benchmark
    fill = torch.utils.deterministic.fill_uninitialized_memory
    if num_threads is not None:
        torch.set_num_threads(num_threads)
    torch.utils.deterministic.fill_uninitialized_memory = False
    try:
        yield
    finally:
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(deterministic, warn_only=warn_only)
        torch.backends.cudnn.benchmark = cudnn_benchmark
        torch.utils.deterministic.fill_uninitialized_memory = fill


@contextmanager
def _quiet_lightning():
    """Silence Lightning's banner lines and the 'few workers' hint (num_workers=0 is deliberate)."""
    names = ("lightning.pytorch.utilities.rank_zero", "lightning.pytorch.accelerators.cuda",
             "lightning.fabric.utilities.seed")
    loggers = [logging.getLogger(n) for n in names]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*does not have many workers.*")
            warnings.filterwarnings("ignore", message=".*The number of training batches.*")
            warnings.filterwarnings("ignore", message=".*isinstance.treespec, LeafSpec.*")  # Lightning vs torch 2.13
            yield
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)


def model_config_for(params: TrainParams, in_channels: int) -> dict:
    """The constructor config of the network `params` describe (the seed's FCN keeps its two keys)."""
    # options both networks take, absent when off (older configs hold)
    shared = {**({"point_features": True} if params.point_features else {}),
              **({"reason_classes": REASON_CLASSES} if params.reason_weight > 0 else {})}
    if params.arch == "pixel_mlp":
        config = {"arch": "pixel_mlp", "in_channels": in_channels, "hidden": params.pixel_hidden}
        if params.proposal_pixels:
            config["proposal_pixels"] = True
        return {**config, **shared}
    config = {"in_channels": in_channels, "width": float(params.width)}
    if params.pixel_path:
        config.update(context_channels=params.context_channels, pixel_path=True, pixel_hidden=params.pixel_hidden)
        if params.proposal_pixels:
            config["proposal_pixels"] = True
        if params.scan_channels:
            config.update(scan_channels=params.scan_channels, scan_spread=params.scan_spread)
        if params.crop_size:
            config["crop_size"] = params.crop_size
        if params.context_dropout:
            config["context_dropout"] = params.context_dropout
        if params.proposal_pixels and params.path_points:  # the path stage's points: 2 for each of its segments
            from components.learn.path_params import PathChannelParams

            config["path_points"] = PathChannelParams(points=True).n_points
    return {**config, **shared}


def train_fcn(x: np.ndarray, y: np.ndarray, mask: np.ndarray, params: TrainParams, log_dir: str | os.PathLike,
              val: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None, device: str = "cpu",
              keep_best: bool = False, best_metric: str = "val_loss",
              resume_dir: str | os.PathLike | None = None, patience: int | None = None,
              reasons: np.ndarray | None = None) -> TrainResult:
    """Train a fresh VGG16FCN on scenes x [N, 8, H, W] float32, y [N, H, W] uint8, mask [N, H, W] bool.

    Deterministic: the same inputs, params and device give bit-identical weights on CPU (weights drawn after
    torch.manual_seed(params.seed); epoch e's shuffle from a generator seeded with (params.seed, e)). Training
    curves go to <log_dir>/metrics.csv.

    resume_dir: after every epoch a Lightning checkpoint (weights, optimizer, loops, history) replaces
    <resume_dir>/last.ckpt atomically; a later call with the same inputs and params resumes from it and
    returns bit-identical weights to a run that was never stopped. Only our own work folder is read
    there (the file is a pickle, like every Lightning checkpoint): keep it out of shared places.

    val: scenes scored after every epoch (one forward pass each, no gradient: a small share of an epoch's
    time); their metrics are in `history` / `val_history`. keep_best (needs val): return the weights of
    the epoch with the best `best_metric` (one of BEST_METRICS; ties keep the earlier epoch) instead of
    the last epoch's, and say which in `best_epoch`. The best weights are a copy kept in memory, not a
    checkpoint file. patience (needs keep_best): stop after this many epochs in a row without a better
    `best_metric` (early stopping: the epochs after the best one only confirm it).

    reasons [N, H, W] uint8 (needed where params.reason_weight > 0, ignored otherwise): each training proposal
    pixel's label reason (0 reachable, 1 no IK, 2 gripper, 3 path; any value off the proposals), the target
    of the auxiliary reason head.
    """
    # Lightning (about 5 s to import) only here: evaluate and the predictor load weights and predict without it
    import lightning as L
    from lightning.pytorch.loggers import CSVLogger

    from components.learn.module import ReachabilityModule, SceneDataModule, check_scene_arrays

    if not isinstance(params, TrainParams):
        raise TypeError(f"params must be a TrainParams, got {type(params).__name__}")
    device = check_device(device)
    check_scene_arrays(x, y, mask, "train")
    if val is not None:
        check_scene_arrays(*val, name="val")  # its H, W may differ from the training set's: the net is an FCN
        if val[0].shape[1] != x.shape[1]:
            raise ValueError(f"val x has {val[0].shape[1]} channels, train x {x.shape[1]}: they must be encoded alike")
    if keep_best and val is None:
        raise ValueError("keep_best=True needs validation scenes (val=...) to choose the best epoch")
    if patience is not None and (not keep_best or isinstance(patience, bool) or int(patience) != patience
                                 or patience < 1):
        raise ValueError(f"patience must be an integer >= 1 and needs keep_best=True, got {patience!r}")
    if best_metric not in BEST_METRICS:
        raise ValueError(f"best_metric must be one of {BEST_METRICS}, got {best_metric!r}")
    if params.reason_weight > 0:
        if not isinstance(reasons, np.ndarray) or reasons.shape != y.shape or reasons.dtype != np.uint8:
            raise ValueError(f"train.reason_weight > 0 needs reasons, a uint8 array of shape {y.shape}, got "
                             f"{getattr(reasons, 'dtype', type(reasons).__name__)} {getattr(reasons, 'shape', '')}")
        largest = int(reasons[mask].max(initial=0))
        if largest >= REASON_CLASSES:
            raise ValueError(f"reasons at proposal pixels must be < {REASON_CLASSES}, got {largest}")
    else:
        reasons = None
    model_config = model_config_for(params, int(x.shape[1]))
    log_dir = os.fspath(log_dir)
    os.makedirs(log_dir, exist_ok=True)

    with _torch_global_state(params.num_threads), _quiet_lightning():
        torch.manual_seed(params.seed)  # fixes the weight initialisation
        module = ReachabilityModule(model_config, lr=params.lr, momentum=params.momentum,
                                    weight_decay=params.weight_decay, alpha=params.alpha, gamma=params.gamma,
                                    targeted=params.targeted, channels_last=parse_device(device)[0] == "cpu",
                                    **({"lr_schedule": params.lr_schedule, "max_epochs": params.max_epochs}
                                       if params.lr_schedule != "constant" else {}),
                                    **({"ema_decay": params.ema_decay} if params.ema_decay > 0 else {}),
                                    **({"reason_weight": params.reason_weight} if reasons is not None else {}))
        module.keep_best = best_metric if keep_best else None
        module.patience = patience
        data = SceneDataModule(x, y, mask, batch_size=params.batch_size, seed=params.seed, val=val, reasons=reasons)
        logger = CSVLogger(save_dir=log_dir, name="", version="")
        accelerator, devices = _lightning_devices(device)
        trainer = L.Trainer(accelerator=accelerator, devices=devices, max_epochs=params.max_epochs, deterministic=True,
                            precision="bf16-mixed" if params.precision == "bf16" else "32-true",
                            logger=logger, log_every_n_steps=1, enable_checkpointing=False,
                            enable_progress_bar=False, enable_model_summary=False, num_sanity_val_steps=0,
                            limit_val_batches=1.0 if val is not None else 0)
        start = time.perf_counter()
        resume_from = None
        if resume_dir is not None:
            module.resume_file = os.path.join(os.fspath(resume_dir), RESUME_FILE)
            resume_from = _usable_checkpoint(module.resume_file)
        trainer.fit(module, datamodule=data, ckpt_path=resume_from)
        seconds = time.perf_counter() - start
        logger.finalize("success")

    metrics_csv = os.path.join(logger.log_dir, "metrics.csv")
    if keep_best and module.best_state is not None:
        state = {k: v.numpy().copy() for k, v in module.best_state.items()}
    else:  # no epoch had a defined best_metric (e.g. val_safety with nothing predicted reachable): the last
        state = _state_dict_numpy(module.weights_model)
    return TrainResult(state_dict=state, model_config=model_config,
                       history=list(module.history), seconds=seconds, params=params.to_dict(),
                       metrics_csv=metrics_csv if os.path.exists(metrics_csv) else None,
                       best_epoch=module.best_epoch if keep_best else None,
                       best_metric=best_metric if keep_best else None)


RESUME_FILE = "last.ckpt"


def _usable_checkpoint(path: str) -> str | None:
    """`path` if it holds a checkpoint that loads, else None (a file cut off by a kill is removed)."""
    if not os.path.exists(path):
        return None
    try:
        torch.load(path, map_location="cpu", weights_only=False)  # our own file, written by save_checkpoint
    except Exception as err:
        log.warning(f"{path}: unreadable checkpoint ({type(err).__name__}: {err}); training from the start")
        os.remove(path)
        return None
    log.info(f"resuming training from {path}")
    return path


def _resolve_model(model_or_state, model_config: Mapping | None) -> nn.Module:
    if isinstance(model_or_state, nn.Module):
        return model_or_state
    if model_config is None:
        raise ValueError("model_config is required when passing weights rather than a model")
    if isinstance(model_or_state, (bytes, bytearray)):
        model_or_state = load_state_dict_bytes(bytes(model_or_state))
    if not isinstance(model_or_state, Mapping):
        raise TypeError(f"expected a VGG16FCN, a state dict or its bytes, got {type(model_or_state).__name__}")
    model = build_model(model_config)
    state = {k: torch.as_tensor(np.asarray(v)) if not isinstance(v, torch.Tensor) else v
             for k, v in model_or_state.items()}
    model.load_state_dict(state, strict=True)
    return model


def predict_proba(model_or_state, model_config: Mapping | None, x: np.ndarray, batch_size: int = 5,
                  device: str = "cpu") -> np.ndarray:
    """Reachability probability p [N, H, W] float32 for scenes x [N, 8, H, W], in eval mode without grad.

    model_or_state: a VGG16FCN (moved to `device`; its train/eval mode is restored afterwards), a state
    dict {name: array or tensor}, or the bytes of state_dict_to_bytes (these two need model_config).
    """
    device = check_device(device)
    x = np.asarray(x)
    if x.ndim != 4:
        raise ValueError(f"x must be [N, C, H, W], got shape {x.shape}")
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    model = _resolve_model(model_or_state, model_config)
    was_training = model.training
    model.to(device).eval()
    out = np.empty((x.shape[0], x.shape[2], x.shape[3]), dtype=np.float32)
    try:
        with torch.no_grad():
            for start in range(0, x.shape[0], batch_size):
                xb = torch.from_numpy(np.ascontiguousarray(x[start:start + batch_size], dtype=np.float32))
                logits = model(xb.to(device))  # [b, 1, H, W]
                out[start:start + xb.shape[0]] = torch.sigmoid(logits[:, 0]).cpu().numpy()
    finally:
        model.train(was_training)
    return out
