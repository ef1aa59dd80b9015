"""The distance field's construction paths, against trimesh's signed distances."""
import numpy as np
import torch
import trimesh
from scipy.spatial import cKDTree

from components.collision.sdf import SceneDistanceField, SDFParams, dense_samples, orthogonal_boxes
from components.world.box import Box
from tests.conftest import compose_config


def _box_environment_mesh():
    vertices, faces = Box.from_dict(compose_config(["+experiment=box_mugs"])["environment"]).obstacle_arrays()
    return trimesh.Trimesh(vertices.astype(np.float64), faces, process=False)


def _true_signed_distance(mesh, points):
    unsigned = np.abs(trimesh.proximity.signed_distance(mesh, points))
    return np.where(mesh.contains(points), -unsigned, unsigned)


def test_a_box_environment_splits_into_boxes_of_its_volume():
    mesh = _box_environment_mesh()
    assert mesh.is_watertight and not mesh.is_convex
    shape = orthogonal_boxes(mesh)
    assert shape is not None and 5 <= len(shape.solid) <= 20
    boxes = shape.solid
    assert abs(sum(np.prod(hi - lo) for lo, hi in boxes) - mesh.volume) < 1e-9
    bounding = np.prod(mesh.bounds[1] - mesh.bounds[0])
    assert abs(sum(np.prod(hi - lo) for lo, hi in shape.holes) - (bounding - mesh.volume)) < 1e-9
    # the boxes tile the solid: generic points are inside the mesh exactly when inside some box
    rng = np.random.default_rng(0)
    lo, hi = mesh.bounds
    points = lo + rng.random((4000, 3)) * (hi - lo)
    in_boxes = np.any([np.all((points > b_lo) & (points < b_hi), axis=1) for b_lo, b_hi in boxes], axis=0)
    assert np.array_equal(in_boxes, mesh.contains(points))


def test_meshes_that_are_not_orthogonal_solids_are_not_split():
    tilted = trimesh.creation.box(extents=(0.2, 0.1, 0.05))
    tilted.apply_transform(trimesh.transformations.rotation_matrix(0.3, (0, 0, 1)))
    assert orthogonal_boxes(tilted) is None
    open_box = trimesh.creation.box(extents=(0.2, 0.1, 0.05))
    open_box.update_faces(np.arange(len(open_box.faces)) > 1)  # one face removed: not watertight
    assert orthogonal_boxes(open_box) is None


def test_box_environment_field_is_a_tight_lower_bound():
    mesh = _box_environment_mesh()
    spacing = 0.01
    field = SceneDistanceField.from_meshes([mesh], SDFParams(spacing=spacing))
    rng = np.random.default_rng(1)
    lo, hi = mesh.bounds
    points = np.concatenate([lo - 0.15 + rng.random((2000, 3)) * (hi - lo + 0.3),
                             mesh.sample(1500, seed=3) + rng.normal(0, 0.01, (1500, 3))])
    true = _true_signed_distance(mesh, points)
    bound = field.lower_bound(torch.as_tensor(points, dtype=torch.float32)).double().numpy()
    assert (bound <= true + 1e-6).all()
    assert (true[bound > 0] > 0).all()
    # exact at the nodes, inside and out: only the Lipschitz step to the nearest node (twice: the node's
    # value is off by at most the step from the point's) and float32 are lost
    in_grid = np.all((points > lo - 0.09) & (points < hi + 0.09), axis=1)  # the grid's pad is 0.1
    assert in_grid.sum() > 2000
    assert (true - bound)[in_grid].max() <= spacing * np.sqrt(3) + 1e-5
    assert np.median((true - bound)[in_grid]) < spacing


def test_dense_samples_cover_every_face_to_eps():
    mesh = trimesh.creation.annulus(r_min=0.03, r_max=0.04, height=0.08)
    eps = 0.004
    samples = dense_samples(mesh, eps)
    surface = mesh.sample(5000, seed=4)
    distance, _ = cKDTree(samples).query(surface)
    assert distance.max() <= eps
    assert distance.max() > eps / 10  # not absurdly dense either
