"""Checks on the resolved config that must fail before any task runs, each naming its key and value."""
from __future__ import annotations

from pipeline.stage import select


class ConfigError(ValueError):
    pass


def _positive_int(config: dict, path: str, allow_zero: bool = False) -> None:
    value = select(config, path)
    ok = isinstance(value, int) and not isinstance(value, bool) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        need = "a non-negative integer" if allow_zero else "a positive integer"
        raise ConfigError(f"{path}={value!r}: must be {need}")


def validate_config(config: dict) -> None:
    for path in ("scene.n_objects", "scene.n_train", "scene.n_test", "camera.width", "camera.height",
                 "train.max_epochs", "train.batch_size"):
        _positive_int(config, path)
    proposals = select(config, "grasps.max_proposals")
    if proposals is not None:
        _positive_int(config, "grasps.max_proposals")
    device = select(config, "device")
    if device not in ("cpu", "cuda") and not str(device).startswith("cuda:"):
        raise ConfigError(f"device={device!r}: must be 'cpu' or 'cuda'")
    if str(device).startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise ConfigError(f"device={device!r}: no CUDA device is available here")
    if select(config, "model.width") <= 0:
        raise ConfigError(f"model.width={select(config, 'model.width')!r}: must be positive")
    step = select(config, "planner.max_joint_step")
    if not (isinstance(step, (int, float)) and step > 0):
        raise ConfigError(f"planner.max_joint_step={step!r}: must be a positive number of radians")
    for path in ("camera.fov_y_deg",):
        value = select(config, path)
        if not (isinstance(value, (int, float)) and 0 < value < 180):
            raise ConfigError(f"{path}={value!r}: must be in (0, 180) degrees")
