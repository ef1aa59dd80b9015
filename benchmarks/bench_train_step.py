"""Where a training step's time goes: the bare torch step against the Lightning path train_fcn runs.

    python benchmarks/bench_train_step.py [--width 160 --height 120 --model-width 0.25 --batch 5]
        [--steps 12] [--threads 2] [--variants bare,bare_det,...] [--json out.json]

Random encoded scenes (x [N, 8, H, W] float32, y, mask with ~5% proposal pixels); the step is the one
train_fcn takes: VGG16FCN forward, targeted sigmoid focal loss, backward, SGD with momentum. Variants
(per-step seconds are the median over --steps steps after 2 warm-up steps, the best of --rounds
interleaved rounds; `cpu_s` is the process's CPU time per step, steadier than wall time on a shared
machine at 1 thread; `faults` is the minor page
faults per step, a sign of the allocator handing memory back to the kernel and faulting it in again):

- bare           plain loop, deterministic algorithms off
- bare_det       the same with torch.use_deterministic_algorithms(True) (what Trainer(deterministic=True) sets)
- bare_cl        bare, model and input in channels_last memory layout
- bare_cl_bf16   bare_cl under torch.autocast(cpu, bfloat16): convolutions in bf16 (AMX on CPUs that have it)
- bare_1thread   bare with 1 torch thread (against --threads)
- bare_compile   bare with torch.compile(model) (its compile time is reported apart)
- lightning_old  the Trainer exactly as train_fcn configured it before this benchmark
                 (deterministic=True, log_every_n_steps=1, the DataLoader of SceneDataModule)
- lightning_nolog lightning_old with log_every_n_steps=50
- lightning_nodet lightning_old with deterministic=False
- train_fcn      train_fcn itself (as the train stage calls it), timed by the same per-batch callback
- default_model  the default model's step (conf/model/fcn_pixel.yaml: the pixel path and head over proposal
                 pixels, --in-channels input channels, 28 for the IK and path channels with the clearance,
                 ~1.1% proposal pixels as in tabletop_mugs), deterministic, no fill, channels_last, as
                 ReachabilityModule runs it; --model-width 0.25 and 0.125 compare the widths (session 20)
- train_fcn_val  train_fcn with as many validation scenes as training scenes and keep_best=True: its
                 fit_s_per_step against train_fcn's is what validating every epoch costs
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

ALL = ("bare", "bare_det", "bare_det_nofill", "bare_det_nofill_cl", "bare_cl", "bare_cl_bf16", "bare_1thread", "lightning_old",
       "lightning_nolog", "lightning_nodet", "train_fcn", "train_fcn_val", "default_model", "bare_compile")


def scenes(n: int, h: int, w: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 8, h, w)).astype(np.float32)
    mask = rng.random((n, h, w)) < 0.05
    y = (rng.random((n, h, w)) < 0.4).astype(np.uint8) * mask
    return x, y.astype(np.uint8), mask


def faults() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def bare(x, y, mask, args, deterministic=False, channels_last=False, threads=None, compile_=False,
         fill: bool = True, bf16: bool = False) -> dict:
    from components.learn.fcn import VGG16FCN
    from components.learn.focal import sigmoid_focal_loss

    threads_before = torch.get_num_threads()
    det_before = torch.are_deterministic_algorithms_enabled()
    fill_before = torch.utils.deterministic.fill_uninitialized_memory
    torch.set_num_threads(threads or args.threads)
    torch.use_deterministic_algorithms(deterministic)
    torch.utils.deterministic.fill_uninitialized_memory = fill
    try:
        torch.manual_seed(0)
        model = VGG16FCN(8, args.model_width)
        if channels_last:
            model = model.to(memory_format=torch.channels_last)
        optimizer = torch.optim.SGD(model.parameters(), lr=0.01, momentum=0.9, weight_decay=1e-4)
        net = torch.compile(model) if compile_ else model
        xt, yt, mt = torch.from_numpy(x), torch.from_numpy(y), torch.from_numpy(mask)
        b = args.batch
        n_batches = len(x) // b
        times, cpus, flts, compile_s = [], [], [], None
        for step in range(args.steps + 2):
            i = step % n_batches
            xb, yb, mb = xt[i * b:(i + 1) * b], yt[i * b:(i + 1) * b], mt[i * b:(i + 1) * b]
            f0, c0, t0 = faults(), time.process_time(), time.perf_counter()
            if channels_last:
                xb = xb.contiguous(memory_format=torch.channels_last)
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):  # AMX / AVX512-BF16 where the CPU has it
                logits = net(xb)[:, 0]
            logits = logits.float()
            loss = sigmoid_focal_loss(logits, yb.to(logits.dtype), 0.25, 2.0, mask=mb)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            float(loss.detach())
            spent = time.perf_counter() - t0
            if step == 0 and compile_:
                compile_s = spent
            if step >= 2:
                times.append(spent)
                cpus.append(time.process_time() - c0)
                flts.append(faults() - f0)
        out = {"step_s": statistics.median(times), "cpu_s": statistics.median(cpus), "faults": statistics.median(flts)}
        if compile_s is not None:
            out["first_step_s"] = compile_s
        return out
    finally:
        torch.set_num_threads(threads_before)
        torch.use_deterministic_algorithms(det_before)
        torch.utils.deterministic.fill_uninitialized_memory = fill_before


def default_model_step(args) -> dict:
    """The default model's training step (see the module docstring), timed like `bare`: the network that
    conf/model/fcn_pixel.yaml describes (at --model-width), in ReachabilityModule with its own loss, under
    train_fcn's torch global state (threads, no fill, restored afterwards) with deterministic algorithms on."""
    import yaml

    from components.learn.module import ReachabilityModule
    from components.learn.params import TrainParams
    from components.learn.train import _torch_global_state, model_config_for
    from pipeline.stages import MODEL_ARCHITECTURE_KEYS

    rng = np.random.default_rng(0)
    n, c = 4 * args.batch, args.in_channels
    x = rng.normal(size=(n, c, args.height, args.width)).astype(np.float32)
    mask = rng.random((n, args.height, args.width)) < args.proposal_share
    # theta: >= 0 on the proposals, the encoder's sentinel -1 off them (proposal_pixels reads theta >= 0)
    x[:, 3] = np.where(mask, np.abs(x[:, 3]), -1.0)
    y = ((rng.random(mask.shape) < 0.4) & mask).astype(np.uint8)
    model = yaml.safe_load((ROOT / "conf" / "model" / "fcn_pixel.yaml").read_text())
    params = TrainParams.from_dict({"width": args.model_width, **{k: model[k] for k in MODEL_ARCHITECTURE_KEYS if k in model}})
    with _torch_global_state(args.threads):
        torch.use_deterministic_algorithms(True)  # as Trainer(deterministic=True); restored on leaving
        torch.manual_seed(0)
        module = ReachabilityModule(model_config_for(params, c), lr=0.01, momentum=0.9, weight_decay=1e-4,
                                    alpha=0.25, gamma=2.0, targeted=True, channels_last=True)
        optimizer = module.configure_optimizers()
        xt, yt, mt = torch.from_numpy(x), torch.from_numpy(y), torch.from_numpy(mask)
        b, times, cpus, flts = args.batch, [], [], []
        for step in range(args.steps + 2):
            batch = slice((step % (n // b)) * b, (step % (n // b) + 1) * b)
            f0, c0, t0 = faults(), time.process_time(), time.perf_counter()
            logits = module.model(xt[batch].contiguous(memory_format=torch.channels_last))[:, 0]
            loss = module._loss(logits, yt[batch], mt[batch])
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            float(loss.detach())
            if step >= 2:
                times.append(time.perf_counter() - t0)
                cpus.append(time.process_time() - c0)
                flts.append(faults() - f0)
    return {"step_s": statistics.median(times), "cpu_s": statistics.median(cpus), "faults": statistics.median(flts)}


def _timer():
    """A Lightning callback timing every training batch: batch_start -> batch_end covers the step itself
    (forward, loss, backward, optimizer, logging hooks), not the batch fetch before it."""
    import lightning as L

    class Timer(L.Callback):
        def __init__(self):
            self.times, self.cpus, self.flts = [], [], []

        def on_train_batch_start(self, trainer, module, batch, batch_idx):
            self.t0, self.c0, self.f0 = time.perf_counter(), time.process_time(), faults()

        def on_train_batch_end(self, trainer, module, outputs, batch, batch_idx):
            self.times.append(time.perf_counter() - self.t0)
            self.cpus.append(time.process_time() - self.c0)
            self.flts.append(faults() - self.f0)

    return Timer()


def lightning(x, y, mask, args, **trainer_overrides) -> dict:
    """The Trainer as train_fcn built it before this benchmark (its arguments copied here, so the baseline
    stays measurable after train_fcn changes), with a callback timing every training batch."""
    import lightning as L
    from lightning.pytorch.loggers import CSVLogger

    from components.learn.module import ReachabilityModule, SceneDataModule
    from components.learn.train import _quiet_lightning

    timer = _timer()
    n_batches = len(x) // args.batch
    epochs = -(-(args.steps + 2) // n_batches)
    threads, fill = torch.get_num_threads(), torch.utils.deterministic.fill_uninitialized_memory
    torch.set_num_threads(args.threads)
    torch.utils.deterministic.fill_uninitialized_memory = True  # torch's default, as before
    with tempfile.TemporaryDirectory() as log_dir, _quiet_lightning():
        torch.manual_seed(0)
        module = ReachabilityModule({"in_channels": 8, "width": args.model_width}, lr=0.01, momentum=0.9,
                                    weight_decay=1e-4, alpha=0.25, gamma=2.0, targeted=True)
        data = SceneDataModule(x, y, mask, batch_size=args.batch, seed=0)
        kwargs = dict(accelerator="cpu", devices=1, max_epochs=epochs, deterministic=True,
                      logger=CSVLogger(save_dir=log_dir, name="", version=""), log_every_n_steps=1,
                      enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
                      num_sanity_val_steps=0, limit_val_batches=0, callbacks=[timer])
        kwargs.update(trainer_overrides)
        L.Trainer(**kwargs).fit(module, datamodule=data)
    torch.set_num_threads(threads)
    torch.utils.deterministic.fill_uninitialized_memory = fill
    torch.use_deterministic_algorithms(False)
    return {"step_s": statistics.median(timer.times[2:]), "cpu_s": statistics.median(timer.cpus[2:]),
            "faults": statistics.median(timer.flts[2:])}


def via_train_fcn(x, y, mask, args, val=None) -> dict:
    """train_fcn itself, with the same per-batch timer as `lightning` slipped into its Trainer; with val,
    `fit_s_per_step` (the fit's wall time over its steps) carries the per-epoch validation too."""
    import lightning as L

    from components.learn.train import TrainParams, train_fcn

    timer = _timer()
    real = L.Trainer

    def trainer(*a, **kw):
        return real(*a, **{**kw, "callbacks": [*(kw.get("callbacks") or []), timer]})

    n_batches = len(x) // args.batch
    params = TrainParams(width=args.model_width, max_epochs=-(-(args.steps + 2) // n_batches), batch_size=args.batch,
                         seed=0, num_threads=args.threads, weight_decay=1e-4)
    L.Trainer = trainer
    try:
        with tempfile.TemporaryDirectory() as log_dir:
            result = train_fcn(x, y, mask, params, log_dir, val=val, keep_best=val is not None)
    finally:
        L.Trainer = real
    return {"step_s": statistics.median(timer.times[2:]), "cpu_s": statistics.median(timer.cpus[2:]),
            "faults": statistics.median(timer.flts[2:]), "fit_s_per_step": result.seconds / len(timer.times)}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--width", type=int, default=160)
    parser.add_argument("--height", type=int, default=120)
    parser.add_argument("--model-width", type=float, default=0.25)
    parser.add_argument("--batch", type=int, default=5)
    parser.add_argument("--steps", type=int, default=12)
    from pipeline.engine.task import usable_cores

    parser.add_argument("--threads", type=int, default=usable_cores())  # the cores this process may use
    parser.add_argument("--variants", default=",".join(v for v in ALL if v != "bare_compile"))
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--in-channels", type=int, default=28)  # default_model only
    parser.add_argument("--proposal-share", type=float, default=0.011)  # default_model only
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    x, y, mask = scenes(4 * args.batch, args.height, args.width)
    runners = {
        "bare": lambda: bare(x, y, mask, args),
        "bare_det": lambda: bare(x, y, mask, args, deterministic=True),
        "bare_det_nofill": lambda: bare(x, y, mask, args, deterministic=True, fill=False),
        "bare_det_nofill_cl": lambda: bare(x, y, mask, args, deterministic=True, fill=False, channels_last=True),
        "bare_cl": lambda: bare(x, y, mask, args, channels_last=True),
        "bare_cl_bf16": lambda: bare(x, y, mask, args, channels_last=True, bf16=True),
        "bare_1thread": lambda: bare(x, y, mask, args, threads=1),
        "bare_compile": lambda: bare(x, y, mask, args, compile_=True),
        "lightning_old": lambda: lightning(x, y, mask, args),
        "lightning_nolog": lambda: lightning(x, y, mask, args, log_every_n_steps=50),
        "lightning_nodet": lambda: lightning(x, y, mask, args, deterministic=False),
        "train_fcn": lambda: via_train_fcn(x, y, mask, args),
        "train_fcn_val": lambda: via_train_fcn(x, y, mask, args, val=scenes(len(x), args.height, args.width, 1)),
        "default_model": lambda: default_model_step(args),
    }
    print(f"{args.width}x{args.height}, model width {args.model_width}, batch {args.batch}, {args.threads} "
          f"thread(s), torch {torch.__version__}, load {os.getloadavg()[0]:.2f}", flush=True)
    results = {}
    # Rounds interleave the variants, and each keeps its best round: on a shared machine other jobs slow
    # some rounds down, never speed one up.
    for round_ in range(args.rounds):
        for name in args.variants.split(","):
            got = runners[name]()
            if name not in results or got["step_s"] < results[name]["step_s"]:
                results[name] = got
            extra = "".join(f", {k} {v:.3f}" for k, v in got.items() if k not in ("step_s", "faults"))
            print(f"[{round_}] {name:<16} {got['step_s'] * 1e3:7.1f} ms/step  {got['faults']:8.0f} "
                  f"faults/step{extra}", flush=True)
    print("best of rounds:")
    for name, got in results.items():
        print(f"{name:<16} {got['step_s'] * 1e3:7.1f} ms/step  (CPU {got['cpu_s'] * 1e3:7.1f} ms/step)", flush=True)
    if args.json:
        args.json.write_text(json.dumps({"machine": platform.machine(), "cpus": os.cpu_count(),
                                         "args": {k: str(v) for k, v in vars(args).items()},
                                         "results": results}, indent=1))


if __name__ == "__main__":
    main()
