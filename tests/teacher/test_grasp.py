"""The object frame convention and the kind of a taught grasp."""

from __future__ import annotations

import numpy as np
import pytest

from demograsp.errors import InputError
from teacher.grasp import object_frame, taught_grasp


def _box_points(size=(0.16, 0.06, 0.1), n=4000, seed=0):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-0.5, 0.5, (n, 3)) * size
    face = rng.integers(0, 3, n)
    p[np.arange(n), face] = np.sign(p[np.arange(n), face]) * np.array(size)[face] / 2
    return p


def test_object_frame_is_upright_longest_axis_first_bottom_centre():
    # A box in camera frame 0 (optical: y down), long side along camera x, 0.5 m away.
    box = _box_points()[:, [0, 2, 1]]  # size along camera (x, y, z) = (0.16, 0.1, 0.06)
    box[:, 2] += 0.5
    T = object_frame(box)
    assert np.allclose(T[:3, 2], [0, -1, 0])  # z = up = the camera's -y
    assert np.allclose(T[:3, 0], [1, 0, 0], atol=1e-3)  # x = longest horizontal extent, towards camera +x
    local = (box - T[:3, 3]) @ T[:3, :3]
    assert local[:, 2].min() == pytest.approx(0.0, abs=1e-9)  # stands on z = 0
    assert np.allclose((local.min(0) + local.max(0))[:2] / 2, 0, atol=1e-9)
    with pytest.raises(InputError, match="too few"):
        object_frame(box[:3])


def _keypoints(approach, centre, spread_axis):
    approach, spread_axis = np.asarray(approach, float), np.asarray(spread_axis, float)
    k = np.tile(centre - 0.1 * approach, (21, 1))
    k[4] = centre - 0.03 * spread_axis  # thumb tip
    k[8] = centre + 0.03 * spread_axis  # index tip
    return k


def test_kind_comes_from_the_approach_and_width_from_the_object():
    box = _box_points((0.06, 0.06, 0.12))
    box[:, 2] += 0.06  # standing on z = 0
    top = taught_grasp(_keypoints([0, 0, -1], np.array([0, 0, 0.1]), [1, 0, 0]), box, [0, 0, -1])
    assert top.kind == "top" and top.approach_down_deg == pytest.approx(0, abs=1e-6)
    assert top.width_m == pytest.approx(0.06, abs=0.004)  # measured on the surface, not the fingers
    side = taught_grasp(_keypoints([1, 0, 0], np.array([0, 0, 0.06]), [0, 1, 0]), box, [1, 0, 0])
    assert side.kind == "side" and side.approach_down_deg == pytest.approx(90, abs=1e-6)
    # A top grasp whose wrist-to-pinch approach is tilted 55 degrees: the palm still faces down.
    tilted = np.array([np.sin(np.radians(55)), 0, -np.cos(np.radians(55))])
    assert taught_grasp(_keypoints(tilted, np.array([0, 0, 0.1]), [0, 1, 0]), box, [0.1, 0, -1]).kind == "top"
