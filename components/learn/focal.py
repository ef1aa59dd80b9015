"""Sigmoid focal loss (Lin et al. 2017, "Focal Loss for Dense Object Detection").

The per-element formula is the one torchvision.ops.sigmoid_focal_loss uses (torchvision itself is not
importable in this environment, so it is reimplemented here):
    p = sigmoid(x);  ce = BCE-with-logits(x, t);  p_t = p t + (1 - p)(1 - t)
    loss = ce (1 - p_t)^gamma;  if alpha >= 0: loss *= alpha t + (1 - alpha)(1 - t)
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor


def sigmoid_focal_loss_elementwise(logits: Tensor, targets: Tensor, alpha: float = 0.25,
                                   gamma: float = 2.0) -> Tensor:
    """Unreduced focal loss, same shape as logits; targets in [0, 1]."""
    targets = targets.to(logits.dtype)
    p = torch.sigmoid(logits)
    ce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")  # numerically stable log-sigmoid
    p_t = p * targets + (1 - p) * (1 - targets)
    loss = ce * (1 - p_t) ** gamma
    if alpha >= 0:
        loss = loss * (alpha * targets + (1 - alpha) * (1 - targets))
    return loss


def sigmoid_focal_loss(logits: Tensor, targets: Tensor, alpha: float = 0.25, gamma: float = 2.0,
                       mask: Tensor | None = None) -> Tensor:
    """Scalar focal loss: mean over mask-True elements ("targeted": proposal pixels only), else over all.

    logits, targets and mask must have the same shape (e.g. [B, H, W]). With a mask that selects nothing the
    result is 0 and still part of the graph (gradients are zeros), not NaN, so an empty batch is harmless.
    """
    if targets.shape != logits.shape:
        raise ValueError(f"targets shape {tuple(targets.shape)} != logits shape {tuple(logits.shape)}")
    loss = sigmoid_focal_loss_elementwise(logits, targets, alpha=alpha, gamma=gamma)
    if mask is None:
        return loss.mean()
    if mask.shape != logits.shape:
        raise ValueError(f"mask shape {tuple(mask.shape)} != logits shape {tuple(logits.shape)}")
    mask = mask.to(torch.bool)
    n_selected = mask.sum()
    # where() rather than indexing keeps the op shape-static and sends exactly zero gradient off the mask.
    total = torch.where(mask, loss, torch.zeros_like(loss)).sum()
    return total / n_selected.clamp(min=1).to(loss.dtype)
