"""teacher.hand_masks: object pixels where the fitted hand is seen become hand."""

from __future__ import annotations

import numpy as np
import pytest

from demograsp.camera import CameraIntrinsics
from teacher.hand_masks import HandMaskConfig, relabel_by_fitted_hand

K = CameraIntrinsics(width=80, height=60, fx=80.0, fy=80.0, cx=40.0, cy=30.0)


@pytest.fixture
def scene():
    """An object wall 0.5 m away filling the view, all called object, and a 'finger' (a box 4 cm
    wide, 1 cm thick) on it, its front at 0.48 m. Frame 0 measures the finger where it is; in
    frame 1 the camera has moved 3 cm to the side (the finger is seen 4.8 px over); frame 2 was
    lost by the tracking.
    """
    import trimesh

    finger = trimesh.creation.box(extents=(0.04, 0.015, 0.02))
    finger.apply_translation((0.0, 0.0, 0.49))  # model frame = camera frame of frame 0
    T1 = np.eye(4)
    T1[0, 3] = 0.03  # model to camera of frame 1: the scene is seen 3 cm to the right
    poses = np.stack([np.eye(4), T1, np.eye(4)])
    depth = np.full((3, K.height, K.width), 500, np.uint16)
    labels = np.full((3, K.height, K.width), 2, np.uint8)
    u = np.arange(K.width)
    for t, shift in ((0, 0.0), (1, 0.03), (2, 0.0)):
        x = (u + 0.5 - K.cx) / K.fx * 0.48  # where each column's ray meets the finger's front
        columns = np.abs(x - shift) < 0.02
        rows = np.abs((np.arange(K.height) + 0.5 - K.cy) / K.fy * 0.48) < 0.0075
        depth[t][np.ix_(rows, columns)] = 480
    return {
        "labels": labels,
        "depth": depth,
        "poses": poses,
        "status": ["first", "tracked", "lost"],
        "mesh": (np.asarray(finger.vertices), np.asarray(finger.faces)),
    }


def test_object_pixels_where_the_fitted_finger_is_measured_become_hand_in_every_tracked_frame(scene):
    s = scene
    out, moved = relabel_by_fitted_hand(s["labels"], s["depth"], K, s["poses"], s["status"], *s["mesh"])
    finger_px = s["depth"] == 480
    for t in (0, 1):  # the finger's pixels, where the camera measured it, are hand; the wall stays object
        assert (out[t][finger_px[t]] == 1).mean() > 0.9
        assert (out[t][~finger_px[t]] == 2).all()
    assert (out[2] == s["labels"][2]).all()  # no pose: untouched
    assert moved == pytest.approx((out == 1).sum() / (s["labels"] == 2).sum())
    assert (s["labels"] == 2).all()  # the input is not changed


def test_a_fitted_finger_where_the_camera_measured_the_object_moves_nothing(scene):
    s = scene
    flat = np.full_like(s["depth"], 500)  # the finger is not there: the wall was measured everywhere
    out, moved = relabel_by_fitted_hand(s["labels"], flat, K, s["poses"], s["status"], *s["mesh"])
    assert moved == 0.0 and (out == s["labels"]).all()
    off, moved = relabel_by_fitted_hand(
        s["labels"], s["depth"], K, s["poses"], s["status"], *s["mesh"], HandMaskConfig(enabled=False)
    )
    assert moved == 0.0 and (off == s["labels"]).all()
    none, moved = relabel_by_fitted_hand(
        s["labels"], s["depth"], K, s["poses"], s["status"], s["mesh"][0], np.zeros((0, 3))
    )
    assert moved == 0.0 and (none == s["labels"]).all()
