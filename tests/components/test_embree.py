"""The serialised embree helpers agree with trimesh's own queries, also from several threads at once."""
import threading

import numpy as np
import trimesh

from components.embree import contains, first_hit_faces


def test_contains_matches_trimesh_from_concurrent_threads():
    mesh = trimesh.creation.annulus(r_min=0.03, r_max=0.04, height=0.08)
    points = np.random.default_rng(0).random((3000, 3)) * 0.1 - 0.05
    expected = mesh.copy().contains(points)
    assert 0 < expected.sum() < len(points)
    results, errors = [], []

    def work():
        try:
            for _ in range(20):
                results.append(contains(mesh.copy(), points))
        except Exception as err:  # pragma: no cover - reported below
            errors.append(err)

    threads = [threading.Thread(target=work) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(results) == 60
    assert all(np.array_equal(r, expected) for r in results)
    assert contains(mesh, np.zeros((0, 3))).shape == (0,)


def test_first_hit_faces_in_chunks_equal_one_call():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.1)
    rng = np.random.default_rng(1)
    origins = np.tile([0.0, 0.0, 1.0], (500, 1))
    targets = rng.normal(0, 0.08, (500, 3))
    directions = targets - origins
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    whole = first_hit_faces(mesh, origins, directions, max_rays=1 << 20)
    chunked = first_hit_faces(mesh, origins, directions, max_rays=7)
    assert np.array_equal(whole, chunked) and (whole >= 0).any() and (whole < 0).any()
    reference = mesh.ray.intersects_first(origins, directions)
    assert np.array_equal(whole, reference)


def test_a_kept_scene_answers_as_a_fresh_one_per_query_and_is_released():
    from components.embree import KeptIntersector
    from components.grasps.raycast import MeshRaycaster

    mesh = trimesh.creation.annulus(r_min=0.03, r_max=0.04, height=0.08)
    rng = np.random.default_rng(1)
    origins = rng.random((500, 3)) * 0.2 - 0.1
    directions = rng.normal(size=(500, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    fresh = first_hit_faces(mesh, origins, directions, max_rays=128)
    assert (fresh >= 0).any() and (fresh < 0).any()
    kept = KeptIntersector(mesh)
    for _ in range(3):  # one scene, several queries, in chunks as well
        np.testing.assert_array_equal(first_hit_faces(mesh, origins, directions, max_rays=128, kept=kept), fresh)
    kept.release()
    assert kept._intersector is None
    caster = MeshRaycaster(mesh)
    expected = caster.first_hits(origins, directions)
    with caster.kept():
        assert caster._kept is not None
        for got, want in zip(caster.first_hits(origins, directions), expected):
            np.testing.assert_array_equal(got, want)
    assert caster._kept is None  # released on leaving, and later queries build their own again
