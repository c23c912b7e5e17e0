"""The fusion's label consensus: a hand part the segmenter called object in a few frames is voted out."""

from __future__ import annotations

import numpy as np

from demograsp.camera import CameraIntrinsics
from teacher.fusion import MASK_HAND, MASK_OBJECT, FusionConfig, Track, object_consensus

K = CameraIntrinsics.from_fov(64, 48, 58.0)


def _pixel_point(u: int, v: int, z: float) -> np.ndarray:
    return np.array([(u + 0.5 - K.cx) / K.fx * z, (v + 0.5 - K.cy) / K.fy * z, z])


def test_points_most_frames_call_hand_are_dropped_and_unseen_ones_kept():
    frames = 10
    depth_mm = np.full((frames, 48, 64), 500, np.uint16)  # a wall at 0.5 m, seen by a still camera
    labels = np.full((frames, 48, 64), MASK_OBJECT, np.uint8)
    labels[:, :, 32:] = MASK_HAND  # the right half is the hand ...
    labels[:2, :, 32:] = MASK_OBJECT  # ... which the segmenter called object in two frames
    depth_mm[:, 40:, :] = 300  # the bottom rows: something nearer hides the wall
    track = Track(np.tile(np.eye(4), (frames, 1, 1)), ["tracked"] * frames, np.ones(frames), np.zeros(frames))
    points = np.array(
        [
            _pixel_point(10, 10, 0.5),  # object in every frame
            _pixel_point(50, 10, 0.5),  # hand in 8 of 10 frames
            _pixel_point(10, 44, 0.5),  # behind the nearer thing: no frame sees it
            _pixel_point(50, 10, 0.4),  # in front of the wall: no frame's depth agrees
        ]
    )
    keep = object_consensus(points, labels, depth_mm, K, track, FusionConfig())
    assert keep.tolist() == [True, False, True, True]
    lost = Track(track.T_camera_model, ["lost"] * frames, track.fitness, track.rmse_m)
    assert object_consensus(points, labels, depth_mm, K, lost, FusionConfig()).all()  # no frames, no votes
