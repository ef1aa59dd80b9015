"""`python -m pipeline.viz` on smoke runs: the seed's figures exist, have the expected sizes, are not blank,
and Fig 3's label colours count the labels."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from tests import contract_checks as cc
from tests.conftest import CONF, ROOT
from tests.test_smoke_dag import run_pipeline

LABEL_RGB = {"no_proposal": (68, 1, 84), "unreachable": (49, 104, 142), "reachable": (253, 231, 37)}


def run_viz(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipeline.viz", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


@pytest.fixture(scope="module")
def tabletop(tmp_path_factory):
    base = tmp_path_factory.mktemp("viz")
    run_pipeline(base / "run", base / "store", "scene.n_train=3", "scene.n_test=2")
    proc = run_viz(base / "run")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return base / "run", cc.load_manifest(base / "run"), proc.stdout


def _image(path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB"))


def _robot_figure_size(camera: dict, n_panels: int) -> tuple[int, int]:
    sensor_scale = max(1, 480 // camera["height"])
    widths = 640 * (n_panels - 1) + camera["width"] * sensor_scale
    return 2 * 10 + widths + 10 * (n_panels - 1), 40 + max(480, camera["height"] * sensor_scale) + 10


def _check_robot_figure(path, camera: dict):
    image = _image(path)
    assert (image.shape[1], image.shape[0]) == _robot_figure_size(camera, 3)
    assert image.reshape(-1, 3).std(0).min() > 10  # not blank
    # each panel holds a picture: many colours, not a flat fill
    for x0 in (10, 10 + 640 + 10, 10 + 2 * (640 + 10)):
        panel = image[40:520, x0:x0 + 640]
        assert panel.var() > 100 and len(np.unique(panel.reshape(-1, 3), axis=0)) > 50


def test_writes_fig2_and_fig3_into_the_run_dir_and_skips_fig6_without_a_box(tabletop):
    run_dir, manifest, stdout = tabletop
    assert (run_dir / "fig2_robot_grasp.png").is_file() and (run_dir / "fig3_depth_labels.png").is_file()
    assert not (run_dir / "fig6_box_scene.png").exists()
    assert "fig6: skipped" in stdout


def test_fig2_shows_the_robot_scene(tabletop):
    run_dir, manifest, _ = tabletop
    camera = next(iter(cc.by_scene(manifest, "scene").values())).attrs["camera"]
    _check_robot_figure(run_dir / "fig2_robot_grasp.png", camera)


def test_fig3_label_colours_count_the_labels(tabletop):
    run_dir, manifest, _ = tabletop
    image = _image(run_dir / "fig3_depth_labels.png")
    camera = next(iter(cc.by_scene(manifest, "scene").values())).attrs["camera"]
    w, h = camera["width"], camera["height"]
    scale = int(np.ceil(320 / w))
    assert (image.shape[1], image.shape[0]) == (20 + 2 * w * scale + 90 + 20, 40 + h * scale + 50)
    assert image.var() > 0
    counts = {k: int((image == rgb).all(-1).sum()) for k, rgb in LABEL_RGB.items()}
    assert all(c % (scale * scale) == 0 for c in counts.values())
    counts = {k: c // (scale * scale) for k, c in counts.items()}
    # Fig 3 shows the Fig 2 scene (the first scene with a reachable grasp): find which one's labels these are.
    matches = []
    for encode in cc.by_scene(manifest, "encode").values():
        y, mask = np.asarray(encode["y"][...]), np.asarray(encode["mask"][...]).astype(bool)
        expected = {"reachable": int((mask & (y == 1)).sum()), "unreachable": int((mask & (y == 0)).sum()),
                    "no_proposal": int((~mask).sum())}
        matches.append(expected == counts)
    assert any(matches)
    assert counts["reachable"] > 0 and counts["unreachable"] > 0
    # the depth panel is a picture too
    depth_panel = image[40:40 + h * scale, 20:20 + w * scale]
    assert depth_panel.var() > 0


def test_out_option_and_bad_run_dir(tabletop, tmp_path):
    run_dir, _, _ = tabletop
    proc = run_viz(run_dir, "--out", tmp_path / "figs")
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == ["fig2_robot_grasp.png", "fig3_depth_labels.png"]
    proc = run_viz(tmp_path / "nowhere")
    assert proc.returncode == 2 and "manifest.json" in proc.stderr


def test_robot_is_rendered_at_q():
    """The rendering helper poses the URDF: q_start and another q give different pictures; no robot differs too."""
    from components.evaluate import figures as F
    from tests.conftest import compose_config

    robot = compose_config(["+experiment=smoke"])["robot"]
    from components.robot.model import RobotSpec

    attrs = RobotSpec.from_config(robot).to_attrs()
    q0 = np.asarray(attrs["q_start"])
    view = F.look_at_view((1.5, -1.2, 1.0), (0.3, 0, 0.3))
    box = F.Mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float) * 0.1,
                 np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]), np.eye(4))
    a = F.render_robot_scene(attrs, q0, [box], None, view, width=160, height=120)
    b = F.render_robot_scene(attrs, q0 + 0.5, [box], None, view, width=160, height=120)
    c = F.render_robot_scene(None, q0, [box], None, view, width=160, height=120)
    assert a.shape == (120, 160, 3) and a.dtype == np.uint8
    assert (a != b).any(axis=-1).mean() > 0.01 and (a != c).any(axis=-1).mean() > 0.01


@pytest.mark.skipif(not (CONF / "environment" / "box.yaml").is_file(), reason="no box environment")
def test_fig6_shows_a_box_scene(tmp_path):
    run_pipeline(tmp_path / "run", tmp_path / "store", "environment=box", "scene.n_train=1", "scene.n_test=1")
    proc = run_viz(tmp_path / "run")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    manifest = cc.load_manifest(tmp_path / "run")
    camera = next(iter(cc.by_scene(manifest, "scene").values())).attrs["camera"]
    _check_robot_figure(tmp_path / "run" / "fig6_box_scene.png", camera)
