"""Lightning wrappers: the reachability training module and an in-memory scene data module."""
from __future__ import annotations

import copy
import logging
import math
import os
import time
import uuid

import lightning as L
import numpy as np
import torch
from torch import Tensor
from torch.utils.data import DataLoader, TensorDataset

from components.evaluate.metrics import ReachabilityMetrics
from components.learn.encode import N_CHANNELS
from components.learn.fcn import build_model
from components.learn.focal import sigmoid_focal_loss

log = logging.getLogger("components.learn.train")


def epoch_line(entry: dict, max_epochs: int | None) -> str:
    """One log line per training epoch: train loss, and the validation scenes' loss and accuracy."""
    of = f"/{max_epochs}" if max_epochs else ""
    parts = [f"train epoch {entry['epoch'] + 1}{of}: loss {entry['train_loss']:.5f}"]
    if "val_loss" in entry:
        accuracy = entry.get("val_accuracy")
        parts.append(f"val loss {entry['val_loss']:.5f}, val accuracy "
                     f"{'n/a' if accuracy is None else f'{accuracy:.3f}'} (n {entry.get('val_n_proposals')})")
    return ", ".join(parts)


def check_scene_arrays(x: np.ndarray, y: np.ndarray, mask: np.ndarray, name: str = "train") -> None:
    """Shapes and dtypes of a stack of encoded scenes: x [N, C, H, W] float32 (the encoding's 8 channels, then
    any extra input channels, e.g. model.ik_channels'), y [N, H, W] uint8, mask bool."""
    if not isinstance(x, np.ndarray) or x.ndim != 4 or x.shape[1] < N_CHANNELS:
        raise ValueError(f"{name} x must be a numpy array [N, C >= {N_CHANNELS}, H, W], got "
                         f"{getattr(x, 'shape', type(x))}")
    n, _, h, w = x.shape
    if n == 0:
        raise ValueError(f"{name} set is empty")
    if x.dtype != np.float32:
        raise ValueError(f"{name} x must be float32, got {x.dtype}")
    if not isinstance(y, np.ndarray) or y.shape != (n, h, w) or y.dtype != np.uint8:
        raise ValueError(f"{name} y must be a uint8 array of shape {(n, h, w)}, got "
                         f"{getattr(y, 'dtype', type(y))} {getattr(y, 'shape', '')}")
    if not isinstance(mask, np.ndarray) or mask.shape != (n, h, w) or mask.dtype != np.bool_:
        raise ValueError(f"{name} mask must be a bool array of shape {(n, h, w)}, got "
                         f"{getattr(mask, 'dtype', type(mask))} {getattr(mask, 'shape', '')}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} x contains NaN or inf")


def _tensor(a: np.ndarray) -> Tensor:
    """Share memory with the numpy array where torch allows it (writable, contiguous); copy otherwise."""
    a = np.ascontiguousarray(a)
    return torch.from_numpy(a) if a.flags.writeable else torch.from_numpy(a.copy())


class EpochShuffle(torch.utils.data.Sampler):
    """Epoch e visits the scenes in a permutation drawn from a generator seeded with (seed, e): the order
    differs between epochs, yet is a pure function of (seed, e), so a fit resumed from a checkpoint after
    epoch e sees the same orders as one run straight through. Lightning calls set_epoch before each epoch."""

    def __init__(self, n: int, seed: int):
        self.n, self.seed, self.epoch = int(n), int(seed), 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __iter__(self):
        seed = int(np.random.SeedSequence([self.seed, self.epoch]).generate_state(1, dtype=np.uint64)[0] >> 1)
        return iter(torch.randperm(self.n, generator=torch.Generator().manual_seed(seed)).tolist())

    def __len__(self) -> int:
        return self.n


class SceneDataModule(L.LightningDataModule):
    """In-memory scenes; the training set is reshuffled every epoch by a generator seeded with `seed`."""

    def __init__(self, x: np.ndarray, y: np.ndarray, mask: np.ndarray, batch_size: int, seed: int,
                 val: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None, reasons: np.ndarray | None = None):
        """reasons [N, H, W] uint8: the label reasons, a fourth tensor of every training batch (train_fcn checks it)."""
        super().__init__()
        check_scene_arrays(x, y, mask, "train")
        if val is not None:
            check_scene_arrays(*val, name="val")
        self.batch_size = int(batch_size)
        self.seed = int(seed)
        extra = () if reasons is None else (_tensor(reasons),)
        self.train_set = TensorDataset(_tensor(x), _tensor(y), _tensor(mask), *extra)
        self.val_set = None if val is None else TensorDataset(*(_tensor(a) for a in val))

    def train_dataloader(self) -> DataLoader:
        # Workers = 0 keeps the data in-process; the order is EpochShuffle's (resumable).
        return DataLoader(self.train_set, batch_size=self.batch_size, sampler=EpochShuffle(len(self.train_set), self.seed),
                          num_workers=0)

    def val_dataloader(self) -> DataLoader | list:
        if self.val_set is None:
            return []
        return DataLoader(self.val_set, batch_size=self.batch_size, shuffle=False, num_workers=0)


class ReachabilityModule(L.LightningModule):
    """VGG16FCN trained with sigmoid focal loss and SGD with momentum.

    targeted=True: the loss averages over proposal pixels only (the method); False: over every pixel
    (the ablation, in which non-proposal pixels count as "unreachable"). Validation always scores the
    thresholded prediction on proposal pixels. `history` collects one dict per training epoch.
    """

    def __init__(self, model_config: dict, lr: float, momentum: float, weight_decay: float, alpha: float,
                 gamma: float, targeted: bool, channels_last: bool = False, lr_schedule: str = "constant",
                 max_epochs: int = 1, ema_decay: float = 0.0, reason_weight: float = 0.0):
        super().__init__()
        self.save_hyperparameters()  # written to the CSV logger's hparams.yaml
        self.model = build_model(model_config)
        # channels_last (NHWC) lets oneDNN run the convolutions and BatchNorms without reordering the
        # tensors around each one: ~15% off a CPU step. Same weights at init; the layout changes only
        # the order of float sums, so a run is as deterministic as before (bit-identical when repeated).
        self.memory_format = torch.channels_last if channels_last else torch.contiguous_format
        self.model.to(memory_format=self.memory_format)
        # ema_decay > 0: a moving average of the weights, a submodule (so it travels in the resume checkpoint)
        # that no optimizer sees; validation scores it and train_fcn returns it
        self.ema_model = None
        if ema_decay > 0:
            self.ema_model = copy.deepcopy(self.model).requires_grad_(False)
            self.register_buffer("ema_updates", torch.zeros((), dtype=torch.long))
        self.history: list[dict] = []
        self._train_loss_sum = 0.0
        self._train_scenes = 0
        self._val_loss_sum = 0.0
        self._val_scenes = 0
        self._val_counts = torch.zeros(4, dtype=torch.long)  # tp, fp, tn, fn
        self._pending_val: dict = {}
        # keep_best: the history key ("val_loss", "val_accuracy", ...) whose best epoch's weights are kept
        # in best_state (a copy, on CPU): the lowest for a loss, the highest otherwise; NaN never wins.
        self.keep_best: str | None = None
        self.resume_file: str | None = None  # set by train_fcn(resume_dir=...): a checkpoint after every epoch
        self.best_epoch: int | None = None
        self.best_state: dict[str, Tensor] | None = None
        self.patience: int | None = None  # with keep_best: stop after this many epochs without a better one

    def forward(self, x: Tensor) -> Tensor:
        return self.model(x)  # [B, 1, H, W] logits

    @property
    def weights_model(self):
        """The network whose weights are scored on validation and returned: the moving average if on."""
        return self.model if self.ema_model is None else self.ema_model

    def on_train_batch_end(self, outputs, batch, batch_idx: int) -> None:
        if self.ema_model is None:
            return
        # the warm-up term keeps the first steps' (random) weights from dominating short runs
        t = int(self.ema_updates)
        decay = min(float(self.hparams.ema_decay), (1 + t) / (10 + t))
        with torch.no_grad():
            current = self.model.state_dict()
            for name, average in self.ema_model.state_dict().items():
                if average.is_floating_point():
                    average.lerp_(current[name], 1.0 - decay)
                else:  # BatchNorm's step counters
                    average.copy_(current[name])
        self.ema_updates += 1

    def _loss(self, logits: Tensor, y: Tensor, mask: Tensor) -> Tensor:
        hp = self.hparams
        return sigmoid_focal_loss(logits, y.to(logits.dtype), alpha=hp.alpha, gamma=hp.gamma,
                                  mask=mask if hp.targeted else None)

    def training_step(self, batch, batch_idx: int) -> Tensor:
        x, y, mask = batch[:3]  # [B, 8, H, W] float32, [B, H, W] uint8, [B, H, W] bool (+ reasons [B, H, W] uint8)
        x = x.contiguous(memory_format=self.memory_format)
        reason_weight = float(self.hparams.get("reason_weight", 0.0))
        if reason_weight > 0:
            logits, reason_logits, proposals = self.model(x, with_reasons=True)
        else:
            logits, reason_logits = self.model(x), None
        # .float(): under bf16 autocast the loss is still taken in fp32 (a no-op at 32-bit precision)
        logits = logits[:, 0].float()  # [B, H, W]
        loss = self._loss(logits, y, mask)
        if reason_logits is not None:  # the proposals in the model's mask order, as its reason logits
            reason_loss = torch.nn.functional.cross_entropy(reason_logits.float(), batch[3][proposals].long())
            self.log("train_reason_loss", reason_loss, on_step=True, on_epoch=True, batch_size=x.shape[0])
            loss = loss + reason_weight * reason_loss
        n = x.shape[0]
        self.log("train_loss", loss, on_step=True, on_epoch=True, batch_size=n)
        self._train_loss_sum += float(loss.detach()) * n
        self._train_scenes += n
        return loss

    def validation_step(self, batch, batch_idx: int) -> None:
        x, y, mask = batch
        logits = self.weights_model(x.contiguous(memory_format=self.memory_format))[:, 0].float()  # [B, H, W]
        loss = self._loss(logits, y, mask)
        n = x.shape[0]
        self.log("val_loss", loss, on_step=False, on_epoch=True, batch_size=n)
        self._val_loss_sum += float(loss) * n
        self._val_scenes += n
        predicted = logits[mask] >= 0.0  # sigmoid(logit) >= 0.5
        actual = y[mask].bool()
        counts = torch.stack([(predicted & actual).sum(), (predicted & ~actual).sum(),
                              (~predicted & ~actual).sum(), (~predicted & actual).sum()])
        self._val_counts += counts.cpu()

    def on_validation_epoch_end(self) -> None:
        if self._val_scenes == 0:
            return
        metrics = ReachabilityMetrics.from_counts(*self._val_counts.tolist())
        for key in ("accuracy", "safety", "recall"):
            value = getattr(metrics, key)
            if not math.isnan(value):
                self.log(f"val_{key}", value)
        self._pending_val = {"val_loss": self._val_loss_sum / self._val_scenes,
                             **{f"val_{k}": v for k, v in metrics.to_dict().items()}}
        self._val_loss_sum, self._val_scenes = 0.0, 0
        self._val_counts.zero_()

    def on_train_epoch_start(self) -> None:
        self._epoch_started = time.perf_counter()
        if self.hparams.get("lr_schedule", "constant") != "constant":
            self._epoch_lr = float(self.trainer.optimizers[0].param_groups[0]["lr"])

    def on_train_epoch_end(self) -> None:
        # Validation (when present) has already run for this epoch, so its results are in _pending_val.
        entry = {"epoch": int(self.current_epoch),
                 "train_loss": self._train_loss_sum / max(self._train_scenes, 1)}
        entry.update(self._pending_val)
        if getattr(self, "_epoch_lr", None) is not None:
            entry["lr"] = self._epoch_lr  # the rate this epoch trained at (the schedule steps before this hook)
        self.history.append(entry)
        seconds = time.perf_counter() - getattr(self, "_epoch_started", time.perf_counter())
        log.info(epoch_line(entry, self.trainer.max_epochs if self._trainer is not None else None) + f" ({seconds:.1f} s)")
        self._train_loss_sum, self._train_scenes, self._pending_val = 0.0, 0, {}
        if self.keep_best is not None and self._improves(entry.get(self.keep_best)):
            self.best_epoch = entry["epoch"]
            self.best_state = {k: v.detach().to("cpu", copy=True)
                               for k, v in self.weights_model.state_dict().items()}
        if self.patience is not None and self.best_epoch is not None and \
                entry["epoch"] - self.best_epoch >= self.patience:
            self.trainer.should_stop = True
            log.info(f"early stop: no better {self.keep_best} in the {self.patience} epochs after epoch "
                     f"{self.best_epoch + 1}")
        if self.resume_file is not None:  # write elsewhere, then rename: a kill never leaves half a file
            # A name of this process's own, and the folder made again: two runs training the same key on one
            # store share the folder, and the first to finish removes it (the last checkpoint wins; either
            # resumes from it).
            os.makedirs(os.path.dirname(self.resume_file) or ".", exist_ok=True)
            tmp = f"{self.resume_file}.{os.getpid()}-{uuid.uuid4().hex}.tmp"
            self.trainer.save_checkpoint(tmp)
            os.replace(tmp, self.resume_file)

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        # the global generators too: a model that draws in training (model.context_dropout) goes on with the
        # draws a run never stopped would have made (the default model draws nothing after its initialisation)
        checkpoint["reachfcn"] = {"history": self.history, "best_epoch": self.best_epoch,
                                  "best_state": self.best_state, "rng_cpu": torch.get_rng_state(),
                                  **({"rng_cuda": torch.cuda.get_rng_state_all()} if torch.cuda.is_initialized()
                                     else {})}

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        state = checkpoint.get("reachfcn") or {}
        self.history = list(state.get("history", []))
        self.best_epoch = state.get("best_epoch")
        self.best_state = state.get("best_state")
        if state.get("rng_cpu") is not None:
            torch.set_rng_state(state["rng_cpu"])
        if state.get("rng_cuda") is not None and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(state["rng_cuda"])

    def _improves(self, value) -> bool:
        if value is None or math.isnan(value):
            return False
        if self.best_epoch is None:
            return True
        best = next(h[self.keep_best] for h in self.history if h["epoch"] == self.best_epoch)
        return value < best if self.keep_best.endswith("loss") else value > best

    def configure_optimizers(self):
        hp = self.hparams
        optimizer = torch.optim.SGD(self.model.parameters(), lr=hp.lr, momentum=hp.momentum,
                                    weight_decay=hp.weight_decay)
        if hp.get("lr_schedule", "constant") == "constant":
            return optimizer
        # cosine, stepped once per epoch (its state travels in the resume checkpoint)
        schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=max(int(hp.max_epochs), 1))
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": schedule, "interval": "epoch"}}
