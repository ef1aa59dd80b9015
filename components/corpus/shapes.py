"""Procedural watertight object classes beyond mugs and bowls: bottles and the 33 classes of `clutter33`.

Every class is a builder `rng -> (manifold3d.Manifold, dimensions dict)`; an instance is a pure
function of its id (instance_rng), built with manifold3d (revolve / extrude / hull / booleans: a
closed 2-manifold), then moved into the shared object frame (z up, bottom at z = 0, the bounding box
centred on x = y = 0; revolved bodies keep their axis there) and put in canonical array order.

Sizes (metres) suit the Panda's parallel-jaw gripper (8 cm opening, 4 cm of usable depth): every
class has some part a grasp can straddle (a body narrower than ~8 cm, a rim, a wall, a neck, a bar).
"""
from __future__ import annotations

import functools
from typing import Callable

import manifold3d
import numpy as np

from components.corpus.procedural import (REVOLVE_SEGMENTS, BowlDimensions, MugDimensions, _canonical_arrays,
                                          _counter_clockwise, _revolve_profile, build_bowl, build_mug, instance_rng)
from components.corpus.registry import ObjectClass, register_object_class

Builder = Callable[[np.random.Generator], tuple[manifold3d.Manifold, dict]]
SHAPES: dict[str, Builder] = {}


def shape(name: str):
    def wrap(fn: Builder) -> Builder:
        SHAPES[name] = fn
        return fn
    return wrap


# --------------------------------------------------------------------------------------------------
# helpers


def _prism(polygon_xy, height: float) -> manifold3d.Manifold:
    """Extrude a simple polygon (xy) along +z from z = 0."""
    section = manifold3d.CrossSection([_counter_clockwise(np.asarray(polygon_xy, dtype=np.float64))])
    return manifold3d.Manifold.extrude(section, height)


def _hollow_profile(outer: np.ndarray, wall: float, bottom: float) -> np.ndarray:
    """Closed (r, z) polygon of an open-topped vessel from its outer wall curve (r > 0, z increasing,
    starting at z = 0): the inner wall is the outer one shifted inwards by `wall`, floor `bottom` thick."""
    outer = np.asarray(outer, dtype=np.float64)
    inner = outer[outer[:, 1] >= bottom].copy()
    inner[:, 0] -= wall
    inner_floor = np.interp(bottom, outer[:, 1], outer[:, 0]) - wall
    return np.concatenate([[[0.0, 0.0]], outer, inner[::-1], [[inner_floor, bottom], [0.0, bottom]]])


def _torus(major: float, minor: float, segments: int = REVOLVE_SEGMENTS) -> manifold3d.Manifold:
    circle = manifold3d.CrossSection.circle(minor, 24).translate((major, minor))
    return manifold3d.Manifold.revolve(circle, circular_segments=segments)


def _sphere(radius: float, center=(0.0, 0.0, 0.0), segments: int = 32) -> manifold3d.Manifold:
    return manifold3d.Manifold.sphere(radius, segments).translate(tuple(float(c) for c in center))


def _union(parts: list[manifold3d.Manifold]) -> manifold3d.Manifold:
    return manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add)


def _smooth_profile(z: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Closed solid (r, z) profile from a radius curve r(z) (z increasing from 0), closed on the axis."""
    return np.concatenate([[[0.0, z[0]]], np.stack([r, z], axis=1), [[0.0, z[-1]]]])


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


# --------------------------------------------------------------------------------------------------
# bottle (also in mugs_bowls_bottles)


def bottle_profile(body_radius: float, body_height: float, shoulder_height: float, neck_radius: float,
                   neck_height: float, lip: float = 0.002, lip_height: float = 0.005, n_shoulder: int = 10) -> np.ndarray:
    """Closed (r, z) polygon: bevelled base, straight body, cosine shoulder, straight neck, a lip at the top."""
    bevel = 0.003
    t = np.linspace(0.0, 1.0, n_shoulder)
    shoulder_r = neck_radius + (body_radius - neck_radius) * 0.5 * (1.0 + np.cos(np.pi * t))
    shoulder_z = body_height + shoulder_height * t
    top = body_height + shoulder_height + neck_height
    return np.concatenate([
        [[0.0, 0.0], [body_radius - bevel, 0.0], [body_radius, bevel]],
        np.stack([shoulder_r, shoulder_z], axis=1),  # starts at (body_radius, body_height)
        [[neck_radius, top - lip_height], [neck_radius + lip, top - lip_height], [neck_radius + lip, top],
         [0.0, top]],
    ])


@shape("bottle")
def bottle(rng):
    # Body 7.5-9.5 cm across: a chord grasp of a circle of radius r needs both contact normals within the
    # friction cone (atan 0.5), i.e. a chord of at least 1.79 r inside the 8 cm opening, so bodies wider
    # than ~8.9 cm cannot be grasped and narrower ones only at a few depths; the 2-3 cm neck and the
    # shoulder take most proposals (62% at tabletop scale over 20 scenes; with 7-9 cm bodies it was 49%).
    dims = {"body_radius": _u(rng, 0.0375, 0.0475), "body_height": _u(rng, 0.10, 0.15),
            "shoulder_height": _u(rng, 0.03, 0.05), "neck_radius": _u(rng, 0.010, 0.015),
            "neck_height": _u(rng, 0.04, 0.07)}
    return _revolve_profile(bottle_profile(**dims)), dims


# --------------------------------------------------------------------------------------------------
# clutter33: containers


@shape("can")
def can(rng):
    r, h = _u(rng, 0.025, 0.036), _u(rng, 0.08, 0.13)
    recess, depth = 0.003, _u(rng, 0.003, 0.006)
    profile = [[0, 0], [r - 0.002, 0], [r, 0.002], [r, h], [r - recess, h], [r - recess, h - depth], [0, h - depth]]
    return _revolve_profile(np.array(profile)), {"radius": r, "height": h}


@shape("jar")
def jar(rng):
    r, h = _u(rng, 0.028, 0.038), _u(rng, 0.06, 0.10)
    neck, lid_r, lid_h = r * _u(rng, 0.78, 0.88), r * _u(rng, 0.88, 0.95), _u(rng, 0.012, 0.02)
    profile = [[0, 0], [r, 0], [r, h], [neck, h + 0.006], [lid_r, h + 0.006], [lid_r, h + 0.006 + lid_h],
               [0, h + 0.006 + lid_h]]
    return _revolve_profile(np.array(profile)), {"radius": r, "height": h + 0.006 + lid_h}


@shape("cup")
def cup(rng):
    r0, r1, h = _u(rng, 0.022, 0.03), _u(rng, 0.03, 0.04), _u(rng, 0.07, 0.11)
    outer = np.array([[r0, 0.0], [r1, h]])
    return _revolve_profile(_hollow_profile(outer, _u(rng, 0.002, 0.004), _u(rng, 0.004, 0.008))), \
        {"bottom_radius": r0, "top_radius": r1, "height": h}


@shape("bucket")
def bucket(rng):
    r0, r1, h = _u(rng, 0.04, 0.05), _u(rng, 0.05, 0.062), _u(rng, 0.07, 0.10)
    wall, rim = _u(rng, 0.003, 0.005), _u(rng, 0.003, 0.005)
    outer = np.array([[r0, 0.0], [r1, h - 0.008], [r1 + rim, h - 0.008], [r1 + rim, h]])
    # inner wall: straight, parallel to the lower outer wall
    profile = np.concatenate([[[0, 0]], outer, [[r1 - wall, h], [r0 - wall, 0.006], [0, 0.006]]])
    return _revolve_profile(profile), {"bottom_radius": r0, "top_radius": r1, "height": h}


@shape("vase")
def vase(rng):
    h, r0 = _u(rng, 0.10, 0.16), _u(rng, 0.025, 0.035)
    bulge, neck = _u(rng, 0.005, 0.012), _u(rng, 0.4, 0.6)
    z = np.linspace(0.0, h, 16)
    r = r0 + bulge * np.sin(np.pi * z / h * 1.2) - r0 * (1 - neck) * (z / h) ** 2
    return _revolve_profile(_hollow_profile(np.stack([r, z], 1), 0.003, 0.006)), {"height": h, "base_radius": r0}


@shape("goblet")
def goblet(rng):
    base_r, base_t = _u(rng, 0.028, 0.036), _u(rng, 0.004, 0.006)
    stem_r, stem_h = _u(rng, 0.004, 0.007), _u(rng, 0.04, 0.07)
    cup_r, cup_h, wall = _u(rng, 0.03, 0.04), _u(rng, 0.05, 0.07), 0.003
    z0 = base_t + stem_h
    phi = np.linspace(0.0, np.pi / 2, 8)
    outer = np.stack([stem_r + (cup_r - stem_r) * np.sin(phi), z0 + cup_h * (1 - np.cos(phi))], 1)
    inner = np.stack([(cup_r - wall) * np.sin(phi[1:]), z0 + wall + (cup_h - wall) * (1 - np.cos(phi[1:]))], 1)
    profile = np.concatenate([[[0, 0], [base_r, 0], [base_r, base_t], [stem_r, base_t + 0.004]], outer,
                              inner[::-1], [[0, z0 + wall]]])
    return _revolve_profile(profile), {"cup_radius": cup_r, "height": z0 + cup_h}


@shape("spray_can")
def spray_can(rng):
    r, h = _u(rng, 0.022, 0.03), _u(rng, 0.12, 0.17)
    cap_r, cap_h = r * _u(rng, 0.85, 0.95), _u(rng, 0.025, 0.04)
    noz_r = 0.006
    profile = [[0, 0], [r, 0], [r, h], [r * 0.6, h + 0.01], [cap_r, h + 0.01], [cap_r, h + 0.01 + cap_h],
               [noz_r, h + 0.01 + cap_h], [noz_r, h + 0.02 + cap_h], [0, h + 0.02 + cap_h]]
    return _revolve_profile(np.array(profile)), {"radius": r, "height": h + 0.02 + cap_h}


@shape("tube")
def tube(rng):
    r, wall, h = _u(rng, 0.015, 0.03), _u(rng, 0.003, 0.005), _u(rng, 0.08, 0.15)
    return _revolve_profile(np.array([[r - wall, 0], [r, 0], [r, h], [r - wall, h]])), \
        {"outer_radius": r, "wall": wall, "height": h}


@shape("toilet_roll")
def toilet_roll(rng):
    r, hole, h = _u(rng, 0.045, 0.055), _u(rng, 0.02, 0.024), _u(rng, 0.09, 0.11)
    return _revolve_profile(np.array([[hole, 0], [r, 0], [r, h], [hole, h]])), \
        {"outer_radius": r, "inner_radius": hole, "height": h}


@shape("mug")
def mug(rng):
    dims = MugDimensions.sample(rng)
    return build_mug(dims), {"outer_radius": dims.outer_radius, "height": dims.height}


@shape("bowl")
def bowl(rng):
    dims = BowlDimensions.sample(rng)
    return build_bowl(dims), {"outer_radius": dims.outer_radius, "height": dims.height}


# --------------------------------------------------------------------------------------------------
# clutter33: primitives and prisms


@shape("box")
def box(rng):
    sx, sy, sz = _u(rng, 0.03, 0.07), _u(rng, 0.06, 0.14), _u(rng, 0.04, 0.12)
    return manifold3d.Manifold.cube((sx, sy, sz)), {"size": [sx, sy, sz]}


@shape("cylinder")
def cylinder(rng):
    r, h = _u(rng, 0.012, 0.025), _u(rng, 0.10, 0.18)
    return manifold3d.Manifold.cylinder(h, r, r, REVOLVE_SEGMENTS), {"radius": r, "height": h}


@shape("cone")
def cone(rng):
    r, h = _u(rng, 0.025, 0.035), _u(rng, 0.09, 0.14)  # slope <= 21 deg: inside the friction cone
    return manifold3d.Manifold.cylinder(h, r, 0.0, REVOLVE_SEGMENTS), {"radius": r, "height": h}


@shape("frustum")
def frustum(rng):
    r0, r1, h = _u(rng, 0.03, 0.04), _u(rng, 0.012, 0.025), _u(rng, 0.05, 0.09)
    return manifold3d.Manifold.cylinder(h, r0, r1, REVOLVE_SEGMENTS), {"bottom_radius": r0, "top_radius": r1,
                                                                      "height": h}


@shape("sphere")
def sphere(rng):
    r = _u(rng, 0.025, 0.038)
    return _sphere(r, segments=40), {"radius": r}


@shape("egg")
def egg(rng):
    a, b = _u(rng, 0.03, 0.04), _u(rng, 0.02, 0.027)
    return _sphere(1.0, segments=40).scale((a, b, b)), {"semi_axes": [a, b, b]}


@shape("apple")
def apple(rng):
    r, squash = _u(rng, 0.032, 0.04), _u(rng, 0.82, 0.95)
    body = _sphere(1.0, segments=40).scale((r, r, r * squash)).translate((0, 0, r * squash))
    stem = manifold3d.Manifold.cylinder(0.018, 0.003, 0.002, 12).translate((0, 0, 2 * r * squash - 0.004))
    return body + stem, {"radius": r, "height": 2 * r * squash + 0.014}


@shape("pear")
def pear(rng):
    r1, r2, h = _u(rng, 0.028, 0.036), _u(rng, 0.016, 0.022), _u(rng, 0.08, 0.11)
    z = np.linspace(0.0, h, 18)
    t = z / h
    # two bulbs blended: a wide one low, a narrow one high, rounded at both ends
    r = np.maximum(r1 * np.sqrt(np.clip(1 - ((t - 0.33) / 0.36) ** 2, 0, 1)),
                   r2 * np.sqrt(np.clip(1 - ((t - 0.72) / 0.29) ** 2, 0, 1)))
    r[0], r[-1] = r1 * 0.35, 0.004  # flat spot to stand on; small top
    return _revolve_profile(_smooth_profile(z, np.maximum(r, 0.004))), {"radius": r1, "height": h}


@shape("ring")
def ring(rng):
    major, minor = _u(rng, 0.03, 0.045), _u(rng, 0.006, 0.01)
    return _torus(major, minor), {"major_radius": major, "minor_radius": minor}


@shape("donut")
def donut(rng):
    major, minor = _u(rng, 0.026, 0.034), _u(rng, 0.012, 0.017)
    return _torus(major, minor), {"major_radius": major, "minor_radius": minor}


@shape("capsule")
def capsule(rng):
    r, length = _u(rng, 0.015, 0.028), _u(rng, 0.08, 0.15)
    half = length / 2 - r
    body = manifold3d.Manifold.batch_hull([_sphere(r, (-half, 0, 0)), _sphere(r, (half, 0, 0))])
    return body, {"radius": r, "length": length}


@shape("banana")
def banana(rng):
    bend, angle, r = _u(rng, 0.08, 0.12), np.deg2rad(_u(rng, 70, 110)), _u(rng, 0.014, 0.019)
    phi = np.linspace(-angle / 2, angle / 2, 9)
    radii = r * (0.55 + 0.45 * np.sin(np.linspace(0, np.pi, 9)))  # thinner at the tips
    centers = np.stack([bend * np.sin(phi), bend * np.cos(phi), np.zeros_like(phi)], 1)
    parts = [manifold3d.Manifold.batch_hull([_sphere(radii[i], centers[i], 20), _sphere(radii[i + 1], centers[i + 1], 20)])
             for i in range(len(phi) - 1)]
    return _union(parts), {"bend_radius": bend, "angle_deg": float(np.rad2deg(angle)), "radius": r}


@shape("pyramid")
def pyramid(rng):
    r, h = _u(rng, 0.03, 0.045), _u(rng, 0.07, 0.10)  # r: centre to corner; steep faces (h > 1.5 r) to grasp
    return manifold3d.Manifold.cylinder(h, r, 0.0, 4), {"corner_radius": r, "height": h}


@shape("tri_prism")
def tri_prism(rng):
    # Lying on a side face: the two triangular ends are parallel, 4-7 cm apart (a standing triangular
    # prism has no antipodal pair the gripper can reach).
    side, length = _u(rng, 0.04, 0.06), _u(rng, 0.04, 0.07)
    tri = [[0, 0], [side, 0], [side / 2, side * np.sqrt(3) / 2]]
    return _prism(tri, length).rotate((90.0, 0.0, 0.0)), {"side": side, "length": length}


@shape("hex_prism")
def hex_prism(rng):
    r, h = _u(rng, 0.022, 0.035), _u(rng, 0.05, 0.12)
    return manifold3d.Manifold.cylinder(h, r, r, 6), {"corner_radius": r, "height": h}


@shape("wedge")
def wedge(rng):
    length, height, width = _u(rng, 0.05, 0.09), _u(rng, 0.03, 0.06), _u(rng, 0.04, 0.07)
    # right triangle in the x-z plane, extruded along y
    tri = _prism([[0, 0], [length, 0], [0, height]], width).rotate((90.0, 0.0, 0.0))
    return tri, {"length": length, "height": height, "width": width}


@shape("l_bracket")
def l_bracket(rng):
    a, b, t, w = _u(rng, 0.05, 0.08), _u(rng, 0.04, 0.07), _u(rng, 0.008, 0.014), _u(rng, 0.03, 0.05)
    profile = [[0, 0], [a, 0], [a, t], [t, t], [t, b], [0, b]]
    return _prism(profile, w).rotate((90.0, 0.0, 0.0)), {"base": a, "height": b, "thickness": t, "width": w}


@shape("star_prism")
def star_prism(rng):
    r, ratio, h = _u(rng, 0.03, 0.042), _u(rng, 0.4, 0.55), _u(rng, 0.02, 0.05)
    k = np.arange(10)
    radius = np.where(k % 2 == 0, r, r * ratio)
    poly = np.stack([radius * np.cos(np.pi * k / 5 + np.pi / 2), radius * np.sin(np.pi * k / 5 + np.pi / 2)], 1)
    return _prism(poly, h), {"outer_radius": r, "height": h}


@shape("cross_prism")
def cross_prism(rng):
    arm, half_w, h = _u(rng, 0.03, 0.04), _u(rng, 0.008, 0.013), _u(rng, 0.03, 0.06)
    a, w = arm, half_w
    poly = [[w, -a], [w, -w], [a, -w], [a, w], [w, w], [w, a], [-w, a], [-w, w], [-a, w], [-a, -w], [-w, -w], [-w, -a]]
    return _prism(poly, h), {"arm": arm, "half_width": half_w, "height": h}


@shape("tetra_pak")
def tetra_pak(rng):
    sx, sy, h, gable = _u(rng, 0.05, 0.07), _u(rng, 0.05, 0.07), _u(rng, 0.09, 0.14), _u(rng, 0.015, 0.025)
    fin = 0.004
    profile = [[-sx / 2, 0], [sx / 2, 0], [sx / 2, h], [fin / 2, h + gable], [fin / 2, h + gable + 0.008],
               [-fin / 2, h + gable + 0.008], [-fin / 2, h + gable], [-sx / 2, h]]
    return _prism(profile, sy).rotate((90.0, 0.0, 0.0)), {"size": [sx, sy, h + gable + 0.008]}


@shape("dumbbell")
def dumbbell(rng):
    plate_r, plate_w = _u(rng, 0.022, 0.032), _u(rng, 0.015, 0.025)
    bar_r, bar_l = _u(rng, 0.008, 0.012), _u(rng, 0.06, 0.10)
    total = bar_l + 2 * plate_w
    bar = manifold3d.Manifold.cylinder(total, bar_r, bar_r, 24)
    plates = [manifold3d.Manifold.cylinder(plate_w, plate_r, plate_r, 32).translate((0, 0, z))
              for z in (0.0, total - plate_w)]
    return _union([bar] + plates).rotate((0.0, 90.0, 0.0)), {"plate_radius": plate_r, "length": total}


@shape("hammer")
def hammer(rng):
    handle_l, handle_r = _u(rng, 0.14, 0.19), _u(rng, 0.01, 0.014)
    head_l, head_s = _u(rng, 0.07, 0.10), _u(rng, 0.022, 0.03)
    handle = manifold3d.Manifold.cylinder(handle_l, handle_r, handle_r, 24).rotate((0.0, 90.0, 0.0))
    handle = handle.translate((0.0, 0.0, head_s / 2))
    head = manifold3d.Manifold.cube((head_s, head_l, head_s), True).translate((handle_l - head_s / 2, 0, head_s / 2))
    return handle + head, {"handle_length": handle_l, "head_length": head_l}


@shape("torus_knob")
def torus_knob(rng):
    """A door-knob like solid: a disc base, a narrow neck and a ball on top."""
    base_r, base_h = _u(rng, 0.025, 0.035), _u(rng, 0.008, 0.012)
    neck_r, neck_h, ball_r = _u(rng, 0.007, 0.011), _u(rng, 0.02, 0.035), _u(rng, 0.018, 0.026)
    base = manifold3d.Manifold.cylinder(base_h, base_r, base_r, REVOLVE_SEGMENTS)
    neck = manifold3d.Manifold.cylinder(neck_h + 0.004, neck_r, neck_r, 24).translate((0, 0, base_h - 0.002))
    ball = _sphere(ball_r, (0, 0, base_h + neck_h + ball_r * 0.8), 32)
    return _union([base, neck, ball]), {"base_radius": base_r, "ball_radius": ball_r}


CLUTTER33 = ("can", "box", "jar", "cup", "mug", "bowl", "bottle", "cone", "sphere", "ring", "cylinder", "capsule",
             "pyramid", "wedge", "hex_prism", "tube", "banana", "goblet", "vase", "bucket", "dumbbell", "hammer",
             "l_bracket", "star_prism", "cross_prism", "tri_prism", "egg", "apple", "pear", "donut", "tetra_pak",
             "toilet_roll", "spray_can")
assert len(CLUTTER33) == 33 and len(set(CLUTTER33)) == 33


# --------------------------------------------------------------------------------------------------
# object frame and registration


def to_object_frame(solid: manifold3d.Manifold) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box centred on the z axis, bottom exactly at z = 0; canonical float32/int32 arrays."""
    if solid.status() != manifold3d.Error.NoError or solid.is_empty():
        raise RuntimeError(f"procedural solid failed: {solid.status()}")
    lo_x, lo_y, lo_z, hi_x, hi_y, _ = solid.bounding_box()
    solid = solid.translate((-(lo_x + hi_x) / 2.0, -(lo_y + hi_y) / 2.0, -lo_z))
    vertices, faces = _canonical_arrays(solid)
    vertices = vertices.copy()
    vertices[:, 2] -= vertices[:, 2].min()  # exact zero after the float32 cast
    vertices.flags.writeable = False
    return vertices, faces


@functools.lru_cache(maxsize=4096)
def shape_arrays(name: str, instance_id: str) -> tuple[np.ndarray, np.ndarray]:
    solid, _ = SHAPES[name](instance_rng(instance_id))
    if name in ("mug", "bowl"):  # already in the object frame (the mug's axis is the body's, not the bbox's)
        return _canonical_arrays(solid)
    return to_object_frame(solid)


def shape_dimensions(name: str, instance_id: str) -> dict:
    return SHAPES[name](instance_rng(instance_id))[1]


def _factory(name: str):
    def factory(options: dict) -> ObjectClass:
        if options:
            raise ValueError(f"corpus.classes: class {name!r} takes no options, got {sorted(options)}")
        return ObjectClass(name=name, arrays=functools.partial(shape_arrays, name),
                           dimensions=functools.partial(shape_dimensions, name), max_instances=None)
    return factory


for _name in SHAPES:
    if _name not in ("mug", "bowl"):  # those two are registered by procedural.py with identical meshes
        register_object_class(_name, _factory(_name))
