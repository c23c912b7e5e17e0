"""The paper's hand-to-HSR mapping, computed by hand on a simple hand."""

from __future__ import annotations

import numpy as np
import pytest

from demograsp.errors import InputError
from demograsp.hsr.gripper import palm_to_pad_depth
from demograsp.hsr.hand_mapping import INDEX_TIP, THUMB_TIP, WRIST, hsr_grasp_from_keypoints
from demograsp.hsr.kinematics import MAX_OPENING_M


def _hand(thumb, index, wrist):
    k = np.zeros((21, 3))
    k[:] = wrist
    k[THUMB_TIP], k[INDEX_TIP], k[WRIST] = thumb, index, wrist
    return k


def test_grasp_point_axes_depth_and_opening():
    # Wrist 0.1 m behind the pinch along +x; thumb and index 6 cm apart along y.
    k = _hand(thumb=[0.1, -0.03, 0.0], index=[0.1, 0.03, 0.0], wrist=[0.0, 0.0, 0.0])
    g = hsr_grasp_from_keypoints(k, width_m=0.05)
    assert np.allclose(g.grasp_point, [0.1, 0.0, 0.0])
    assert np.allclose(g.approach, [1, 0, 0])  # z: wrist -> grasp point
    T = g.T_F_palm
    assert np.allclose(T[:3, 2], [1, 0, 0])
    assert np.allclose(np.abs(T[:3, 1]), [0, 1, 0])  # y: the closing direction, along thumb -> index
    assert np.allclose(np.abs(T[:3, 0]), [0, 0, 1])  # x: across the plane of z and v_grip
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)
    assert np.allclose(T[:3, 3], [0.1 - palm_to_pad_depth(0.05), 0, 0])  # palm behind the pads
    assert g.opening_m == pytest.approx(0.06 + 0.03)


def test_opening_capped_at_the_gripper_range():
    k = _hand(thumb=[0.1, -0.08, 0.0], index=[0.1, 0.08, 0.0], wrist=[0.0, 0.0, 0.0])
    assert hsr_grasp_from_keypoints(k).opening_m == MAX_OPENING_M


@pytest.mark.parametrize(
    "thumb, index, wrist, match",
    [
        ([0.1, 0, 0], [0.1, 0, 0], [0, 0, 0], "coincide"),
        ([0.2, 0, 0], [0.1, 0, 0], [0, 0, 0], "points along the approach"),
    ],
)
def test_degenerate_hands_are_refused(thumb, index, wrist, match):
    with pytest.raises(InputError, match=match):
        hsr_grasp_from_keypoints(_hand(thumb, index, wrist))
    with pytest.raises(InputError, match="21 finite"):
        hsr_grasp_from_keypoints(np.zeros((20, 3)))
