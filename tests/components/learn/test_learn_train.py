import csv
import math
import json

import numpy as np
import pytest
import torch

from components.learn.encode import encode_scene
from components.learn.fcn import VGG16FCN
from components.learn.train import (TrainParams, TrainResult, build_model, load_state_dict_bytes, predict_proba,
                                    state_dict_to_bytes, train_fcn)

H, W = 24, 32
N_PROPOSALS = 60


def make_scenes(n: int, seed: int):
    """Learnable toy problem: a tilted-plane depth image, proposal reachable iff its depth < 1 m."""
    rng = np.random.default_rng(seed)
    uu, vv = np.meshgrid((np.arange(W) + 0.5) / W, (np.arange(H) + 0.5) / H)
    xs, ys, masks = [], [], []
    for _ in range(n):
        tilt = rng.uniform(-0.5, 0.5, 2)
        depth = (1.0 + tilt[0] * (uu - 0.5) + tilt[1] * (vv - 0.5)).astype(np.float32)
        flat = rng.choice(H * W, N_PROPOSALS, replace=False)
        uv = np.stack([flat % W, flat // W], axis=1).astype(np.int32)
        normal = rng.normal(size=(N_PROPOSALS, 3))
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        reachable = depth[uv[:, 1], uv[:, 0]] < 1.0
        e = encode_scene(depth, uv, rng.uniform(-np.pi, np.pi, N_PROPOSALS).astype(np.float32),
                         rng.uniform(0.0, 0.1, N_PROPOSALS).astype(np.float32), normal.astype(np.float32), reachable)
        xs.append(e.x), ys.append(e.y), masks.append(e.mask)
    return np.stack(xs), np.stack(ys), np.stack(masks)


@pytest.fixture(scope="module")
def scenes():
    return make_scenes(10, seed=0)


@pytest.fixture(scope="module")
def val_scenes():
    return make_scenes(3, seed=1)


def small_params(**overrides) -> TrainParams:
    base = dict(width=0.125, max_epochs=2, batch_size=5, seed=3, num_threads=1)
    base.update(overrides)
    return TrainParams(**base)


@pytest.fixture(scope="module")
def short_run(scenes, val_scenes, tmp_path_factory):
    return train_fcn(*scenes, small_params(), tmp_path_factory.mktemp("short"), val=val_scenes)


def test_loss_decreases_on_learnable_problem(scenes, tmp_path):
    result = train_fcn(*scenes, small_params(max_epochs=20), tmp_path)
    losses = [h["train_loss"] for h in result.history]
    assert len(losses) == 20 and all(np.isfinite(losses))
    assert np.mean(losses[-3:]) < 0.6 * losses[0], losses


def test_result_contents_and_training_curves(short_run, val_scenes):
    r = short_run
    assert isinstance(r, TrainResult) and r.seconds > 0
    assert r.model_config == {"in_channels": 8, "width": 0.125}
    assert r.params == small_params().to_dict()
    assert all(isinstance(v, np.ndarray) for v in r.state_dict.values())
    assert set(r.state_dict) == set(VGG16FCN(width=0.125).state_dict())
    assert [h["epoch"] for h in r.history] == [0, 1]
    for h in r.history:
        assert {"train_loss", "val_loss", "val_accuracy", "val_safety", "val_tp", "val_n_proposals"} <= set(h)
        assert h["val_n_proposals"] == int(val_scenes[2].sum())
    json.dumps(r.history, allow_nan=False)
    with open(r.metrics_csv) as f:
        rows = list(csv.DictReader(f))
    epoch_losses = [float(row["train_loss_epoch"]) for row in rows if row.get("train_loss_epoch")]
    assert len(epoch_losses) == 2
    assert len([row for row in rows if row.get("train_loss_step")]) == 4  # 10 scenes / batch 5 x 2 epochs
    assert len([row for row in rows if row.get("val_loss")]) == 2


def test_same_seed_gives_identical_weights(scenes, short_run, val_scenes, tmp_path):
    again = train_fcn(*scenes, small_params(), tmp_path / "again", val=val_scenes)
    assert state_dict_to_bytes(again.state_dict) == state_dict_to_bytes(short_run.state_dict)
    assert again.history == short_run.history
    other_seed = train_fcn(*scenes, small_params(seed=4), tmp_path / "other")
    assert any(not np.array_equal(other_seed.state_dict[k], short_run.state_dict[k]) for k in short_run.state_dict)


def test_targeted_ablation_trains_on_all_pixels(scenes, short_run, tmp_path):
    untargeted = train_fcn(*scenes, small_params(targeted=False), tmp_path)
    assert untargeted.history[0]["train_loss"] != short_run.history[0]["train_loss"]
    assert np.isfinite(untargeted.history[-1]["train_loss"])


def test_weights_round_trip_through_bytes(short_run, val_scenes):
    blob = state_dict_to_bytes(short_run.state_dict)
    loaded = load_state_dict_bytes(blob)
    assert loaded.keys() == short_run.state_dict.keys()
    for k, v in short_run.state_dict.items():
        assert loaded[k].dtype == v.dtype and np.array_equal(loaded[k], v)

    x = val_scenes[0]
    p_from_state = predict_proba(short_run.state_dict, short_run.model_config, x)
    p_from_bytes = predict_proba(blob, short_run.model_config, x, batch_size=2)
    model = build_model(short_run.model_config)
    model.load_state_dict({k: torch.from_numpy(v) for k, v in loaded.items()})
    model.train()
    p_from_model = predict_proba(model, None, x, batch_size=1)
    assert model.training  # predict_proba restores the mode it found
    assert p_from_state.shape == (3, H, W) and p_from_state.dtype == np.float32
    assert np.all((p_from_state >= 0) & (p_from_state <= 1))
    np.testing.assert_allclose(p_from_bytes, p_from_state, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(p_from_model, p_from_state, rtol=1e-5, atol=1e-6)


def test_bytes_refuse_pickled_objects():
    import io
    buffer = io.BytesIO()
    torch.save({"w": torch.zeros(2), "evil": object()}, buffer)
    with pytest.raises(Exception):
        load_state_dict_bytes(buffer.getvalue())


def test_global_torch_state_is_restored(short_run, scenes, tmp_path):
    threads = torch.get_num_threads()
    train_fcn(*scenes, small_params(max_epochs=1), tmp_path)
    assert torch.get_num_threads() == threads
    assert not torch.are_deterministic_algorithms_enabled()


def test_train_params_from_dict():
    p = TrainParams.from_dict({"width": 1, "max_epochs": 3.0, "lr": "0.5", "targeted": False, "num_threads": None})
    assert p == TrainParams(width=1.0, max_epochs=3, lr=0.5, targeted=False)
    assert isinstance(p.width, float) and isinstance(p.max_epochs, int)
    assert TrainParams.from_dict(p.to_dict()) == p
    with pytest.raises(ValueError, match="'learning_rate'"):
        TrainParams.from_dict({"learning_rate": 0.1})
    with pytest.raises(ValueError, match="max_epochs must be an integer"):
        TrainParams.from_dict({"max_epochs": 2.5})
    with pytest.raises(ValueError, match="loss.targeted must be true or false"):
        TrainParams.from_dict({"targeted": "yes"})
    with pytest.raises(ValueError, match="batch_size"):
        TrainParams(batch_size=0)
    defaults = TrainParams()
    assert (defaults.width, defaults.batch_size, defaults.lr, defaults.momentum, defaults.alpha, defaults.gamma,
            defaults.targeted) == (1.0, 5, 0.01, 0.9, 0.25, 2.0, True)


def test_bad_training_inputs_raise(scenes, tmp_path):
    x, y, mask = scenes
    with pytest.raises(ValueError, match="y must be a uint8"):
        train_fcn(x, y.astype(np.int64), mask, small_params(), tmp_path)
    with pytest.raises(ValueError, match="x must be a numpy array"):
        train_fcn(x[:, :7], y, mask, small_params(), tmp_path)
    with pytest.raises(ValueError, match="val mask"):
        train_fcn(x, y, mask, small_params(), tmp_path, val=(x, y, mask.astype(np.uint8)))
    with pytest.raises(ValueError, match="device"):
        train_fcn(x, y, mask, small_params(), tmp_path, device="tpu")
    with pytest.raises(ValueError, match="unknown model_config"):
        build_model({"in_channels": 8, "depth": 3})


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_training_is_deterministic_and_matches_prediction(scenes, val_scenes, tmp_path):
    # Exercises torch.use_deterministic_algorithms(True) on CUDA: every op in the net must have a
    # deterministic CUDA backward (hence transposed-conv upsampling and concatenation edge padding).
    a = train_fcn(*scenes, small_params(), tmp_path / "a", val=val_scenes, device="cuda")
    b = train_fcn(*scenes, small_params(), tmp_path / "b", val=val_scenes, device="cuda")
    assert state_dict_to_bytes(a.state_dict) == state_dict_to_bytes(b.state_dict)
    p_gpu = predict_proba(a.state_dict, a.model_config, val_scenes[0], device="cuda")
    p_cpu = predict_proba(a.state_dict, a.model_config, val_scenes[0], device="cpu")
    np.testing.assert_allclose(p_gpu, p_cpu, rtol=1e-3, atol=1e-4)


def test_keep_best_returns_the_best_epochs_weights(scenes, val_scenes, tmp_path):
    """The best epoch by val_loss, and its weights bit for bit: a run stopped after that epoch has them
    (the shuffles of the first epochs do not depend on max_epochs, and validation draws no randomness)."""
    result = train_fcn(*scenes, small_params(max_epochs=4), tmp_path / "best", val=val_scenes, keep_best=True)
    losses = [h["val_loss"] for h in result.val_history]
    assert len(losses) == 4 and [h["epoch"] for h in result.val_history] == [0, 1, 2, 3]
    assert {"val_accuracy", "val_safety", "val_recall", "val_n_proposals"} <= set(result.val_history[0])
    assert result.best_metric == "val_loss" and result.best_epoch == int(np.argmin(losses))
    stopped = train_fcn(*scenes, small_params(max_epochs=result.best_epoch + 1), tmp_path / "stopped", val=val_scenes)
    assert set(stopped.state_dict) == set(result.state_dict)
    for name, value in stopped.state_dict.items():
        np.testing.assert_array_equal(result.state_dict[name], value, err_msg=name)
    last = train_fcn(*scenes, small_params(max_epochs=4), tmp_path / "last", val=val_scenes)
    assert last.best_epoch is None and last.history == result.history
    if result.best_epoch != 3:  # the last epoch's weights differ from the best's
        assert any(not np.array_equal(last.state_dict[k], result.state_dict[k]) for k in last.state_dict)


def test_patience_stops_after_the_epochs_that_bring_nothing_better(scenes, val_scenes, tmp_path):
    """Early stopping follows the full run's history: it stops `patience` epochs after the best epoch seen so
    far, with that epoch's weights, and the epochs it ran are the full run's (same seeds, same batches)."""
    full = train_fcn(*scenes, small_params(max_epochs=5), tmp_path / "full", val=val_scenes, keep_best=True,
                     best_metric="val_accuracy")
    scores = [h["val_accuracy"] for h in full.val_history]
    best, stop = 0, len(scores)  # replay the rule on the full history: ties keep the earlier epoch
    for epoch, score in enumerate(scores):
        if score > scores[best]:
            best = epoch
        if epoch - best >= 1:
            stop = epoch + 1
            break
    early = train_fcn(*scenes, small_params(max_epochs=5), tmp_path / "early", val=val_scenes, keep_best=True,
                      best_metric="val_accuracy", patience=1)
    assert len(early.history) == stop and early.history == full.history[:stop]
    assert early.best_epoch == best
    if stop == len(scores):  # nothing to stop early: the same run
        assert early.best_epoch == full.best_epoch
    with pytest.raises(ValueError, match="patience must be an integer >= 1 and needs keep_best"):
        train_fcn(*scenes, small_params(max_epochs=1), tmp_path / "bad", val=val_scenes, patience=2)


def test_keep_best_needs_val_and_a_known_metric(scenes, tmp_path):
    with pytest.raises(ValueError, match="keep_best=True needs validation scenes"):
        train_fcn(*scenes, small_params(max_epochs=1), tmp_path, keep_best=True)
    with pytest.raises(ValueError, match="best_metric must be one of"):
        train_fcn(*scenes, small_params(max_epochs=1), tmp_path, val=scenes, keep_best=True, best_metric="loss")
    assert train_fcn(*scenes, small_params(max_epochs=1), tmp_path / "noval").val_history == []


def test_devices_parse_and_name_the_bad_one():
    from components.learn.train import check_device, parse_device

    assert parse_device("cpu") == ("cpu", None)
    assert parse_device("cuda") == ("cuda", None)
    assert parse_device("cuda:3") == ("cuda", 3)
    for bad in ("tpu", "cuda:", "cuda:x", "cuda:-1", "gpu:0"):
        with pytest.raises(ValueError, match=f"got {bad!r}"):
            parse_device(bad)
    assert check_device("cpu") == "cpu"
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="cuda:1"):
            check_device("cuda:1")
    else:
        with pytest.raises(ValueError, match="CUDA device"):
            check_device(f"cuda:{torch.cuda.device_count()}")


def test_a_resumed_fit_gives_the_weights_of_one_never_stopped(scenes, val_scenes, tmp_path):
    straight = train_fcn(*scenes, small_params(max_epochs=3), tmp_path / "straight", val=val_scenes)
    resume = tmp_path / "resume"
    resume.mkdir()
    # a run stopped after its second epoch leaves its checkpoint; the next run with the same inputs goes on
    train_fcn(*scenes, small_params(max_epochs=2), tmp_path / "stopped", val=val_scenes, resume_dir=resume)
    assert (resume / "last.ckpt").is_file() and not list(resume.glob("*.tmp"))
    resumed = train_fcn(*scenes, small_params(max_epochs=3), tmp_path / "resumed", val=val_scenes, resume_dir=resume)
    assert state_dict_to_bytes(resumed.state_dict) == state_dict_to_bytes(straight.state_dict)
    assert resumed.history == straight.history and [h["epoch"] for h in resumed.history] == [0, 1, 2]
    # a checkpoint cut off by a kill is dropped: training starts over, to the same weights
    (resume / "last.ckpt").write_bytes(b"PK\x03\x04 cut off")
    again = train_fcn(*scenes, small_params(max_epochs=3), tmp_path / "again", val=val_scenes, resume_dir=resume)
    assert state_dict_to_bytes(again.state_dict) == state_dict_to_bytes(straight.state_dict)


def test_a_resumed_fit_with_context_dropout_gives_the_weights_of_one_never_stopped(scenes, val_scenes, tmp_path):
    # the dropout draws from the global generator in every step: the checkpoint carries its state
    params = dict(arch="vgg16_fcn", pixel_path=True, proposal_pixels=True, context_channels=4, context_dropout=0.5)
    straight = train_fcn(*scenes, small_params(max_epochs=3, **params), tmp_path / "straight", val=val_scenes)
    resume = tmp_path / "resume"
    resume.mkdir()
    train_fcn(*scenes, small_params(max_epochs=2, **params), tmp_path / "stopped", val=val_scenes, resume_dir=resume)
    resumed = train_fcn(*scenes, small_params(max_epochs=3, **params), tmp_path / "resumed", val=val_scenes,
                        resume_dir=resume)
    assert state_dict_to_bytes(resumed.state_dict) == state_dict_to_bytes(straight.state_dict)
    plain = train_fcn(*scenes, small_params(max_epochs=3, **{**params, "context_dropout": 0.0}), tmp_path / "plain",
                      val=val_scenes)
    assert state_dict_to_bytes(plain.state_dict) != state_dict_to_bytes(straight.state_dict)  # the option acts


def test_epoch_orders_differ_and_depend_on_seed_and_epoch_only():
    from components.learn.module import EpochShuffle

    a, b = EpochShuffle(20, seed=3), EpochShuffle(20, seed=3)
    orders = []
    for epoch in range(3):
        a.set_epoch(epoch)
        orders.append(list(a))
    assert len({tuple(o) for o in orders}) == 3 and all(sorted(o) == list(range(20)) for o in orders)
    b.set_epoch(2)
    assert list(b) == orders[2]
    c = EpochShuffle(20, seed=4)
    c.set_epoch(2)
    assert list(c) != orders[2]


def test_lightning_sets_the_epoch_of_the_shuffle(scenes, tmp_path, monkeypatch):
    from components.learn import module

    seen = []
    real = module.EpochShuffle.set_epoch
    monkeypatch.setattr(module.EpochShuffle, "set_epoch", lambda self, e: seen.append(e) or real(self, e))
    train_fcn(*scenes, small_params(max_epochs=3), tmp_path)
    assert sorted(set(seen)) == [0, 1, 2]


def test_bf16_precision_trains_deterministically_close_to_fp32(scenes, val_scenes, tmp_path):
    """train.precision=bf16: the pixel-path network under bfloat16 autocast (the proposal scatter included),
    the same bytes twice, and a loss near the fp32 run's (same seed, same batches)."""
    pixel = dict(arch="vgg16_fcn", pixel_path=True, context_channels=4, pixel_hidden=16, proposal_pixels=True)
    a = train_fcn(*scenes, small_params(max_epochs=1, precision="bf16", **pixel), tmp_path / "a", val=val_scenes)
    b = train_fcn(*scenes, small_params(max_epochs=1, precision="bf16", **pixel), tmp_path / "b", val=val_scenes)
    fp32 = train_fcn(*scenes, small_params(max_epochs=1, **pixel), tmp_path / "c", val=val_scenes)
    assert state_dict_to_bytes(a.state_dict) == state_dict_to_bytes(b.state_dict)
    assert a.history[0]["train_loss"] == pytest.approx(fp32.history[0]["train_loss"], rel=0.05)
    assert all(v.dtype == np.float32 for v in a.state_dict.values() if v.dtype.kind == "f")  # weights stay fp32
    with pytest.raises(ValueError, match="train.precision must be one of 32, bf16"):
        TrainParams.from_dict({"precision": "fp16"})
    assert TrainParams.from_dict({"precision": 32}).precision == "32"  # the command line's int


def test_cosine_schedule_anneals_per_epoch_and_the_default_stays_constant(scenes, tmp_path):
    constant = train_fcn(*scenes, small_params(max_epochs=4), tmp_path / "constant")
    cosine = train_fcn(*scenes, small_params(max_epochs=4, lr_schedule="cosine"), tmp_path / "cosine")
    expected = [0.01 * (1 + math.cos(math.pi * e / 4)) / 2 for e in range(4)]
    assert [h["lr"] for h in cosine.history] == pytest.approx(expected, rel=1e-9)
    assert all("lr" not in h for h in constant.history)  # the default's history (and artifact) unchanged
    # epoch 0 trains at the same rate, so from the same seed it is the same epoch; later epochs are not
    assert cosine.history[0]["train_loss"] == constant.history[0]["train_loss"]
    assert cosine.history[-1]["train_loss"] != constant.history[-1]["train_loss"]
    with pytest.raises(ValueError, match="train.lr_schedule must be one of constant, cosine, got 'step'"):
        TrainParams.from_dict({"lr_schedule": "step"})


def test_weight_average_follows_its_formula_and_leaves_the_optimisation_alone(scenes, tmp_path):
    five = tuple(a[:5] for a in scenes)  # one step per epoch at batch 5
    w1 = train_fcn(*five, small_params(max_epochs=1), tmp_path / "w1")
    w2 = train_fcn(*five, small_params(max_epochs=2), tmp_path / "w2")
    ema = train_fcn(*five, small_params(max_epochs=2, ema_decay=0.99), tmp_path / "ema")
    torch.manual_seed(small_params().seed)  # the initial weights, drawn as train_fcn draws them
    init = {k: v.numpy() for k, v in build_model(w2.model_config).state_dict().items()}
    # decay min(0.99, (1 + t) / (10 + t)): 0.1 after the first step, 2/11 after the second
    for name, average in ema.state_dict.items():
        if average.dtype.kind == "f":
            expected = 2 / 11 * (0.1 * init[name] + 0.9 * w1.state_dict[name]) + 9 / 11 * w2.state_dict[name]
            np.testing.assert_allclose(average, expected, rtol=1e-5, atol=1e-6, err_msg=name)
        else:
            assert np.array_equal(average, w2.state_dict[name]), name
    assert [h["train_loss"] for h in ema.history] == [h["train_loss"] for h in w2.history]
    # the average is not the last step's weights
    assert not all(np.allclose(v, w2.state_dict[k]) for k, v in ema.state_dict.items() if v.dtype.kind == "f")
    with pytest.raises(ValueError, match=r"train.ema_decay must be in \[0, 1\) \(0 = off\), got 1.0"):
        TrainParams.from_dict({"ema_decay": 1.0})


def test_a_resumed_fit_with_a_weight_average_gives_the_weights_of_one_never_stopped(scenes, val_scenes, tmp_path):
    params = lambda n: small_params(max_epochs=n, ema_decay=0.9)  # noqa: E731
    straight = train_fcn(*scenes, params(3), tmp_path / "straight", val=val_scenes)
    resume = tmp_path / "resume"
    resume.mkdir()
    train_fcn(*scenes, params(2), tmp_path / "stopped", val=val_scenes, resume_dir=resume)
    resumed = train_fcn(*scenes, params(3), tmp_path / "resumed", val=val_scenes, resume_dir=resume)
    assert state_dict_to_bytes(resumed.state_dict) == state_dict_to_bytes(straight.state_dict)
    assert resumed.history == straight.history


def _reasons_of(y: np.ndarray, mask: np.ndarray, seed: int = 0) -> np.ndarray:
    """Toy reasons: 0 where reachable, 1-3 at random where not (off the proposals: 0)."""
    rng = np.random.default_rng(seed)
    reasons = np.where(y == 1, 0, rng.integers(1, 4, size=y.shape)).astype(np.uint8)
    return np.where(mask, reasons, 0).astype(np.uint8)


@pytest.mark.parametrize("arch", ["vgg16_fcn", "pixel_mlp"])
def test_the_reason_head_trains_beside_the_reachability_head_from_the_same_initial_weights(scenes, tmp_path, arch):
    x, y, mask = scenes
    common = dict(arch=arch, pixel_path=arch == "vgg16_fcn", proposal_pixels=True,
                  context_channels=4 if arch == "vgg16_fcn" else 1, max_epochs=1)
    with_reasons = train_fcn(x, y, mask, small_params(reason_weight=0.5, **common), tmp_path / "r",
                             reasons=_reasons_of(y, mask))
    assert with_reasons.model_config["reason_classes"] == 4
    reason_keys = [k for k in with_reasons.state_dict if k.startswith(("reason_head.", "reason_out."))]
    assert reason_keys
    # the other weights are drawn as without the head: a paired comparison (same start, same batches)
    torch.manual_seed(3)
    plain_model = build_model({k: v for k, v in with_reasons.model_config.items() if k != "reason_classes"})
    torch.manual_seed(3)
    reason_model = build_model(with_reasons.model_config)
    plain_state, reason_state = plain_model.state_dict(), reason_model.state_dict()
    assert set(reason_state) - set(plain_state) == set(reason_keys)
    for k, v in plain_state.items():
        assert torch.equal(v, reason_state[k]), k
    # the loss reached the shared layers: the trained weights differ from a run without it
    plain = train_fcn(x, y, mask, small_params(**common), tmp_path / "p")
    assert any(not np.array_equal(v, with_reasons.state_dict[k]) for k, v in plain.state_dict.items())
    # prediction reads the reachability head alone
    p = predict_proba(with_reasons.state_dict, with_reasons.model_config, x[:2])
    assert p.shape == (2, H, W) and np.all((p >= 0) & (p <= 1))


def test_the_reason_loss_needs_reasons_and_proposal_pixels(scenes, tmp_path):
    x, y, mask = scenes
    params = small_params(reason_weight=0.5, arch="pixel_mlp", proposal_pixels=True, max_epochs=1)
    with pytest.raises(ValueError, match="needs reasons, a uint8 array"):
        train_fcn(x, y, mask, params, tmp_path)
    bad = _reasons_of(y, mask)
    bad[mask] = 7
    with pytest.raises(ValueError, match="must be < 4, got 7"):
        train_fcn(x, y, mask, params, tmp_path, reasons=bad)
    with pytest.raises(ValueError, match="train.reason_weight > 0 needs model.proposal_pixels=true"):
        small_params(reason_weight=0.5)
    with pytest.raises(ValueError, match="train.reason_weight must be >= 0"):
        small_params(reason_weight=-1.0, proposal_pixels=True, pixel_path=True)
    with pytest.raises(ValueError, match="with_reasons=True needs a model built with reason_classes"):
        build_model({"arch": "pixel_mlp", "in_channels": 8, "proposal_pixels": True})(torch.zeros(1, 8, 4, 4),
                                                                                       with_reasons=True)
