"""Changing only `noise=` on a finished run recomputes render and what follows it, nothing else."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from components.render.noise import apply_noise
from pipeline.engine.keys import derive_seed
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
    # the Kinect model on the image itself (the default runs it at the sensor's 640 px, 10x the smoke image)
    run_pipeline(base / "kinect_image", store, *SMALL, "noise=kinect", "noise.sensor_width_px=0")
    return {name: cc.load_manifest(base / name) for name in ("clean", "kinect", "dexnet", "kinect_image")}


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



def test_the_sensor_size_recomputes_render_and_downstream_only_and_reduces_to_the_image(runs):
    """noise.sensor_width_px: by default the Kinect model runs on the scene rendered at the sensor's 640 px and
    each image pixel takes its block's median; at 0 it runs on the image itself and the option is left out of
    the render's key and attrs (the keys of runs made before it). Labels stay cached; the clean image is
    the same."""
    sensor, image = _status(runs["kinect"]), _status(runs["kinect_image"])
    for where, (status, key) in image.items():
        if where[0] in DOWNSTREAM:
            assert status == "computed" and key != sensor[where][1], where
        else:
            assert status == "cached" and key == sensor[where][1], where
    at_sensor, at_image = cc.by_scene(runs["kinect"], "render"), cc.by_scene(runs["kinect_image"], "render")
    for where, render in at_sensor.items():
        assert render.attrs["noise"]["sensor_width_px"] == 640
        assert "sensor_width_px" not in at_image[where].attrs["noise"]
        assert "sensor_width_px" not in at_image[where].attrs["params"]["noise"]
        depth, clean = np.asarray(render["depth"][...]), np.asarray(render["depth_clean"][...])
        np.testing.assert_array_equal(clean, np.asarray(at_image[where]["depth_clean"][...]))
        assert depth.shape == clean.shape == (48, 64) and depth.dtype == np.float32
        assert (depth[clean == 0] == 0).all()  # no invented returns
        assert not np.array_equal(depth, np.asarray(at_image[where]["depth"][...]))
        # every return lies on the Kinect's banding ladder 351.30 m / k: a value the sensor gave, not a blend
        ladder = 351.30 / depth[depth > 0].astype(np.float64)
        np.testing.assert_allclose(ladder, np.round(ladder), atol=1e-3)
    # and the image-sized run is the model on the image itself, with the scene's own draws
    scene_keys = {(t["split"], t["scene"]): t["key"] for t in runs["kinect_image"]["tasks"] if t["stage"] == "scene"}
    for where, render in at_image.items():
        clean = np.asarray(render["depth_clean"][...])
        expected = apply_noise(clean, {"name": "kinect", "sensor_width_px": 0},
                               derive_seed("noise", scene_keys[where[0], where[1]]))
        np.testing.assert_array_equal(np.asarray(render["depth"][...]), expected)
