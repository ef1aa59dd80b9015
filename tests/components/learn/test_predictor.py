import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import torch

from components.learn.encode import encode_scene
from components.learn.fcn import VGG16FCN
from components.learn.predictor import Proposals, ReachabilityPredictor, load_depth, load_proposals
from components.learn.train import predict_proba, state_dict_to_bytes
from pipeline.engine.stage import StageOutput
from pipeline.engine.store import Store


@pytest.fixture(scope="module")
def artifact(tmp_path_factory):
    torch.manual_seed(0)
    model = VGG16FCN(in_channels=8, width=0.0625)
    store = Store(tmp_path_factory.mktemp("store"))
    store.prepare()
    blob = np.frombuffer(state_dict_to_bytes(model.state_dict()), dtype=np.uint8)
    path = store.write("train", "k", StageOutput({"checkpoint": blob}, {"model": model.config()}), {"stage": "train"})
    return path, model


def _scene(h=24, w=32, m=10, seed=0):
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.5, 1.5, (h, w)).astype(np.float32)
    pixels = rng.choice(h * w, m, replace=False)
    normal = rng.normal(size=(m, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    table = pd.DataFrame({"u": pixels % w, "v": pixels // w, "theta": rng.uniform(0, 3, m), "sigma": rng.uniform(-0.03, 0, m),
                          "nx": normal[:, 0], "ny": normal[:, 1], "nz": normal[:, 2]})
    return depth, table


def test_predict_matches_the_training_encoder(artifact):
    path, model = artifact
    depth, table = _scene()
    proposals = Proposals.from_table(table)
    p = ReachabilityPredictor.from_checkpoint(path).predict(depth, proposals)
    encoded = encode_scene(depth, proposals.uv, proposals.theta, proposals.sigma, proposals.normal, np.zeros(len(table), bool))
    full = predict_proba(model, None, encoded.x[None])[0]
    np.testing.assert_allclose(p, full[proposals.uv[:, 1], proposals.uv[:, 0]], atol=1e-6)
    assert p.shape == (len(table),) and ((0 <= p) & (p <= 1)).all()


def test_a_depth_blanked_baseline_gets_its_depth_channel_zeroed(artifact, tmp_path):
    """A train artifact with blank_depth (baseline=blind) predicts from zeroed depth, as evaluate scores it."""
    _, model = artifact
    store = Store(tmp_path / "store")
    store.prepare()
    blob = np.frombuffer(state_dict_to_bytes(model.state_dict()), dtype=np.uint8)
    path = store.write("train", "blind", StageOutput({"checkpoint": blob}, {"model": model.config(), "blank_depth": True}),
                       {"stage": "train"})
    depth, table = _scene()
    proposals = Proposals.from_table(table)
    predictor = ReachabilityPredictor.from_checkpoint(path)
    assert predictor.blank_depth
    p = predictor.predict(depth, proposals)
    # the depth does not matter to it, and the result is the model's on the zeroed image
    np.testing.assert_array_equal(p, predictor.predict(depth * 2.0, proposals))
    encoded = encode_scene(np.zeros_like(depth), proposals.uv, proposals.theta, proposals.sigma, proposals.normal,
                           np.zeros(len(table), bool))
    full = predict_proba(model, None, encoded.x[None])[0]
    np.testing.assert_allclose(p, full[proposals.uv[:, 1], proposals.uv[:, 0]], atol=1e-6)
    assert not np.allclose(p, ReachabilityPredictor.from_checkpoint(artifact[0]).predict(depth, proposals), atol=1e-6)


def test_bad_inputs_are_named(artifact, tmp_path):
    path, _ = artifact
    depth, table = _scene()
    predictor = ReachabilityPredictor.from_checkpoint(path)
    with pytest.raises(ValueError, match="missing column"):
        Proposals.from_table(table.drop(columns=["nz"]))
    nan = table.copy()
    nan.loc[3, "theta"] = np.nan
    with pytest.raises(ValueError, match="'theta' has NaN"):
        Proposals.from_table(nan)
    with pytest.raises(ValueError, match="2-D image"):
        predictor.predict(depth[None], Proposals.from_table(table))
    bad_depth = depth.copy()
    bad_depth[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        predictor.predict(bad_depth, Proposals.from_table(table))
    outside = table.copy()
    outside.loc[0, "u"] = 999
    with pytest.raises(ValueError):
        predictor.predict(depth, Proposals.from_table(outside))
    with pytest.raises(FileNotFoundError, match="not a train artifact"):
        ReachabilityPredictor.from_checkpoint(tmp_path)


def test_files_round_trip_png_millimetres_and_parquet(tmp_path):
    from PIL import Image

    depth, table = _scene()
    Image.fromarray((depth * 1000).astype(np.uint16)).save(tmp_path / "d.png")
    np.testing.assert_allclose(load_depth(tmp_path / "d.png"), depth, atol=1e-3)
    table.to_parquet(tmp_path / "p.parquet")
    assert len(load_proposals(tmp_path / "p.parquet")) == len(table)
    with pytest.raises(ValueError, match="unsupported extension"):
        load_depth(tmp_path / "p.parquet")


def test_cli_writes_p_and_rejects_bad_files(artifact, tmp_path):
    path, _ = artifact
    depth, table = _scene()
    np.save(tmp_path / "d.npy", depth)
    table.to_csv(tmp_path / "p.csv", index=False)
    ok = subprocess.run([sys.executable, "-m", "pipeline.predict", "--checkpoint", str(path), "--depth", str(tmp_path / "d.npy"),
                         "--proposals", str(tmp_path / "p.csv"), "--out", str(tmp_path / "out.csv"), "--threshold", "0.5"],
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert len(pd.read_csv(tmp_path / "out.csv")["p"]) == len(table)
    table.drop(columns=["u"]).to_csv(tmp_path / "bad.csv", index=False)
    bad = subprocess.run([sys.executable, "-m", "pipeline.predict", "--checkpoint", str(path), "--depth", str(tmp_path / "d.npy"),
                          "--proposals", str(tmp_path / "bad.csv"), "--threshold", "0.5"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "missing column(s) ['u']" in bad.stderr


def _predict_cli(path, tmp_path, *extra):
    depth, table = _scene()
    np.save(tmp_path / "d.npy", depth)
    table.to_csv(tmp_path / "p.csv", index=False)
    return subprocess.run([sys.executable, "-m", "pipeline.predict", "--checkpoint", str(path), "--depth",
                           str(tmp_path / "d.npy"), "--proposals", str(tmp_path / "p.csv"), "--out",
                           str(tmp_path / "out.csv"), *extra], capture_output=True, text=True, timeout=120)


def test_cli_uses_the_calibrated_threshold_of_the_models_evaluation(tmp_path_factory, tmp_path):
    torch.manual_seed(1)
    model = VGG16FCN(in_channels=8, width=0.0625)
    with torch.no_grad():  # an untrained FCN predicts about 0.5 everywhere: spread its outputs
        for weight in model.parameters():
            weight.normal_(0.0, 0.5)
    store = Store(tmp_path_factory.mktemp("calibrated"))
    store.prepare()
    blob = np.frombuffer(state_dict_to_bytes(model.state_dict()), dtype=np.uint8)
    path = store.write("train", "k", StageOutput({"checkpoint": blob}, {"model": model.config()}), {"stage": "train"})
    missing = _predict_cli(path, tmp_path)
    assert missing.returncode == 2 and "no evaluate artifact" in missing.stderr and "--threshold 0.5" in missing.stderr
    by_hand = _predict_cli(path, tmp_path, "--threshold", "0.5")
    assert by_hand.returncode == 0, by_hand.stderr
    p = pd.read_csv(tmp_path / "out.csv")["p"].to_numpy()
    threshold = float(np.median(p))  # a threshold that splits this scene's proposals
    store.write("evaluate", "e", StageOutput({}, {"metrics": {"calibrated": {"target_safety": 0.95,
                                                                               "threshold": threshold}}}),
                {"stage": "evaluate", "inputs": {"train": "k"}})
    store.write("evaluate", "other", StageOutput({}, {"metrics": {"calibrated": {"target_safety": 0.95,
                                                                                   "threshold": 0.01}}}),
                {"stage": "evaluate", "inputs": {"train": "another-model"}})
    ok = _predict_cli(path, tmp_path)
    assert ok.returncode == 0, ok.stderr
    out = pd.read_csv(tmp_path / "out.csv")
    assert (out["reachable"] == (out["p"] >= threshold)).all() and 0 < out["reachable"].sum() < len(out)
    assert f"p >= {threshold:.3f} (calibrated" in ok.stderr
    wrong = _predict_cli(path, tmp_path, "--evaluate", str(store.path("evaluate", "other")))
    assert wrong.returncode == 2 and "evaluated train artifact another-model, not k" in wrong.stderr
    assert _predict_cli(path, tmp_path, "--threshold", "1.5").returncode == 2


def test_a_model_with_ik_channels_reads_each_proposals_ik_solution(tmp_path):
    """A model trained with model.ik_channels (8 + J + 1 input channels) takes the proposals' IK solutions
    (columns q0..q{J-1}, ik_ok), encoded as the train and evaluate stages encode them, and names them when
    they are missing."""
    from components.learn.encode import ik_channels

    torch.manual_seed(0)
    model = VGG16FCN(in_channels=8 + 7 + 1, width=0.0625)
    store = Store(tmp_path / "store")
    store.prepare()
    blob = np.frombuffer(state_dict_to_bytes(model.state_dict()), dtype=np.uint8)
    path = store.write("train", "ik", StageOutput({"checkpoint": blob}, {"model": model.config()}), {"stage": "train"})
    depth, table = _scene()
    rng = np.random.default_rng(1)
    q = rng.uniform(-2, 2, (len(table), 7))
    ok = rng.random(len(table)) < 0.7
    with_ik = table.assign(**{f"q{j}": q[:, j] for j in range(7)}, ik_ok=ok)
    predictor = ReachabilityPredictor.from_checkpoint(path)
    proposals = Proposals.from_table(with_ik)
    p = predictor.predict(depth, proposals)
    encoded = encode_scene(depth, proposals.uv, proposals.theta, proposals.sigma, proposals.normal, np.zeros(len(table), bool))
    x = np.concatenate([encoded.x, ik_channels(depth.shape, proposals.uv, q, ok)])
    full = predict_proba(model, None, x[None])[0]
    np.testing.assert_allclose(p, full[proposals.uv[:, 1], proposals.uv[:, 0]], atol=1e-6)
    moved = with_ik.assign(q0=with_ik["q0"] + 0.5)
    assert not np.allclose(p, predictor.predict(depth, Proposals.from_table(moved)), atol=1e-6)
    with pytest.raises(ValueError, match="q0..q6"):
        predictor.predict(depth, Proposals.from_table(table))
    with pytest.raises(ValueError, match="without gaps and ik_ok"):
        Proposals.from_table(with_ik.drop(columns=["ik_ok"]))
    with pytest.raises(ValueError, match="without gaps"):
        Proposals.from_table(with_ik.drop(columns=["q3"]))


def test_grasp_poses_are_read_from_position_and_quaternion_columns():
    """x, y, z, qx, qy, qz, qw (scalar last) give each proposal's world_from_tcp; a partial or non-unit pose
    is named."""
    from scipy.spatial.transform import Rotation

    _, table = _scene()
    rng = np.random.default_rng(2)
    rotations = Rotation.random(len(table), random_state=3)
    position = rng.uniform(-1, 1, (len(table), 3))
    quat = rotations.as_quat()
    posed = table.assign(x=position[:, 0], y=position[:, 1], z=position[:, 2],
                         qx=quat[:, 0], qy=quat[:, 1], qz=quat[:, 2], qw=quat[:, 3])
    proposals = Proposals.from_table(posed)
    np.testing.assert_allclose(proposals.pose[:, :3, :3], rotations.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(proposals.pose[:, :3, 3], position)
    np.testing.assert_array_equal(proposals.pose[:, 3], np.tile([0, 0, 0, 1], (len(table), 1)))
    assert Proposals.from_table(table).pose is None
    with pytest.raises(ValueError, match=r"missing \['qw'\]"):
        Proposals.from_table(posed.drop(columns=["qw"]))
    with pytest.raises(ValueError, match="unit quaternion"):
        Proposals.from_table(posed.assign(qw=posed["qw"] * 2))
