"""Procedural watertight meshes for the `mugs_bowls` corpus (mugs with handles, footed bowls).

Every instance is a pure function of its id: the dimensions come from a Generator seeded by a
sha256 of the id, the solid is built with manifold3d (revolve / extrude / booleans, so the result is
a closed 2-manifold), and the output arrays are put in a canonical order so the bytes do not depend
on manifold's internal (possibly parallel) vertex ordering.

Object frame (shared by every corpus class): z up, bottom at z = 0, body axis on x = y = 0, so an
upright placement on a support at height h is a yaw rotation plus the translation (x, y, h).
Units: metres. Sizes suit a Franka Panda parallel-jaw gripper (8 cm max opening).
"""
from __future__ import annotations

import functools
import hashlib
from dataclasses import asdict, dataclass

import manifold3d
import numpy as np

from components.corpus.registry import ObjectClass, register_object_class

REVOLVE_SEGMENTS = 48  # around the vertical axis: smooth enough for grasping, ~1-3k faces per mesh
CURVE_POINTS = 12  # points on a bowl's curved profile
HANDLE_SEGMENTS = 40  # points on each ellipse of a mug handle


def instance_rng(instance_id: str) -> np.random.Generator:
    """Generator seeded from the instance id alone (stable across processes and platforms)."""
    digest = hashlib.sha256(f"reachfcn/corpus/instance/{instance_id}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


# --------------------------------------------------------------------------------------------------
# manifold3d helpers


def _counter_clockwise(points: np.ndarray) -> np.ndarray:
    """manifold's Positive fill rule needs CCW outer contours."""
    x, y = points[:, 0], points[:, 1]
    signed_area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    return points if signed_area > 0 else points[::-1]


def _revolve_profile(profile_rz: np.ndarray, segments: int = REVOLVE_SEGMENTS) -> manifold3d.Manifold:
    """Solid of revolution about z from a closed (radius, height) polygon (x >= 0)."""
    section = manifold3d.CrossSection([_counter_clockwise(np.asarray(profile_rz, dtype=np.float64))])
    return manifold3d.Manifold.revolve(section, circular_segments=segments)


def _canonical_arrays(solid: manifold3d.Manifold) -> tuple[np.ndarray, np.ndarray]:
    """(vertices float32 [V, 3], faces int32 [F, 3]) in a canonical order (sorted vertices, sorted faces).

    Sorting removes any dependence on manifold's internal ordering; rolling each face so its
    smallest index comes first keeps the winding (outward normals).
    """
    mesh = solid.to_mesh()
    vertices = np.asarray(mesh.vert_properties, dtype=np.float32)[:, :3]
    faces = np.asarray(mesh.tri_verts, dtype=np.int64)
    order = np.lexsort((vertices[:, 2], vertices[:, 1], vertices[:, 0]))
    new_index = np.empty(len(order), dtype=np.int64)
    new_index[order] = np.arange(len(order))
    vertices = np.ascontiguousarray(vertices[order])
    faces = new_index[faces]
    shift = np.argmin(faces, axis=1)
    faces = np.take_along_axis(faces, (shift[:, None] + np.arange(3)[None, :]) % 3, axis=1)
    faces = faces[np.lexsort((faces[:, 2], faces[:, 1], faces[:, 0]))]
    faces = np.ascontiguousarray(faces.astype(np.int32))
    vertices.flags.writeable = False  # the builders are lru_cached: shared arrays must not be mutated
    faces.flags.writeable = False
    return vertices, faces


# --------------------------------------------------------------------------------------------------
# mugs


@dataclass(frozen=True)
class MugDimensions:
    outer_radius: float  # at the rim (the widest part of the body)
    bottom_outer_radius: float  # slight taper towards the base
    height: float
    wall: float
    bottom_thickness: float
    handle_center_z: float
    handle_half_width_x: float  # semi-axes of the handle's centre ellipse (in the x-z plane)
    handle_half_height_z: float
    handle_thickness: float  # radial thickness of the handle ring
    handle_width: float  # extent of the handle along y
    handle_gap: float  # finger clearance between the body and the inside of the handle

    @classmethod
    def sample(cls, rng: np.random.Generator) -> "MugDimensions":
        outer_radius = rng.uniform(0.060, 0.085) / 2.0
        height = rng.uniform(0.07, 0.11)
        wall = rng.uniform(0.003, 0.006)
        bottom_thickness = rng.uniform(0.004, 0.008)
        taper = rng.uniform(0.0, 0.004)
        handle_thickness = rng.uniform(0.007, 0.010)
        half_thickness = handle_thickness / 2.0
        handle_gap = rng.uniform(0.012, 0.018)
        # The ellipse's inner part sinks a few mm into the wall so the handle is welded on, not touching.
        handle_half_width_x = handle_gap + half_thickness + rng.uniform(0.005, 0.009)
        handle_center_z = height * rng.uniform(0.47, 0.55)
        # Keep the handle between 6 mm above the base and 6 mm below the rim.
        max_half_height = min(height - 0.006 - handle_center_z, handle_center_z - 0.006) - half_thickness
        handle_half_height_z = min(height * rng.uniform(0.26, 0.34), max_half_height)
        handle_width = rng.uniform(0.008, 0.012)
        return cls(outer_radius, outer_radius - taper, height, wall, bottom_thickness, handle_center_z,
                   handle_half_width_x, handle_half_height_z, handle_thickness, handle_width, handle_gap)

    @property
    def handle_center_x(self) -> float:
        # Outer arc's inner edge sits handle_gap outside the rim radius.
        return self.outer_radius + self.handle_gap + self.handle_thickness / 2.0 - self.handle_half_width_x


def build_mug(dims: MugDimensions) -> manifold3d.Manifold:
    r_top, r_bottom, h = dims.outer_radius, dims.bottom_outer_radius, dims.height
    w, b = dims.wall, dims.bottom_thickness
    outer = _revolve_profile(np.array([[0.0, 0.0], [r_bottom, 0.0], [r_top, h], [0.0, h]]))
    # Cavity: the outer cone shrunk by the wall, from the bottom plate up past the rim (open top).
    slope = (r_top - r_bottom) / h

    def r_inner_at(z: float) -> float:
        return r_bottom + slope * z - w

    cavity_top = h + 0.01
    cavity = _revolve_profile(np.array([[0.0, b], [r_inner_at(b), b], [r_inner_at(cavity_top), cavity_top],
                                        [0.0, cavity_top]]))
    half_t = dims.handle_thickness / 2.0
    unit_circle = manifold3d.CrossSection.circle(1.0, HANDLE_SEGMENTS)
    ring = (unit_circle.scale((dims.handle_half_width_x + half_t, dims.handle_half_height_z + half_t))
            - unit_circle.scale((dims.handle_half_width_x - half_t, dims.handle_half_height_z - half_t)))
    # Extrude along +z, then turn the sketch's y into world z (rotate +90 deg about x: z -> y) and centre in y.
    handle = (ring.extrude(dims.handle_width)
              .rotate((90.0, 0.0, 0.0))
              .translate((dims.handle_center_x, dims.handle_width / 2.0, dims.handle_center_z)))
    # Subtract the cavity after the union, so the part of the ring that dips inside the mug is removed.
    return (outer + handle) - cavity


# --------------------------------------------------------------------------------------------------
# bowls


@dataclass(frozen=True)
class BowlDimensions:
    outer_radius: float  # at the rim
    height: float
    wall: float
    foot_radius: float
    foot_height: float

    @classmethod
    def sample(cls, rng: np.random.Generator) -> "BowlDimensions":
        outer_radius = rng.uniform(0.10, 0.16) / 2.0
        height = rng.uniform(0.04, 0.07)
        wall = rng.uniform(0.003, 0.006)
        foot_radius = outer_radius * rng.uniform(0.35, 0.5)
        foot_height = rng.uniform(0.003, 0.006)
        return cls(outer_radius, height, wall, foot_radius, foot_height)


def bowl_profile(dims: BowlDimensions, n_curve: int = CURVE_POINTS) -> np.ndarray:
    """Closed (radius, height) polygon: flat foot, quarter-ellipse outer wall, offset inner wall.

    The outer wall is horizontal at the foot and vertical at the rim, so the rim is a vertical
    band of thickness `wall` that a parallel-jaw gripper can straddle.
    """
    a = dims.outer_radius - dims.foot_radius  # horizontal semi-axis
    b = dims.height - dims.foot_height  # vertical semi-axis
    phi = np.linspace(0.0, np.pi / 2.0, n_curve)
    outer = np.stack([dims.foot_radius + a * np.sin(phi), dims.height - b * np.cos(phi)], axis=1)
    normal = np.stack([b * np.sin(phi), -a * np.cos(phi)], axis=1)  # out of the material, away from the cavity
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    inner = outer - dims.wall * normal
    inner_floor_z = dims.foot_height + dims.wall
    return np.concatenate([
        [[0.0, 0.0], [dims.foot_radius, 0.0]],
        outer,  # starts at (foot_radius, foot_height), ends at the rim (outer_radius, height)
        inner[::-1],  # rim back down to (foot_radius, inner_floor_z)
        [[0.0, inner_floor_z]],
    ])


def build_bowl(dims: BowlDimensions) -> manifold3d.Manifold:
    return _revolve_profile(bowl_profile(dims))


# --------------------------------------------------------------------------------------------------
# registered classes


@functools.lru_cache(maxsize=1024)
def mug_arrays(instance_id: str) -> tuple[np.ndarray, np.ndarray]:
    return _canonical_arrays(build_mug(MugDimensions.sample(instance_rng(instance_id))))


@functools.lru_cache(maxsize=1024)
def bowl_arrays(instance_id: str) -> tuple[np.ndarray, np.ndarray]:
    return _canonical_arrays(build_bowl(BowlDimensions.sample(instance_rng(instance_id))))


def mug_dimensions(instance_id: str) -> dict:
    return asdict(MugDimensions.sample(instance_rng(instance_id)))


def bowl_dimensions(instance_id: str) -> dict:
    return asdict(BowlDimensions.sample(instance_rng(instance_id)))


def _procedural_factory(name: str, arrays_fn, dimensions_fn):
    def factory(options: dict) -> ObjectClass:
        if options:
            raise ValueError(f"corpus.classes: class {name!r} takes no options, got {sorted(options)}")
        return ObjectClass(name=name, arrays=arrays_fn, dimensions=dimensions_fn, max_instances=None)
    return factory


register_object_class("mug", _procedural_factory("mug", mug_arrays, mug_dimensions))
register_object_class("bowl", _procedural_factory("bowl", bowl_arrays, bowl_dimensions))
