import numpy as np
import pytest
import trimesh

from components.render.depth import render_depth
from components.world.camera import Camera
from components.world.scene import SceneGeometry, SceneObject


def _scene():
    table = trimesh.creation.box((0.8, 1.0, 0.05))
    table.apply_translation((0.65, 0, -0.025))
    objects = []
    for i, (x, y) in enumerate([(0.55, 0.05), (0.45, -0.2), (0.7, 0.2)]):
        mesh = trimesh.creation.box((0.05, 0.03, 0.08)) if i else trimesh.creation.cylinder(radius=0.04, height=0.1, sections=48)
        mesh.apply_translation((0, 0, -mesh.bounds[0, 2]))
        pose = trimesh.transformations.rotation_matrix(0.5 * i, (0, 0, 1))
        pose[:3, 3] = (x, y, 0)
        objects.append(SceneObject(f"o{i}", "box", "train", mesh.vertices.astype(np.float32), mesh.faces.astype(np.int32), pose))
    return SceneGeometry("tabletop", objects, table.vertices.astype(np.float32), table.faces.astype(np.int32))


@pytest.mark.parametrize("size", [(64, 48), (160, 120)])
def test_pybullet_depth_matches_ray_casting(size):
    scene = _scene()
    camera = Camera.from_fov(*size, 45.0, (1.35, 0, 0.75), (0.55, 0, 0))
    tiny = render_depth(scene, camera, "pybullet")
    rays = render_depth(scene, camera, "raycast")
    assert tiny.dtype == np.float32 and tiny.shape == (size[1], size[0])
    assert ((tiny > 0) == (rays > 0)).mean() > 0.99
    both = (tiny > 0) & (rays > 0)
    assert np.percentile(np.abs(tiny - rays)[both], 99) < 1e-3


def test_depth_of_a_plane_is_analytic():
    """The table top seen straight from above at height 1 m reads 1 m at every pixel."""
    table = trimesh.creation.box((4.0, 4.0, 0.05))
    table.apply_translation((0, 0, -0.025))
    scene = SceneGeometry("tabletop", [], table.vertices.astype(np.float32), table.faces.astype(np.int32))
    camera = Camera.from_fov(32, 24, 40.0, (0, 0, 1.0), (0, 0, 0), up=(1.0, 0, 0))
    for backend in ("pybullet", "raycast"):
        depth = render_depth(scene, camera, backend)
        np.testing.assert_allclose(depth, 1.0, atol=1e-4)


def test_no_return_is_zero_and_bad_backend_is_named():
    scene = _scene()
    camera = Camera.from_fov(32, 24, 20.0, (0, 0, 1.0), (0, 0, 2.0), up=(1.0, 0, 0))  # looking up, at nothing
    assert not render_depth(scene, camera, "pybullet").any()
    with pytest.raises(ValueError, match="render.backend"):
        render_depth(scene, camera, "blender")


@pytest.mark.parametrize("backend", ["pybullet", "raycast"])
def test_several_cameras_of_one_scene_render_as_each_alone(backend):
    """render_depths loads the scene once for all its cameras (the Kinect model's finer sensor image beside the
    image's own): the same images, bit for bit, as one render_depth per camera."""
    from components.render.depth import render_depths

    scene = _scene()
    camera = Camera.from_fov(64, 48, 45.0, (1.35, 0, 0.75), (0.55, 0, 0))
    cameras = [camera, camera.scaled(4), camera]
    together = render_depths(scene, cameras, backend)
    for image, alone in zip(together, (render_depth(scene, c, backend) for c in cameras)):
        assert image.dtype == np.float32 and np.array_equal(image, alone)
    assert together[1].shape == (192, 256)


def test_obj_text_is_trimesh_obj_export_character_for_character(tmp_path):
    """The render stage writes the scene's meshes for pybullet with obj_text: the very bytes trimesh's OBJ export
    writes (so the depth images are those of trimesh's files), for a posed mug, a box and a named mesh."""
    from components.corpus.procedural import mug_arrays
    from components.render.depth import obj_text

    mug = trimesh.Trimesh(*mug_arrays("mug/obj-text"), process=False)
    mug.apply_transform(trimesh.transformations.random_rotation_matrix(np.random.default_rng(2).random(3)))
    mug.apply_translation([0.5, -0.2, 0.01])
    named = trimesh.creation.icosphere(subdivisions=1)
    named.metadata["name"] = "ball"
    for i, mesh in enumerate([mug, trimesh.creation.box((0.8, 1.0, 0.05)), named]):
        path = tmp_path / f"{i}.obj"
        mesh.export(path, file_type="obj", include_normals=False, include_color=False, include_texture=False)
        assert obj_text(mesh).encode("utf-8") == path.read_bytes()
