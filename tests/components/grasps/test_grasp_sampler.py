"""propose_grasps on small hand-built scenes, checked against independent geometry."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from trimesh.ray.ray_triangle import RayMeshIntersector as NumpyRayIntersector

from components.grasps import GraspParams, GraspProposals, propose_grasps
from components.world.camera import Camera
from components.world.scene import SceneGeometry, SceneObject

TABLE_TOP = 0.0


def make_scene(objects: list[tuple[trimesh.Trimesh, tuple[float, float, float]]], table: bool = True) -> SceneGeometry:
    """Objects (mesh in its own frame, world position of that frame) on a 1 m table whose top is z = 0."""
    scene_objects = []
    for i, (mesh, position) in enumerate(objects):
        world_from_object = np.eye(4)
        world_from_object[:3, 3] = position
        scene_objects.append(SceneObject(f"obj{i}", "test", "train", mesh.vertices.astype(np.float32),
                                         mesh.faces.astype(np.int32), world_from_object))
    if table:
        box = trimesh.creation.box((1.0, 1.0, 0.05))
        box.apply_translation((0.0, 0.0, TABLE_TOP - 0.025))
        vertices, faces = box.vertices.astype(np.float32), box.faces.astype(np.int32)
    else:
        vertices, faces = np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32)
    return SceneGeometry("tabletop", scene_objects, vertices, faces)


def cylinder(radius=0.03, height=0.12):
    return trimesh.creation.cylinder(radius=radius, height=height, sections=48)


def side_camera(target_z=0.06, width=64, height=48):
    return Camera.from_fov(width, height, 45.0, eye=(0.4, 0.0, 0.3), target=(0.0, 0.0, target_z))


def top_camera(width=64, height=48, eye_z=0.45):
    return Camera.from_fov(width, height, 40.0, eye=(0.0, 0.0, eye_z), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0))


def world_rays(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Contract pixel rays in the world frame, written out here: origins, unit directions [H*W, 3]."""
    u, v = np.meshgrid(np.arange(camera.width), np.arange(camera.height))
    d_cam = np.stack([(u + 0.5 - camera.cx) / camera.fx, (v + 0.5 - camera.cy) / camera.fy, np.ones(u.shape)], -1)
    d_cam = d_cam.reshape(-1, 3)
    d_world = d_cam @ camera.world_from_camera[:3, :3].T
    d_world /= np.linalg.norm(d_world, axis=1, keepdims=True)
    return np.broadcast_to(camera.world_from_camera[:3, 3], d_world.shape).copy(), d_world


def first_hits_numpy(meshes: list[trimesh.Trimesh], origins, directions):
    """Independent first hits (trimesh's pure-numpy triangle intersector): (mesh index or -1, point)."""
    n = len(origins)
    best = np.full(n, np.inf)
    owner = np.full(n, -1)
    points = np.zeros((n, 3))
    for i, mesh in enumerate(meshes):
        locations, rays, _ = NumpyRayIntersector(mesh).intersects_location(origins, directions, multiple_hits=True)
        dist = np.einsum("ij,ij->i", locations - origins[rays], directions[rays])
        for ray, d, loc in zip(rays, dist, locations):
            if d < best[ray]:
                best[ray], owner[ray], points[ray] = d, i, loc
    return owner, points


def to_world(camera: Camera, points_cam: np.ndarray) -> np.ndarray:
    return points_cam @ camera.world_from_camera[:3, :3].T + camera.world_from_camera[:3, 3]


def contract_pose(world_from_camera, point, normal, theta, sigma) -> np.ndarray:
    """The contract's TCP frame, from its text: a = -n; c = camera x projected onto the plane normal to a,
    normalised (camera y if shorter than 1e-6), rotated by theta about a; columns (c x a, c, a); origin
    p + sigma n; pose = world_from_camera @ that."""
    n = np.asarray(normal, dtype=np.float64)
    a = -n / np.linalg.norm(n)
    c = np.array([1.0, 0.0, 0.0]) - a[0] * a
    if np.linalg.norm(c) < 1e-6:
        c = np.array([0.0, 1.0, 0.0]) - a[1] * a
    c /= np.linalg.norm(c)
    # Rodrigues' rotation formula, all terms.
    c = c * np.cos(theta) + np.cross(a, c) * np.sin(theta) + a * np.dot(a, c) * (1 - np.cos(theta))
    frame = np.eye(4)
    frame[:3, 0], frame[:3, 1], frame[:3, 2] = np.cross(c, a), c, a
    frame[:3, 3] = point + sigma * n
    return world_from_camera @ frame


@pytest.fixture(scope="module")
def cylinder_case():
    scene = make_scene([(cylinder(), (0.0, 0.0, 0.06))])
    camera = side_camera()
    return scene, camera, propose_grasps(scene, camera, GraspParams(), seed=0)


def test_cylinder_proposals_only_on_object_pixels(cylinder_case):
    scene, camera, proposals = cylinder_case
    assert len(proposals) > 50
    owner, _ = first_hits_numpy(scene.object_meshes_world() + [scene.obstacle_mesh()], *world_rays(camera))
    object_mask = (owner == 0).reshape(camera.height, camera.width)
    u, v = proposals.uv[:, 0], proposals.uv[:, 1]
    assert object_mask[v, u].all()
    assert (proposals.object_index == 0).all()
    # At most one per pixel, sorted by (v, u).
    flat = v.astype(np.int64) * camera.width + u
    assert np.all(np.diff(flat) > 0)
    # Most of the cylinder's pixels get one: a side view closes across the axis, the top near its centre.
    assert len(proposals) >= 0.5 * object_mask.sum()


def test_dtypes_and_shapes(cylinder_case):
    _, _, p = cylinder_case
    m = len(p)
    expected = {"uv": (np.int32, (m, 2)), "theta": (np.float32, (m,)), "sigma": (np.float32, (m,)),
                "normal": (np.float32, (m, 3)), "object_index": (np.int16, (m,)), "point": (np.float64, (m, 3)),
                "pose": (np.float64, (m, 4, 4)), "score": (np.float32, (m,)),
                "contacts": (np.float64, (m, 2, 3)), "contact_normals": (np.float32, (m, 2, 3))}
    for name, (dtype, shape) in expected.items():
        array = getattr(p, name)
        assert array.dtype == dtype and array.shape == shape, name
    params = GraspParams()
    assert np.isin(p.sigma, np.float32(params.sigmas)).all()
    assert np.isin(p.theta, params.thetas().astype(np.float32)).all()
    assert ((p.score >= 0) & (p.score <= 1)).all()


def test_normals_unit_and_facing_camera(cylinder_case):
    _, camera, p = cylinder_case
    rays = np.stack([(p.uv[:, 0] + 0.5 - camera.cx) / camera.fx, (p.uv[:, 1] + 0.5 - camera.cy) / camera.fy,
                     np.ones(len(p))], axis=1)
    np.testing.assert_allclose(np.linalg.norm(p.normal, axis=1), 1.0, atol=1e-6)
    assert (np.einsum("ij,ij->i", p.normal, rays) < 0).all()


def test_pose_matches_contract_formula(cylinder_case):
    _, camera, p = cylinder_case
    for i in range(len(p)):
        expected = contract_pose(camera.world_from_camera, p.point[i], p.normal[i].astype(np.float64),
                                 float(p.theta[i]), float(p.sigma[i]))
        np.testing.assert_allclose(p.pose[i], expected, atol=1e-9)
    rotations = p.pose[:, :3, :3]
    np.testing.assert_allclose(rotations @ rotations.transpose(0, 2, 1), np.broadcast_to(np.eye(3), rotations.shape),
                               atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(rotations), 1.0, atol=1e-9)


def test_contacts_on_surface_and_closing_line(cylinder_case):
    scene, camera, p = cylinder_case
    params = GraspParams()
    mesh = scene.object_meshes_world()[0]
    contacts_world = to_world(camera, p.contacts.reshape(-1, 3))
    _, distance, _ = trimesh.proximity.closest_point(mesh, contacts_world)
    assert distance.max() < 1e-6
    tcp, closing = p.pose[:, :3, 3], p.pose[:, :3, 1]
    along = np.einsum("mkj,mj->mk", contacts_world.reshape(-1, 2, 3) - tcp[:, None], closing)  # [m, 2]
    off_line = contacts_world.reshape(-1, 2, 3) - tcp[:, None] - along[..., None] * closing[:, None]
    assert np.abs(off_line).max() < 1e-6
    # The +c finger's contact on the +c side, the -c one's on the other, both within the opening.
    assert (along[:, 0] >= 0).all() and (along[:, 1] <= 0).all()
    assert (along[:, 0] <= params.opening / 2).all() and (along[:, 1] >= -params.opening / 2).all()
    assert (along[:, 0] - along[:, 1] >= params.min_grasp_width).all()


def test_sphere_hit_points_match_independent_ray_math():
    radius, centre = 0.025, np.array([0.0, 0.0, 0.025])
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=radius)
    scene = make_scene([(sphere, tuple(centre))])
    camera = side_camera(target_z=0.025)
    p = propose_grasps(scene, camera, GraspParams(), seed=0)
    assert len(p) > 20
    origins, directions = world_rays(camera)
    flat = p.uv[:, 1].astype(np.int64) * camera.width + p.uv[:, 0]
    # Exact: the first hit against the same triangles (a pure-numpy intersector, world frame).
    owner, exact = first_hits_numpy(scene.object_meshes_world() + [scene.obstacle_mesh()], origins[flat],
                                    directions[flat])
    assert (owner == 0).all()
    points_world = to_world(camera, p.point)
    np.testing.assert_allclose(points_world, exact, atol=1e-6)
    # Analytic: the near root of |o + t d - c| = r; the facets lie at most `sag` inside the sphere, so the
    # hit sits between the sphere and its `sag`-shrunk copy, and no farther than the shrunk sphere's root.
    o, d = origins[flat], directions[flat]
    sag = radius - np.linalg.norm(sphere.triangles_center, axis=1).min()

    def near_root(r):
        oc = o - centre
        b = np.einsum("ij,ij->i", oc, d)
        return -b - np.sqrt(b ** 2 - (np.einsum("ij,ij->i", oc, oc) - r ** 2))

    distance = np.linalg.norm(points_world - centre, axis=1)
    assert ((distance <= radius + 1e-9) & (distance >= radius - sag - 1e-9)).all()
    t = np.einsum("ij,ij->i", points_world - o, d)
    far_bound = np.nan_to_num(near_root(radius - sag), nan=np.inf)  # grazing rays may miss the shrunk sphere
    assert (t >= near_root(radius) - 1e-9).all() and (t <= far_bound + 1e-9).all()
    # The point lies on its pixel's contract ray.
    rays = np.stack([(p.uv[:, 0] + 0.5 - camera.cx) / camera.fx, (p.uv[:, 1] + 0.5 - camera.cy) / camera.fy,
                     np.ones(len(p))], axis=1)
    np.testing.assert_allclose(p.point / p.point[:, 2:3], rays, atol=1e-9)
    # Normals: the facet's, close to the radial direction.
    normals_world = p.normal @ camera.world_from_camera[:3, :3].T
    radial = (points_world - centre) / radius
    assert (np.einsum("ij,ij->i", normals_world, radial) > np.cos(np.deg2rad(8))).all()


def test_gripper_size_limits_spheres():
    big = make_scene([(trimesh.creation.icosphere(subdivisions=3, radius=0.06), (0.0, 0.0, 0.06))])
    small = make_scene([(trimesh.creation.icosphere(subdivisions=3, radius=0.025), (0.0, 0.0, 0.025))])
    # For a sphere every surface point is alike: a closing chord at depth s needs s >= 0.553 r to meet the
    # friction cone (atan 0.5) and a chord no longer than the 8 cm opening; for r = 6 cm they conflict.
    assert len(propose_grasps(big, side_camera(target_z=0.06), GraspParams(), seed=0)) == 0
    camera = side_camera(target_z=0.025)
    p = propose_grasps(small, camera, GraspParams(), seed=0)
    owner, _ = first_hits_numpy(small.object_meshes_world() + [small.obstacle_mesh()], *world_rays(camera))
    assert len(p) >= 0.5 * (owner == 0).sum()
    # And the depths chosen are the ones the analysis allows (0.553 r = 1.38 cm up to past the centre).
    assert (p.sigma <= -0.0138 + 1e-3).all()


def frustum(top_half: float, bottom_half: float, height: float) -> trimesh.Trimesh:
    corners = [(sx, sy) for sx in (-1, 1) for sy in (-1, 1)]
    points = [(sx * bottom_half, sy * bottom_half, 0.0) for sx, sy in corners]
    points += [(sx * top_half, sy * top_half, height) for sx, sy in corners]
    return trimesh.convex.convex_hull(np.array(points))


def test_friction_cone_rejects_slanted_contacts():
    lean = np.deg2rad(35.0)  # side faces 35 degrees off vertical: their normals 35 degrees off any level c
    height = 0.03
    slanted = make_scene([(frustum(0.02, 0.02 + height * np.tan(lean), height), (0.0, 0.0, 0.0))])
    upright = make_scene([(frustum(0.02, 0.02, height), (0.0, 0.0, 0.0))])
    camera = top_camera()
    assert len(propose_grasps(slanted, camera, GraspParams(friction_coefficient=0.5), seed=0)) == 0
    assert len(propose_grasps(upright, camera, GraspParams(friction_coefficient=0.5), seed=0)) > 10
    mu = 1.0
    p = propose_grasps(slanted, camera, GraspParams(friction_coefficient=mu), seed=0)
    assert len(p) > 10
    # Every accepted contact normal lies inside its cone: +c finger's contact normal near +c, the other near -c.
    closing_cam = np.linalg.inv(camera.world_from_camera)[:3, :3] @ p.pose[:, :3, 1].T  # [3, m]
    cos_plus = np.einsum("ij,ji->i", p.contact_normals[:, 0].astype(np.float64), closing_cam)
    cos_minus = -np.einsum("ij,ji->i", p.contact_normals[:, 1].astype(np.float64), closing_cam)
    assert (np.minimum(cos_plus, cos_minus) >= np.cos(np.arctan(mu)) - 1e-6).all()
    assert (np.maximum(np.arccos(np.clip(cos_plus, -1, 1)), np.arccos(np.clip(cos_minus, -1, 1)))
            > np.deg2rad(30)).all()  # and these contacts are indeed slanted beyond atan(0.5)


def test_open_hand_collision_filter():
    """A short cylinder on a wide base plate (one object): deep grasps on its top would put the open
    fingertips into the plate."""
    post = trimesh.creation.cylinder(radius=0.02, height=0.03, sections=48)
    post.apply_translation((0.0, 0.0, 0.01 + 0.015))
    plate = trimesh.creation.cylinder(radius=0.07, height=0.01, sections=48)
    plate.apply_translation((0.0, 0.0, 0.005))
    deep = GraspParams(sigmas=[-0.025, -0.03])  # fingertips 3.4 / 3.9 cm below the top, the plate at 3 cm
    camera = top_camera()
    alone = propose_grasps(make_scene([(post, (0.0, 0.0, 0.0))]), camera, deep, seed=0)
    assert (to_world(camera, alone.point)[:, 2] > 0.039).sum() > 5  # on the post's top (z = 0.04)
    on_plate = propose_grasps(make_scene([(trimesh.util.concatenate([post, plate]), (0.0, 0.0, 0.0))]), camera,
                              deep, seed=0)
    assert not (to_world(camera, on_plate.point)[:, 2] > 0.039).any()
    # Shallow grasps on the same top stay.
    shallow = propose_grasps(make_scene([(trimesh.util.concatenate([post, plate]), (0.0, 0.0, 0.0))]), camera,
                             GraspParams(sigmas=[-0.005, -0.01]), seed=0)
    assert len(shallow) > 5


def test_collide_with_scene_includes_the_table():
    short = cylinder(radius=0.03, height=0.03)
    scene = make_scene([(short, (0.0, 0.0, 0.015))])
    camera = top_camera()
    deep = dict(sigmas=[-0.03, -0.035])  # fingertips 3.9 / 4.4 cm below the top: through the table
    assert len(propose_grasps(scene, camera, GraspParams(collide_with="object", **deep), seed=0)) > 5
    assert len(propose_grasps(scene, camera, GraspParams(collide_with="scene", **deep), seed=0)) == 0
    assert len(propose_grasps(scene, camera, GraspParams(collide_with="scene", sigmas=[-0.01]), seed=0)) > 5


def test_max_proposals_subset_is_seeded_and_capped(cylinder_case):
    scene, camera, full = cylinder_case
    capped = GraspParams(max_proposals=10)
    a = propose_grasps(scene, camera, capped, seed=3)
    b = propose_grasps(scene, camera, capped, seed=3)
    c = propose_grasps(scene, camera, capped, seed=4)
    assert len(a) == 10
    for name in ("uv", "theta", "sigma", "pose", "score"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.uv, c.uv)
    # A subset of the uncapped proposals, identical rows, still in pixel order.
    full_flat = full.uv[:, 1].astype(np.int64) * camera.width + full.uv[:, 0]
    a_flat = a.uv[:, 1].astype(np.int64) * camera.width + a.uv[:, 0]
    assert np.all(np.diff(a_flat) > 0)
    rows = np.searchsorted(full_flat, a_flat)
    np.testing.assert_array_equal(full_flat[rows], a_flat)
    for name in ("theta", "sigma", "normal", "pose", "score", "contacts"):
        np.testing.assert_array_equal(getattr(full, name)[rows], getattr(a, name))
    assert len(propose_grasps(scene, camera, GraspParams(max_proposals=0), seed=0)) == 0
    everything = propose_grasps(scene, camera, GraspParams(max_proposals=len(full) + 5), seed=0)
    np.testing.assert_array_equal(everything.uv, full.uv)


def test_deterministic(cylinder_case):
    scene, camera, first = cylinder_case
    again = propose_grasps(scene, camera, GraspParams(), seed=0)
    other_seed = propose_grasps(scene, camera, GraspParams(), seed=99)  # no cap: the seed is unused
    for name, array in first.to_arrays().items():
        np.testing.assert_array_equal(array, again.to_arrays()[name])
        np.testing.assert_array_equal(array, other_seed.to_arrays()[name])


def test_multiple_objects_get_their_own_index():
    scene = make_scene([(cylinder(0.03, 0.1), (0.0, -0.08, 0.05)), (cylinder(0.025, 0.08), (0.0, 0.08, 0.04))])
    camera = side_camera(target_z=0.05)
    p = propose_grasps(scene, camera, GraspParams(), seed=0)
    owner, _ = first_hits_numpy(scene.object_meshes_world() + [scene.obstacle_mesh()], *world_rays(camera))
    flat = p.uv[:, 1].astype(np.int64) * camera.width + p.uv[:, 0]
    np.testing.assert_array_equal(p.object_index, owner[flat])
    assert set(np.unique(p.object_index)) == {0, 1}


def assert_empty(p: GraspProposals):
    reference = GraspProposals.empty()
    assert len(p) == 0
    for name, array in reference.to_arrays().items():
        got = getattr(p, name)
        assert got.dtype == array.dtype and got.shape == array.shape, name


def test_empty_cases():
    camera = side_camera()
    assert_empty(propose_grasps(make_scene([]), camera, GraspParams(), seed=0))  # the table only
    assert_empty(propose_grasps(make_scene([], table=False), camera, GraspParams(), seed=0))  # nothing at all
    looking_away = Camera.from_fov(32, 24, 45.0, eye=(0.4, 0.0, 0.3), target=(1.0, 0.0, 0.6))
    assert_empty(propose_grasps(make_scene([(cylinder(), (0.0, 0.0, 0.06))]), looking_away, GraspParams(), seed=0))
    # Objects seen but no valid grasp (too big for the hand).
    box = trimesh.creation.box((0.2, 0.2, 0.2))
    assert_empty(propose_grasps(make_scene([(box, (0.0, 0.0, 0.1))]), camera, GraspParams(), seed=0))


def test_the_probe_screen_gives_every_probes_verdict():
    """_hand_collides with hand_probe_screen (its probes cast first, the rest only where none meets) says what
    casting every probe says, on random hand poses around a cylinder: some meet it through the screen, some only
    through the other probes, some not at all."""
    from components.grasps.hand import hand_probe_screen, hand_probe_segments
    from components.grasps.raycast import MeshRaycaster
    from components.grasps.sampler import _hand_collides
    from scipy.spatial.transform import Rotation

    params = GraspParams()
    starts, ends = hand_probe_segments(params)
    screen = hand_probe_screen(params)
    assert 0 < screen.sum() < len(screen)
    rng = np.random.default_rng(3)
    frames = np.tile(np.eye(4), (400, 1, 1))
    frames[:, :3, :3] = Rotation.random(400, random_state=rng).as_matrix()
    frames[:, :3, 3] = rng.uniform(-0.12, 0.12, (400, 3))
    caster = MeshRaycaster(cylinder())
    with caster.kept():
        every = _hand_collides(frames, caster, starts, ends)
        screened = _hand_collides(frames, caster, starts, ends, screen)
        through_screen = _hand_collides(frames, caster, starts[screen], ends[screen])
    np.testing.assert_array_equal(screened, every)
    assert through_screen.any() and (every & ~through_screen).any() and (~every).any()
