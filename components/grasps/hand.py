"""The open parallel-jaw hand as boxes in the TCP frame, and probe segments through them.

TCP frame: x = c x a, y = c (closing axis), z = a (approach). A box is (lo [3], hi [3]) corners."""
from __future__ import annotations

import numpy as np

from components.grasps.params import GraspParams


def hand_boxes(params: GraspParams) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The open fingers (+c side, -c side) and the palm, as axis-aligned boxes in the TCP frame."""
    half_open = params.opening / 2
    finger_x = params.finger_width / 2
    finger_z = (-params.palm_offset, params.fingertip)
    return {
        "finger_plus": (np.array([-finger_x, half_open, finger_z[0]]),
                        np.array([finger_x, half_open + params.finger_thickness, finger_z[1]])),
        "finger_minus": (np.array([-finger_x, -half_open - params.finger_thickness, finger_z[0]]),
                         np.array([finger_x, -half_open, finger_z[1]])),
        "palm": (np.array([-params.palm_depth / 2, -params.palm_width / 2, -params.palm_offset - params.palm_height]),
                 np.array([params.palm_depth / 2, params.palm_width / 2, -params.palm_offset])),
    }


def box_probe_segments(lo: np.ndarray, hi: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Segments spanning the box along each axis, on a grid (edges included) over the other two axes.

    A surface that crosses the box crosses one of them unless it slips between grid lines (gaps of at
    most `spacing`). Returns (starts [S, 3], ends [S, 3])."""
    extent = hi - lo
    counts = np.maximum(2, np.ceil(extent / spacing - 1e-9).astype(int) + 1)  # grid lines per axis
    grids = [np.linspace(lo[i], hi[i], counts[i]) for i in range(3)]
    starts, ends = [], []
    for axis in range(3):
        others = [i for i in range(3) if i != axis]
        a, b = np.meshgrid(grids[others[0]], grids[others[1]], indexing="ij")
        start = np.empty((a.size, 3))
        start[:, others[0]], start[:, others[1]] = a.ravel(), b.ravel()
        end = start.copy()
        start[:, axis], end[:, axis] = lo[axis], hi[axis]
        starts.append(start)
        ends.append(end)
    return np.concatenate(starts), np.concatenate(ends)


def _hand_box_probes(params: GraspParams):
    """(box name, lo, hi, starts, ends) per hand box, in hand_boxes' order: the one order of the probes."""
    for name, (lo, hi) in hand_boxes(params).items():
        yield (name, lo, hi, *box_probe_segments(lo, hi, params.collision_spacing))


def hand_probe_segments(params: GraspParams) -> tuple[np.ndarray, np.ndarray]:
    """Probe segments through all hand boxes: (starts [S, 3], ends [S, 3]) in the TCP frame."""
    parts = list(_hand_box_probes(params))
    return np.concatenate([p[3] for p in parts]), np.concatenate([p[4] for p in parts])


def hand_probe_screen(params: GraspParams) -> np.ndarray:
    """[S] bool over hand_probe_segments: the probes a colliding hand meets most often, cast first so that the
    rest are cast only for the hands none of them meets (the verdict is the same: any probe). They are each
    finger's segments along the approach axis and the palm's segments on its face toward the fingers: on the
    main job's scenes 12 of 144 probes, meeting 98.5% of the colliding hands (benchmarks/grasp_probe_screen.py)."""
    screen = []
    for name, lo, hi, starts, ends in _hand_box_probes(params):
        if name == "palm":  # across the palm's face toward the fingers (z = its top)
            screen.append((starts[:, 2] == hi[2]) & (ends[:, 2] == hi[2]) & (starts[:, 1] != ends[:, 1]))
        else:  # along the approach axis
            screen.append(starts[:, 2] != ends[:, 2])
    return np.concatenate(screen)
