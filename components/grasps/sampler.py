"""Grasp proposals: at most one parallel-jaw grasp per object pixel, chosen by an analytic metric.

For every pixel whose ray first meets an object, the hand approaches the hit point p along a = -n and
every candidate (theta, sigma) of GraspParams is scored:
  1. contact: from each open finger (TCP +- opening/2 * c) a ray runs along the closing line towards the
     TCP against the object's mesh. Both must hit a front face (so the finger starts outside the object)
     no farther than the TCP (the contacts straddle it), the contacts must be at least min_grasp_width
     apart, and each contact normal must lie within the friction cone (half-angle atan(mu)) about the
     direction that points back at its finger. As both contacts lie on the closing line, this is the
     antipodal (force-closure) condition of two frictional point contacts.
  2. open-hand collision: probe segments through the open fingers' and the palm's boxes must not meet
     the object (or the whole scene, see GraspParams.collide_with). A cheap filter: the exact hand
     collision check is a later stage's.
The pixel keeps its best-scoring valid candidate; ties go to the earlier candidate in the order
(sigmas as configured, then theta ascending). Everything is computed in the camera frame.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import trimesh

from components.geometry import grasp_frames_camera, invert_transform
from components.grasps.hand import hand_probe_screen, hand_probe_segments
from components.grasps.params import GraspParams
from components.grasps.raycast import MeshRaycaster, concatenate_meshes
from components.world.camera import Camera
from components.world.scene import SceneGeometry

OBSTACLE = -1  # face owner label of the environment mesh
CHUNK_GRASPS = 1 << 17  # (pixel, candidate) pairs evaluated at once: bounds memory at 640x480
MIN_FINGER_CLEARANCE = 1e-9  # metres: a finger starting on the surface touches it


@dataclass
class GraspProposals:
    """The `grasps` artifact's arrays (contract names and dtypes) plus the contacts the metric found."""
    uv: np.ndarray  # [m, 2] int32, (column u, row v)
    theta: np.ndarray  # [m] float32, radians
    sigma: np.ndarray  # [m] float32, metres along the normal
    normal: np.ndarray  # [m, 3] float32, unit, camera frame, out of the surface
    object_index: np.ndarray  # [m] int16, index into scene.objects
    point: np.ndarray  # [m, 3] float64, camera-frame surface point the pixel's ray first meets
    pose: np.ndarray  # [m, 4, 4] float64, world_from_tcp
    score: np.ndarray  # [m] float32, the metric's score in [0, 1], higher is better
    contacts: np.ndarray  # [m, 2, 3] float64, camera frame; [:, 0] under the +c finger, [:, 1] under the -c one
    contact_normals: np.ndarray  # [m, 2, 3] float32, camera frame, the object's outward face normals there

    def __len__(self) -> int:
        return int(self.uv.shape[0])

    @classmethod
    def empty(cls) -> "GraspProposals":
        return cls(uv=np.zeros((0, 2), np.int32), theta=np.zeros(0, np.float32), sigma=np.zeros(0, np.float32),
                   normal=np.zeros((0, 3), np.float32), object_index=np.zeros(0, np.int16),
                   point=np.zeros((0, 3), np.float64), pose=np.zeros((0, 4, 4), np.float64),
                   score=np.zeros(0, np.float32), contacts=np.zeros((0, 2, 3), np.float64),
                   contact_normals=np.zeros((0, 2, 3), np.float32))

    def subset(self, index: np.ndarray) -> "GraspProposals":
        """The proposals at `index` (integer indices or a boolean mask), in that order."""
        return GraspProposals(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Name -> array, for writing the artifact."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_arrays(cls, arrays) -> "GraspProposals":
        return cls(**{f.name: np.asarray(arrays[f.name]) for f in fields(cls)})


def propose_grasps(scene: SceneGeometry, camera: Camera, params: GraspParams, seed: int) -> GraspProposals:
    """At most one grasp per object pixel, sorted by pixel (v, then u).

    seed only drives the max_proposals subset. No object pixel or no valid grasp gives empty arrays."""
    camera_from_world = invert_transform(camera.world_from_camera)
    object_meshes = [mesh.apply_transform(camera_from_world) for mesh in scene.object_meshes_world()]
    obstacle_mesh = scene.obstacle_mesh().apply_transform(camera_from_world)
    scene_mesh, face_owner = concatenate_meshes(object_meshes + [obstacle_mesh],
                                                list(range(len(object_meshes))) + [OBSTACLE])
    scene_caster = MeshRaycaster(scene_mesh)

    with scene_caster.kept():  # one embree scene per mesh for all of its queries
        pixels, points, normals, owners = _first_object_hits(scene_caster, face_owner, camera)
        if pixels.size == 0:
            return GraspProposals.empty()

        probe_starts, probe_ends = hand_probe_segments(params)
        probe_screen = hand_probe_screen(params)
        chosen = []  # per object: (pixel rows of `pixels`, best candidate, score, contacts, contact normals)
        for k, mesh in enumerate(object_meshes):
            rows = np.flatnonzero(owners == k)
            if rows.size == 0:
                continue
            object_caster = MeshRaycaster(mesh)
            collision_caster = scene_caster if params.collide_with == "scene" else object_caster
            with object_caster.kept():
                best, score, contacts, contact_normals = _best_grasps(
                    points[rows], normals[rows], object_caster, collision_caster, params, probe_starts, probe_ends,
                    probe_screen)
            keep = best >= 0
            chosen.append((rows[keep], best[keep], score[keep], contacts[keep], contact_normals[keep]))
    if not chosen or sum(c[0].size for c in chosen) == 0:
        return GraspProposals.empty()

    rows, candidate, score, contacts, contact_normals = (np.concatenate(parts) for parts in zip(*chosen))
    order = np.argsort(pixels[rows], kind="stable")  # pixel index v * W + u: sorts by v, then u
    rows, candidate, score, contacts, contact_normals = (
        a[order] for a in (rows, candidate, score, contacts, contact_normals))

    if params.max_proposals is not None and rows.size > params.max_proposals:
        keep = np.sort(np.random.default_rng(seed).choice(rows.size, size=params.max_proposals, replace=False))
        rows, candidate, score, contacts, contact_normals = (
            a[keep] for a in (rows, candidate, score, contacts, contact_normals))

    cand_theta, cand_sigma = _candidates(params)
    theta = cand_theta[candidate].astype(np.float32)
    sigma = cand_sigma[candidate].astype(np.float32)
    normal = normals[rows].astype(np.float32)
    point = points[rows]
    # The pose is built from the stored (float32) theta, sigma and normal so it can be recomputed from them.
    camera_from_tcp = grasp_frames_camera(point, normal.astype(np.float64), theta.astype(np.float64),
                                          sigma.astype(np.float64))
    pixel = pixels[rows]
    return GraspProposals(
        uv=np.stack([pixel % camera.width, pixel // camera.width], axis=1).astype(np.int32),
        theta=theta, sigma=sigma, normal=normal, object_index=owners[rows].astype(np.int16), point=point,
        pose=camera.world_from_camera @ camera_from_tcp, score=score.astype(np.float32),
        contacts=contacts, contact_normals=contact_normals.astype(np.float32))


def _candidates(params: GraspParams) -> tuple[np.ndarray, np.ndarray]:
    """Candidate (theta [K], sigma [K]), sigma-major: candidate k = (thetas[k % T], sigmas[k // T])."""
    thetas = params.thetas()
    sigmas = np.asarray(params.sigmas, dtype=np.float64)
    return np.tile(thetas, sigmas.size), np.repeat(sigmas, thetas.size)


def _first_object_hits(scene_caster: MeshRaycaster, face_owner: np.ndarray, camera: Camera):
    """Pixels whose ray first meets an object.

    Returns (pixels [n] int64 flat index v * W + u, points [n, 3] camera frame, normals [n, 3] unit and
    facing the camera, owners [n] int64 object index)."""
    rays = camera.pixel_rays().reshape(-1, 3)  # [H*W, 3], row-major: flat index v * W + u
    faces, distances = scene_caster.first_hits(np.zeros_like(rays), rays)
    on_object = faces >= 0
    on_object[on_object] = face_owner[faces[on_object]] != OBSTACLE
    pixels = np.flatnonzero(on_object)
    faces, rays = faces[pixels], rays[pixels]
    points = distances[pixels, None] * rays / np.linalg.norm(rays, axis=1, keepdims=True)  # [n, 3]
    normals = scene_caster.face_normals[faces].copy()  # [n, 3]
    # A back face (the normal along the ray) means the far side of a surface: point it at the camera.
    back = np.einsum("ij,ij->i", normals, rays) > 0
    normals[back] *= -1.0
    usable = np.linalg.norm(normals, axis=1) > 0.5  # degenerate faces have zero normals
    return pixels[usable], points[usable], normals[usable], face_owner[faces[usable]]


def _best_grasps(points: np.ndarray, normals: np.ndarray, object_caster: MeshRaycaster,
                 collision_caster: MeshRaycaster, params: GraspParams, probe_starts: np.ndarray,
                 probe_ends: np.ndarray, probe_screen: np.ndarray | None = None):
    """The best valid candidate per surface point of one object.

    points, normals: [n, 3] camera frame. Returns (best [n] int64 candidate index or -1, score [n],
    contacts [n, 2, 3], contact_normals [n, 2, 3])."""
    cand_theta, cand_sigma = _candidates(params)
    n_cand = cand_theta.size
    n = points.shape[0]
    best = np.full(n, -1, dtype=np.int64)
    best_score = np.zeros(n)
    best_contacts = np.zeros((n, 2, 3))
    best_contact_normals = np.zeros((n, 2, 3))
    chunk = max(1, CHUNK_GRASPS // n_cand)
    for start in range(0, n, chunk):
        rows = np.arange(start, min(n, start + chunk))
        m = rows.size
        frames = grasp_frames_camera(np.repeat(points[rows], n_cand, axis=0), np.repeat(normals[rows], n_cand, axis=0),
                                     np.tile(cand_theta, m), np.tile(cand_sigma, m))  # [m*K, 4, 4]
        contact = _contact_metric(frames, np.tile(cand_sigma, m), object_caster, params)
        score = contact["score"].reshape(m, n_cand)
        valid = np.isfinite(score)  # [m, K] contact-valid candidates
        # Collision probes are the expensive part: test each row's candidates best first, in rounds,
        # and stop at the first collision-free one.
        ranking = np.argsort(-score, axis=1, kind="stable")  # [m, K], best first, ties: lower index first
        n_valid = valid.sum(axis=1)
        pending = n_valid > 0
        for rank in range(n_cand):
            todo = np.flatnonzero(pending & (n_valid > rank))
            if todo.size == 0:
                break
            candidate = ranking[todo, rank]
            grasp = todo * n_cand + candidate  # flat (row, candidate) index into frames
            free = ~_hand_collides(frames[grasp], collision_caster, probe_starts, probe_ends, probe_screen)
            done, candidate, grasp = todo[free], candidate[free], grasp[free]
            pending[done] = False
            best[rows[done]] = candidate
            best_score[rows[done]] = contact["score"][grasp]
            best_contacts[rows[done]] = contact["contacts"][grasp]
            best_contact_normals[rows[done]] = contact["contact_normals"][grasp]
    return best, best_score, best_contacts, best_contact_normals


def _contact_metric(frames: np.ndarray, sigma: np.ndarray, caster: MeshRaycaster, params: GraspParams) -> dict:
    """Parallel-jaw contact test and score of grasps.

    frames: [g, 4, 4] camera_from_tcp; sigma: [g]. Returns score [g] (-inf where invalid),
    contacts [g, 2, 3] and contact_normals [g, 2, 3] (+c finger first; zeros where a finger fails)."""
    g = frames.shape[0]
    tcp, closing = frames[:, :3, 3], frames[:, :3, 1]  # [g, 3]
    half_open = params.opening / 2
    # The +c finger starts at TCP + opening/2 * c and moves along -c, the -c finger mirrors it. The -c
    # finger's rays are cast only where the +c finger already found a good contact (about half the cost).
    plus = _finger_contacts(tcp + half_open * closing, -closing, np.arange(g), caster, params)
    minus = _finger_contacts(tcp - half_open * closing, closing, np.flatnonzero(plus["ok"]), caster, params)
    width = params.opening - plus["travel"] - minus["travel"]  # [g] distance between the contacts
    valid = plus["ok"] & minus["ok"] & (width >= params.min_grasp_width)

    friction_term = np.maximum(plus["angle"], minus["angle"]) / params.friction_half_angle  # [g], 0 best
    centring_term = np.abs(plus["travel"] - minus["travel"]) / params.opening  # contact midpoint off the TCP
    max_depth = np.abs(np.asarray(params.sigmas)).max()
    depth_term = np.abs(sigma) / max_depth if max_depth > 0 else np.zeros(g)
    total_weight = params.friction_weight + params.centring_weight + params.depth_weight
    penalty = (params.friction_weight * friction_term + params.centring_weight * centring_term
               + params.depth_weight * depth_term) / max(total_weight, 1e-12)  # weighted mean, in [0, 1]
    return {"score": np.where(valid, 1.0 - penalty, -np.inf),
            "contacts": np.stack([plus["point"], minus["point"]], axis=1),
            "contact_normals": np.stack([plus["normal"], minus["normal"]], axis=1)}


def _finger_contacts(starts: np.ndarray, motion: np.ndarray, cast: np.ndarray, caster: MeshRaycaster,
                     params: GraspParams) -> dict:
    """One finger closing from `starts` [g, 3] along unit `motion` [g, 3], for the grasps `cast` only.

    A contact is ok when the finger meets the mesh after moving more than 0 and at most opening/2 (up to
    the TCP) and the face normal there points back at the finger within the friction cone; pointing back
    also means a front face, i.e. the finger started outside the object. Returns ok [g] bool, travel [g],
    angle [g] (normal vs -motion), point [g, 3], normal [g, 3]; zeros where not ok."""
    g = starts.shape[0]
    out = {"ok": np.zeros(g, bool), "travel": np.zeros(g), "angle": np.zeros(g),
           "point": np.zeros((g, 3)), "normal": np.zeros((g, 3))}
    faces, travel = caster.first_hits(starts[cast], motion[cast])  # [c], [c]
    normal = caster.face_normals[np.maximum(faces, 0)]  # [c, 3]
    angle = np.arccos(np.clip(np.einsum("ij,ij->i", normal, -motion[cast]), -1.0, 1.0))  # [c]
    ok = ((faces >= 0) & (travel > MIN_FINGER_CLEARANCE) & (travel <= params.opening / 2)
          & (angle <= params.friction_half_angle))
    done = cast[ok]
    out["ok"][done] = True
    out["travel"][done] = travel[ok]
    out["angle"][done] = angle[ok]
    out["point"][done] = starts[done] + travel[ok, None] * motion[done]
    out["normal"][done] = normal[ok]
    return out


def _hand_collides(frames: np.ndarray, caster: MeshRaycaster, probe_starts: np.ndarray,
                   probe_ends: np.ndarray, screen: np.ndarray | None = None) -> np.ndarray:
    """Whether any probe segment of the open hand meets the mesh. frames: [g, 4, 4] camera_from_tcp;
    probe_starts, probe_ends: [S, 3] TCP frame; screen: [S] bool, the probes cast first (hand_probe_screen): the
    others only for the hands none of those meets, the same verdict for a third of the rays on the main job.
    Returns [g] bool."""
    if screen is None or screen.all() or not screen.any():
        return _probes_meet(frames, caster, probe_starts, probe_ends)
    meets = _probes_meet(frames, caster, probe_starts[screen], probe_ends[screen])
    rest = np.flatnonzero(~meets)
    meets[rest] = _probes_meet(frames[rest], caster, probe_starts[~screen], probe_ends[~screen])
    return meets


def _probes_meet(frames: np.ndarray, caster: MeshRaycaster, probe_starts: np.ndarray,
                 probe_ends: np.ndarray) -> np.ndarray:
    """[g] bool: any of the probe segments [S, 3] in the TCP frames [g, 4, 4] meets the mesh."""
    if len(frames) == 0:
        return np.zeros(0, dtype=bool)
    segment = probe_ends - probe_starts  # [S, 3]
    length = np.linalg.norm(segment, axis=1)  # [S]
    rotation, translation = frames[:, :3, :3], frames[:, :3, 3]
    origins = (rotation @ probe_starts.T).transpose(0, 2, 1) + translation[:, None, :]  # [g, S, 3]
    directions = (rotation @ (segment / length[:, None]).T).transpose(0, 2, 1)  # [g, S, 3]
    faces, distances = caster.first_hits(origins.reshape(-1, 3), directions.reshape(-1, 3))
    meets = (faces >= 0) & (distances <= np.tile(length, frames.shape[0]))
    return meets.reshape(frames.shape[0], -1).any(axis=1)
