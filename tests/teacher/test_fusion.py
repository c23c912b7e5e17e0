"""The fusion's label consensus: a hand part the segmenter called object in a few frames is voted out."""

from __future__ import annotations

import numpy as np

from demograsp.camera import CameraIntrinsics
from teacher.fusion import MASK_HAND, MASK_OBJECT, FusionConfig, Track, _integrate, _new_volume, object_consensus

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


def _turning(t: float, centre: np.ndarray) -> np.ndarray:
    """T_camera_model of a steady turn (3 deg per frame about a tilted axis through the moving ``centre``)."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(np.radians(3.0 * t) * np.array([0.3, 1.0, 0.2]) / np.linalg.norm([0.3, 1.0, 0.2]))
    T = np.eye(4)
    T[:3, :3] = R.as_matrix()
    where = np.array([0.02, -0.01, 0.5]) + t * np.array([0.001, 0.0, -0.0005])  # the centre, camera frame
    T[:3, 3] = where - T[:3, :3] @ centre
    return T


def test_the_prediction_carries_a_steady_turn_across_a_gap():
    from teacher.fusion import _predict

    centre = np.array([0.01, 0.03, -0.02])  # the model's centre, model frame
    poses = np.stack([_turning(t, centre) for t in range(40)])
    good = [0, 1, 2, 3, 5, 6]  # frame 4 lost, then a gap of 20 frames (a 60-degree turn)
    for window in (1, 8):
        predicted = _predict(poses, good, 26, centre, window)
        assert np.allclose(predicted, poses[26], atol=1e-9)
    # the velocity over a window of frames, not the last two: the last pose 1 degree off puts the
    # prediction 20 frames later 21 degrees off with a velocity over one frame, 4.3 over six
    noisy = poses.copy()
    noisy[6, :3, :3] = _turning(-1 / 3, np.zeros(3))[:3, :3] @ poses[6, :3, :3]
    noisy[6, :3, 3] = poses[6, :3, :3] @ centre + poses[6, :3, 3] - noisy[6, :3, :3] @ centre

    def off_deg(window):
        R = _predict(noisy, good, 26, centre, window)[:3, :3] @ poses[26, :3, :3].T
        return np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))

    assert off_deg(1) > 15.0
    assert off_deg(8) < 5.0


def test_small_scraps_apart_from_the_object_are_dropped_and_its_pieces_kept():
    from teacher.fusion import main_surface

    rng = np.random.default_rng(0)

    def patch(centre, count, size=0.04):  # a dense square of surface, 3 mm spacing or less
        side = int(np.ceil(np.sqrt(count)))
        u, v = np.meshgrid(np.linspace(0, size, side), np.linspace(0, size, side))
        return (np.stack([u.ravel(), v.ravel(), np.zeros(side * side)], axis=1) + centre)[:count]

    body = patch(np.zeros(3), 400)  # the object, 2 mm spacing
    handle = patch(np.array([0.0, 0.08, 0.0]), 100, 0.02)  # a piece of it the fusion left apart: a quarter
    scrap = patch(np.array([0.3, 0.0, 0.1]), 12, 0.01)  # a bit of wall, fused
    near_scrap = patch(np.array([0.045, 0.0, 0.0]), 6, 0.004)  # 5 mm from the body: joined to it
    apart = patch(np.array([0.0, -0.035, 0.0]), 4, 0.003)  # 35 mm from it: small, but near (past a finger)
    points = np.concatenate([body, handle, scrap, near_scrap, apart])
    keep = main_surface(points, FusionConfig())
    assert keep[:500].all() and not keep[500:512].any() and keep[512:].all()
    assert not main_surface(points, FusionConfig(stray_far_m=0.02))[-4:].any()
    order = rng.permutation(len(points))
    assert (main_surface(points[order], FusionConfig()) == keep[order]).all()  # the order does not matter
    assert main_surface(points, FusionConfig(stray_min_share=0.0)).all()
    assert main_surface(np.zeros((0, 3)), FusionConfig()).shape == (0,)


def test_frames_the_segmenter_calls_all_hand_are_tracked_by_the_hand_and_not_fused(demo_dir):
    """A mug hidden behind the hand (or all of it called hand) for a stretch of the turn: those
    frames are tracked by the hand that holds it, into the tracking volume only, so the turn
    goes on; without them tracking must re-find the object after the gap, or loses it.
    """
    from demograsp.demo_folder import read_demo_folder
    from teacher.fusion import track_and_fuse

    demo = read_demo_folder(demo_dir)
    n = demo.frame_count
    color = np.stack([demo.color(t) for t in range(n)])
    depth_mm = np.stack([np.round(demo.depth_m(t) * 1000).astype(np.uint16) for t in range(n)])
    labels = np.stack([demo.gt_mask(t) for t in range(n)])
    hidden = range(15, 30)  # a quarter of the turn: every object pixel called hand
    for t in hidden:
        labels[t][labels[t] == MASK_OBJECT] = MASK_HAND
    fusion = track_and_fuse(color, depth_mm, labels, demo.intrinsics, FusionConfig())
    track = fusion.track
    assert [track.status[t] for t in hidden] == ["hand"] * len(hidden)
    assert not track.used[list(hidden)].any()  # not fused: their labels say nothing of the object
    assert track.used[[t for t in range(n) if t not in hidden]].all()
    _, gt = demo.gt()
    T_co = gt["T_camera_object"]
    for t in (*hidden, n - 1):  # within 1 cm of the true pose at the object's centre
        T_true = T_co[t] @ np.linalg.inv(T_co[track.first])  # T_camera_model
        centre = T_co[track.first][:3, 3]
        off = track.T_camera_model[t][:3, :3] @ centre + track.T_camera_model[t][:3, 3]
        assert np.linalg.norm(off - (T_true[:3, :3] @ centre + T_true[:3, 3])) < 0.01, t
    # the turn counts the frames tracked by the hand too (the gap is not cut short)
    from teacher.fusion import _rotation_deg

    true_turn = sum(_rotation_deg(T_co[b] @ np.linalg.inv(T_co[a])) for a, b in zip(range(n - 1), range(1, n)))
    assert abs(track.turned_deg - true_turn) < 0.1 * true_turn
    off = FusionConfig(min_hand_pixels=10**9)  # hand tracking off: those frames are skipped
    skipped = track_and_fuse(color, depth_mm, labels, demo.intrinsics, off).track
    assert [skipped.status[t] for t in hidden] == ["skipped"] * len(hidden)


def test_a_frame_with_nothing_of_a_kind_integrates_nothing_and_does_not_fail():
    """A fused frame may hold no hand pixels (or none of the object) once the masks are final:
    Open3D aborts on a depth that touches no block; the volume must just stay as it was."""
    import open3d as o3d

    config = FusionConfig()
    volume = _new_volume(config)
    K = o3d.core.Tensor(np.array([[100.0, 0, 32], [0, 100.0, 24], [0, 0, 1]]), o3d.core.float64)
    colour = np.zeros((48, 64, 3), np.uint8)
    _integrate(volume, np.zeros((48, 64), np.uint16), colour, K, np.eye(4), config)
    far = np.full((48, 64), int(1000 * config.depth_max_m) + 500, np.uint16)  # all beyond the range
    _integrate(volume, far, colour, K, np.eye(4), config)
    one = np.zeros((48, 64), np.uint16)
    one[10, 10] = 554  # a single reading (a banana's fused frame had one hand pixel left)
    _integrate(volume, one, colour, K, np.array([[1.0, 0, 0, 0.4], [0, 1, 0, 0], [0, 0, 1, 0.8], [0, 0, 0, 1]]), config)
    assert volume.hashmap().size() == 0
    near = np.full((48, 64), 500, np.uint16)
    _integrate(volume, near, colour, K, np.eye(4), config)
    assert volume.hashmap().size() > 0


def test_a_frame_that_jumps_far_from_the_steady_turn_is_not_tracked(demo_dir):
    """A frame three frames (18 degrees) ahead of its place in the turn: ICP from the frame before
    follows it, but so far from the steady turn a registration is not believed from tracking
    (``track_max_deg``) and the frame goes to re-localisation or is lost.
    """
    from demograsp.demo_folder import read_demo_folder
    from teacher.fusion import track_and_fuse

    demo = read_demo_folder(demo_dir)
    n = demo.frame_count
    color = np.stack([demo.color(t) for t in range(n)])
    depth_mm = np.stack([np.round(demo.depth_m(t) * 1000).astype(np.uint16) for t in range(n)])
    labels = np.stack([demo.gt_mask(t) for t in range(n)])
    k = 20
    for a in (color, depth_mm, labels):
        a[k] = a[k + 3]
    believed = track_and_fuse(color, depth_mm, labels, demo.intrinsics, FusionConfig(track_max_deg=90.0)).track
    assert believed.status[k] == "tracked"  # ICP does follow the jump
    track = track_and_fuse(color, depth_mm, labels, demo.intrinsics, FusionConfig()).track
    assert track.status[k] in ("relocalised", "lost")
    assert track.status[k - 1] == "tracked" and track.status[k + 1] == "tracked"


def test_loop_edges_that_turn_the_tracked_pose_too_far_are_left_out(demo_dir):
    from demograsp.demo_folder import read_demo_folder
    from teacher.fusion import track_and_fuse

    demo = read_demo_folder(demo_dir)
    n = demo.frame_count
    color = np.stack([demo.color(t) for t in range(n)])
    depth_mm = np.stack([np.round(demo.depth_m(t) * 1000).astype(np.uint16) for t in range(n)])
    labels = np.stack([demo.gt_mask(t) for t in range(n)])
    closed = track_and_fuse(color, depth_mm, labels, demo.intrinsics, FusionConfig()).track
    assert closed.loop_edges > 0  # a whole turn: the last frames register to the first
    strict = FusionConfig(loop_max_correction_deg=1e-4)  # no registration corrects the drift so little
    assert track_and_fuse(color, depth_mm, labels, demo.intrinsics, strict).track.loop_edges == 0


def test_frames_a_few_degrees_off_are_drawn_back_onto_the_surface_the_others_agree_on(demo_dir):
    """A short stretch of the turn tracked 3 degrees off (as after a few frames tracked by the hand
    alone): registering the frames again to the surface fused from all of them (``_refine``)
    brings it well on the way back, keeps the first frame as the model frame; with no rounds
    nothing moves.
    """
    import open3d as o3d

    from demograsp.demo_folder import read_demo_folder
    from teacher.fusion import _Frame, _refine, _rotation_deg

    demo = read_demo_folder(demo_dir)
    n = demo.frame_count
    _, gt = demo.gt()
    T_co = gt["T_camera_object"]
    config = FusionConfig()
    frames = []
    for t in range(n):
        depth_mm = np.round(demo.depth_m(t) * 1000).astype(np.uint16)
        frames.append(_Frame(demo.color(t), depth_mm, demo.gt_mask(t), demo.intrinsics, config))
    truth = np.stack([T_co[t] @ np.linalg.inv(T_co[0]) for t in range(n)])  # T_camera_model
    off = np.eye(4)
    angle = np.radians(3.0)
    off[:3, :3] = [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    centre = T_co[0][:3, 3]  # turned about the object's centre, in the model frame
    off[:3, 3] = centre - off[:3, :3] @ centre
    drifted = list(range(20, 27))
    rest = [t for t in range(n) if t not in drifted]
    poses = truth.copy()
    for t in drifted:
        poses[t] = truth[t] @ off

    def errors(P):
        return np.array([_rotation_deg(P[t] @ np.linalg.inv(truth[t])) for t in range(n)])

    K = o3d.core.Tensor(demo.intrinsics.matrix(), o3d.core.float64)
    still = Track(poses.copy(), ["first"] + ["tracked"] * (n - 1), np.ones(n), np.zeros(n))
    _refine(still, frames, K, FusionConfig(refine_rounds=0))
    np.testing.assert_array_equal(still.T_camera_model, poses)
    track = Track(poses.copy(), ["first"] + ["tracked"] * (n - 1), np.ones(n), np.zeros(n))
    _refine(track, frames, K, config)
    before, after = errors(poses), errors(track.T_camera_model)
    assert before[drifted].min() > 2.9
    assert np.median(after[drifted]) < 2.0, after[drifted]  # about halfway back in two rounds here
    # the others move a little with it (on this half-resolution mug, about 1 degree: a nearly round
    # surface lets each registration slide), never as far as the stretch was off
    assert after.max() < 0.8 * before.max() and np.median(after[rest]) < 1.5, after
    np.testing.assert_allclose(track.T_camera_model[0], np.eye(4), atol=1e-9)


def test_a_frame_whose_hand_is_nowhere_near_the_object_is_skipped_not_a_crash(demo_dir):
    """A frame tracked by the hand keeps only the hand near where the object should be; when the
    crop leaves (nearly) nothing, the frame is skipped (it used to raise from an empty point set)."""
    from demograsp.demo_folder import read_demo_folder
    from teacher.fusion import track_and_fuse

    demo = read_demo_folder(demo_dir)
    n = demo.frame_count
    color = np.stack([demo.color(t) for t in range(n)])
    depth_mm = np.stack([np.round(demo.depth_m(t) * 1000).astype(np.uint16) for t in range(n)])
    labels = np.stack([demo.gt_mask(t) for t in range(n)])
    hidden = range(15, 20)
    for t in hidden:  # the object called hand, and every hand pixel measured 60 cm farther away
        labels[t][labels[t] == MASK_OBJECT] = MASK_HAND
        hand = (labels[t] == MASK_HAND) & (depth_mm[t] > 0)
        depth_mm[t][hand] += 600
    track = track_and_fuse(color, depth_mm, labels, demo.intrinsics, FusionConfig()).track
    assert [track.status[t] for t in hidden] == ["skipped"] * len(hidden)
    assert track.used[list(range(0, 15))].all()


def test_a_stretch_the_tracking_drew_back_in_a_few_frames_is_drawn_back_whole_by_the_loop(demo_dir):
    """Frames 15-44 tracked 2.5 degrees off, and the tracking drew frame 45 back onto the truth in
    one step (as frame-to-model tracking does where surface fused before comes into view again):
    the tracked relative poses 14 -> 15 and 44 -> 45 then hold the error, and a pose graph of
    them, consistent around the loop, leaves the stretch where it was. With the frames' own
    registrations as the graph's edges (``pair_odometry``, the pairs a few frames apart) the
    stretch comes back with the frames after it.
    """
    from demograsp.demo_folder import read_demo_folder
    from teacher.fusion import _close_loop, _Frame, _rotation_deg

    demo = read_demo_folder(demo_dir)
    n = demo.frame_count
    _, gt = demo.gt()
    T_co = gt["T_camera_object"]
    config = FusionConfig()
    frames = [
        _Frame(
            demo.color(t), np.round(demo.depth_m(t) * 1000).astype(np.uint16), demo.gt_mask(t), demo.intrinsics, config
        )
        for t in range(n)
    ]
    truth = np.stack([T_co[t] @ np.linalg.inv(T_co[0]) for t in range(n)])  # T_camera_model
    angle = np.radians(2.5)
    off = np.eye(4)
    off[:3, :3] = [[1, 0, 0], [0, np.cos(angle), -np.sin(angle)], [0, np.sin(angle), np.cos(angle)]]
    centre = T_co[0][:3, 3]
    off[:3, 3] = centre - off[:3, :3] @ centre
    drifted = list(range(15, 45))
    poses = truth.copy()
    for t in drifted:
        poses[t] = truth[t] @ off

    def closed(cfg):
        track = Track(poses.copy(), ["first"] + ["tracked"] * (n - 1), np.ones(n), np.zeros(n))
        track.loop_edges = _close_loop(track, frames, cfg)
        assert track.loop_edges > 0
        return np.array([_rotation_deg(track.T_camera_model[t] @ np.linalg.inv(truth[t])) for t in range(n)])

    tracked_edges = closed(FusionConfig(pair_odometry=False, pair_key_steps=()))
    own_edges = closed(config)
    assert np.median(tracked_edges[drifted]) > 2.2, tracked_edges  # consistent around the loop: kept
    # back to the pairwise registrations' own noise on this half-resolution mug (about 0.8 degrees
    # median, whatever the stretch's drift was)
    assert np.median(own_edges[drifted]) < 0.5 * np.median(tracked_edges[drifted]), own_edges
    assert own_edges.max() < 2.0, own_edges
