"""Changing only `noise=` on a finished run recomputes render and what follows it, nothing else."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from tests import contract_checks as cc
from tests.conftest import CONF
from tests.test_smoke_dag import run_pipeline

SMALL = ("scene.n_train=3", "scene.n_test=2")
DOWNSTREAM = {"render", "encode", "path", "train", "evaluate"}  # path: the default model's path channels


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("noise")
    store = base / "store"
    run_pipeline(base / "clean", store, *SMALL)
    run_pipeline(base / "kinect", store, *SMALL, "noise=kinect")
    run_pipeline(base / "dexnet", store, *SMALL, "noise=dexnet")
    return {name: cc.load_manifest(base / name) for name in ("clean", "kinect", "dexnet")}


def _status(manifest: dict) -> dict:
    return {(t["stage"], t["split"], t["scene"]): (t["status"], t["key"]) for t in manifest["tasks"]}


@pytest.mark.parametrize("name", ["kinect", "dexnet"])
def test_only_render_and_downstream_recompute(runs, name):
    clean, noisy = _status(runs["clean"]), _status(runs[name])
    assert clean.keys() == noisy.keys()
    for where, (status, key) in noisy.items():
        stage = where[0]
        if stage in DOWNSTREAM:
            assert status == "computed", where
            assert key != clean[where][1], where
        else:
            assert status == "cached", where
            assert key == clean[where][1], where
    assert runs[name]["metrics"] is not None


@pytest.mark.parametrize("name", ["kinect", "dexnet"])
def test_noisy_render_records_its_model_and_changes_depth_only(runs, name):
    clean_renders = cc.by_scene(runs["clean"], "render")
    renders, encodes = cc.by_scene(runs[name], "render"), cc.by_scene(runs[name], "encode")
    clean_encodes = cc.by_scene(runs["clean"], "encode")
    expected = yaml.safe_load((CONF / "noise" / f"{name}.yaml").read_text())
    expected.pop("defaults", None)  # the option's schema (pipeline/schema.py), not a noise setting
    for where, render in renders.items():
        assert render.attrs["noise"] == expected
        assert render.attrs["params"]["noise"] == expected
        depth, clean = np.asarray(render["depth"][...]), np.asarray(render["depth_clean"][...])
        np.testing.assert_array_equal(clean, np.asarray(clean_renders[where]["depth"][...]))
        assert depth.dtype == np.float32 and depth.shape == clean.shape
        assert not np.array_equal(depth, clean)
        assert (depth[clean == 0] == 0).all()
        x, x_clean = np.asarray(encodes[where]["x"][...]), np.asarray(clean_encodes[where]["x"][...])
        np.testing.assert_array_equal(x[0], depth)  # the encoding reads the noisy depth ...
        np.testing.assert_array_equal(x[1:], x_clean[1:])  # ... and nothing else changes
        for array in ("y", "mask"):
            np.testing.assert_array_equal(encodes[where][array][...], clean_encodes[where][array][...])


def test_clean_render_has_null_noise(runs):
    for render in cc.by_scene(runs["clean"], "render").values():
        assert render.attrs["noise"] is None
        assert "depth_clean" not in render
