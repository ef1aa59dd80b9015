"""A context-free MLP on the proposal pixels of a finished run, outside the pipeline: how much of the
test accuracy the proposal's own 8 input values explain, and why the normalisation must see proposals.

    python benchmarks/context_free_mlp.py <run dir with manifest.json> [--epochs 20] [--lr 0.01]

Trains an MLP (BatchNorm on the 8 inputs, 3 x (Linear 64, ReLU, BatchNorm), Linear 1) with the
pipeline's loss and optimiser (sigmoid focal loss alpha 0.25, gamma 2; SGD momentum 0.9, weight decay
1e-4) on the training scenes' proposal pixels, batches of ~1000 proposals (5 scenes' worth), and prints
the test accuracy at p >= 0.5. The pipeline's `baseline=context_free` is the same model inside the
train stage (components/learn/fcn.py: PixelMLP with proposal_pixels)."""
from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
import zarr

from components.learn.focal import sigmoid_focal_loss


def proposal_rows(manifest: dict, role: str) -> tuple[torch.Tensor, torch.Tensor]:
    xs, ys = [], []
    for t in manifest["tasks"]:
        if t["stage"] == "encode" and t.get("role") == role:
            group = zarr.open_group(t["path"], mode="r")
            x, y, mask = (np.asarray(group[k][...]) for k in ("x", "y", "mask"))
            xs.append(x[:, mask].T)
            ys.append(y[mask])
    return torch.tensor(np.concatenate(xs)), torch.tensor(np.concatenate(ys)).float()


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dir")
    parser.add_argument("--epochs", type=int, default=20)
    parser.add_argument("--lr", type=float, default=0.01)
    parser.add_argument("--batch", type=int, default=1000)
    parser.add_argument("--hidden", type=int, default=64)
    args = parser.parse_args()
    torch.set_num_threads(1)
    manifest = json.load(open(f"{args.run_dir}/manifest.json"))
    x_train, y_train = proposal_rows(manifest, "train")
    x_test, y_test = proposal_rows(manifest, "test")
    torch.manual_seed(0)
    layers: list[torch.nn.Module] = [torch.nn.BatchNorm1d(x_train.shape[1])]
    c = x_train.shape[1]
    for _ in range(3):
        layers += [torch.nn.Linear(c, args.hidden), torch.nn.ReLU(), torch.nn.BatchNorm1d(args.hidden)]
        c = args.hidden
    net = torch.nn.Sequential(*layers, torch.nn.Linear(c, 1))
    optimiser = torch.optim.SGD(net.parameters(), lr=args.lr, momentum=0.9, weight_decay=1e-4)
    generator = torch.Generator().manual_seed(0)
    started = time.perf_counter()
    for _ in range(args.epochs):
        order = torch.randperm(len(x_train), generator=generator)
        for i in range(0, len(x_train), args.batch):
            rows = order[i:i + args.batch]
            loss = sigmoid_focal_loss(net(x_train[rows])[:, 0], y_train[rows], alpha=0.25, gamma=2.0)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
    net.eval()
    with torch.no_grad():
        p = torch.sigmoid(net(x_test)[:, 0])
    accuracy = float(((p >= 0.5).float() == y_test).float().mean())
    print(f"{len(x_train)} training / {len(x_test)} test proposals; {args.epochs} epochs, lr {args.lr}, batch "
          f"{args.batch}: test accuracy {100 * accuracy:.1f}% ({time.perf_counter() - started:.1f} s)")


if __name__ == "__main__":
    main()
