"""The render check on partly seen records: unseen sides are not held against a pose, what
was seen still must match, and completed surface weighs less than seen surface in ``fit``."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from demograsp.camera import CameraIntrinsics
from grasper.config import GrasperConfig, VerifyConfig
from grasper.models import build_model
from grasper.verify import verify
from library.synthetic import synthetic_record

HALF = 0.05  # a 10 cm cube


def _face(axis: int, sign: float, n: int = 21, half: float = HALF, inset: float = 0.012):
    """A grid of points on one face of the cube (kept ``inset`` from its edges) and their normals."""
    a, b = [k for k in range(3) if k != axis]
    s = np.linspace(-half + inset, half - inset, n)
    grid = np.stack(np.meshgrid(s, s), -1).reshape(-1, 2)
    points = np.zeros((len(grid), 3))
    points[:, axis] = sign * half
    points[:, a], points[:, b] = grid[:, 0], grid[:, 1]
    normals = np.zeros_like(points)
    normals[:, axis] = sign
    return points, normals


def _part(axis: int, sign: float, seen: bool = True, n: int = 21, shift=(0.0, 0.0, 0.0)):
    """One face of the cube as record points: (points, normals, observed)."""
    points, normals = _face(axis, sign, n=n, inset=0.0)
    return points + np.asarray(shift), normals, np.full(len(points), seen)


def _model(parts, provenance: dict | None = None):
    """The grasper's model of a record made of ``parts`` (see :func:`_part`)."""
    points = np.concatenate([p for p, _, _ in parts])
    normals = np.concatenate([n for _, n, _ in parts])
    observed = np.concatenate([o for _, _, o in parts])
    record = synthetic_record("cube")
    geometry = dataclasses.replace(
        record.geometry,
        points_m=points.astype(np.float32),
        normals=normals.astype(np.float32),
        colors=None,
        observed=None if observed.all() else observed,
    )
    record = dataclasses.replace(record, geometry=geometry)
    if provenance is not None:
        record = dataclasses.replace(record, provenance={**(record.provenance or {}), **provenance})
    return build_model(record, "cube", GrasperConfig())


SEEN_FOUR = [(2, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)]  # the top and three sides


def _coverage(model, cluster_faces, with_normals=True):
    parts = [_face(axis, sign) for axis, sign in cluster_faces]
    points = np.concatenate([p for p, _ in parts])
    normals = np.concatenate([n for _, n in parts])
    depth = np.zeros((48, 64), np.float32)  # no readings: fit says nothing, coverage is under test
    k = CameraIntrinsics(64, 48, 50.0, 50.0, 32.0, 24.0)
    T = np.eye(4)
    T[2, 3] = 1.0
    v = verify(depth, k, T, model, points, VerifyConfig(), None, normals if with_normals else None)
    return v.coverage, v.coverage_all


def test_scene_surface_facing_a_side_the_demonstration_never_saw_is_not_held_against_the_pose():
    # the record saw the cube's top and three sides (taught without completion: nothing else is
    # in it); the camera sees the top and the fourth side
    model = _model([_part(*f) for f in SEEN_FOUR], {"completion": {"ran": False}})
    assert model.partial
    coverage, coverage_all = _coverage(model, [(2, 1.0), (0, 1.0)])
    assert coverage_all == pytest.approx(0.5, abs=0.02)  # the +x face is not in the record
    assert coverage == pytest.approx(1.0)  # and it faces a way the record never saw
    assert _coverage(model, [(2, 1.0), (0, 1.0)], with_normals=False)[0] == pytest.approx(coverage_all)


def test_surface_facing_an_unseen_way_is_left_out_only_near_a_completed_record():
    """Completion put a guess of the side the demonstration missed where that side is; surface
    facing the same unseen way 5 cm beyond it is some other object's and counts against the
    pose. A partial record (no completion) has no guess there and leaves it out anywhere."""
    completed = _model([_part(*f) for f in SEEN_FOUR] + [_part(0, 1.0, seen=False)])
    partial = _model([_part(*f) for f in SEEN_FOUR], {"completion": {"ran": False}})
    top, out = _face(2, 1.0), _face(0, 1.0)
    points = np.concatenate([top[0], out[0] + (0.05, 0.0, 0.0)])  # the top, and the +x face 5 cm out
    normals = np.concatenate([top[1], out[1]])
    depth = np.zeros((48, 64), np.float32)  # no readings: coverage is under test
    k = CameraIntrinsics(64, 48, 50.0, 50.0, 32.0, 24.0)
    T = np.eye(4)
    T[2, 3] = 1.0

    def coverage(model, config=VerifyConfig()):
        return verify(depth, k, T, model, points, config, None, normals).coverage

    assert coverage(completed) == pytest.approx(0.5, abs=0.02)
    assert coverage(completed, VerifyConfig(unseen_max_m=0.0)) == pytest.approx(1.0)  # no limit: left out
    assert coverage(partial) == pytest.approx(1.0)


def test_what_the_demonstration_saw_must_still_be_explained():
    # the record saw the +x side, but nearer the middle than the scene's: a wrong size or a wrong object
    model = _model([_part(*f) for f in SEEN_FOUR] + [_part(0, 1.0, shift=(-0.03, 0.0, 0.0))])
    coverage, coverage_all = _coverage(model, [(2, 1.0), (0, 1.0)])
    assert coverage == pytest.approx(coverage_all, abs=0.02) and coverage < 0.6


def test_a_few_stray_normals_are_not_a_seen_side():
    model = _model([_part(*f) for f in SEEN_FOUR] + [_part(0, 1.0, n=1)])  # 1 point on the +x face among 1765
    assert not np.any(model.seen_directions @ np.array([1.0, 0.0, 0.0]) > 0.9)
    assert np.any(model.seen_directions @ np.array([-1.0, 0.0, 0.0]) > 0.99)
    # completed points are not seen directions either
    completed = _model([_part(2, 1.0), _part(0, -1.0), _part(0, 1.0, seen=False)])
    assert not np.any(completed.seen_directions @ np.array([1.0, 0.0, 0.0]) > 0.9)
    assert completed.dense_observed is not None and 0.6 < completed.dense_observed.mean() < 0.7


def test_completed_surface_in_seen_free_space_costs_less_than_seen_surface():
    # the camera looks along +z at a wall 1 m away; the model's front face lies on the wall, and a
    # patch beside it stands 10 cm nearer, where the camera saw through to the wall
    k = CameraIntrinsics(64, 48, 50.0, 50.0, 32.0, 24.0)
    depth = np.full((48, 64), 1.0, np.float32)
    T = np.eye(4)
    T[2, 3] = 1.0 + HALF  # the model's -z face at z = 1 m, facing the camera

    def fit(patch_seen: bool, weight: float) -> float:
        model = _model([_part(2, -1.0), _part(2, -1.0, seen=patch_seen, shift=(0.11, 0.0, -0.1))])
        return verify(depth, k, T, model, np.zeros((0, 3)), VerifyConfig(completed_weight=weight, stride=1)).fit

    all_seen = fit(True, 0.5)
    assert 0.3 < all_seen < 0.7  # one face agrees with the wall, the other pokes into seen free space
    assert fit(False, 1.0) == pytest.approx(all_seen)  # weight 1: completed counts as seen
    assert fit(False, 0.5) == pytest.approx(2 * all_seen / (1 + all_seen), abs=0.02)
    assert fit(False, 0.0) == pytest.approx(1.0)


def test_a_record_from_a_short_demonstration_is_held_to_less_coverage():
    """Taught from less than ``short_turn_deg`` of turn, most of a record is a guess: 78% explained passes."""
    parts = [_part(*f) for f in SEEN_FOUR]
    full, short = _model(parts, {"turn_deg": 360.0}), _model(parts, {"turn_deg": 100.0})
    assert short.short and not full.short and not _model(parts).short  # no turn recorded: a full record
    assert not any(_model(parts, {"turn_deg": bad}).short for bad in (True, "90", float("nan")))
    assert _model(parts, {"turn_deg": 360.0, "frames_fused": 66}).short  # a whole turn from few frames
    assert not _model(parts, {"turn_deg": 360.0, "frames_fused": 200}).short
    k = CameraIntrinsics(64, 48, 50.0, 50.0, 32.0, 24.0)
    depth = np.full((48, 64), 1.0, np.float32)  # a wall 1 m away, on which the cube's top (+z) face lies
    T = np.diag([1.0, -1.0, -1.0, 1.0])  # turned half about x: its top faces the camera
    T[2, 3] = 1.0 + HALF
    face, _ = _face(2, 1.0)
    stray = face[: len(face) * 2 // 7] + (0.0, 0.0, 0.2)  # 20 cm in front of the cube: nothing of the record
    cluster = np.concatenate([face, stray])  # 78% of it explained
    config = VerifyConfig(stride=1)
    assert config.min_coverage_short < 0.78 < config.min_coverage
    verdicts = [verify(depth, k, T, model, cluster, config) for model in (full, short)]
    assert [v.coverage for v in verdicts] == [pytest.approx(0.778, abs=0.01)] * 2 and verdicts[0].fit > 0.9
    assert [v.accepted for v in verdicts] == [False, True]


def test_a_record_fused_from_a_demonstration_is_held_to_less_coverage_than_one_from_a_mesh():
    """A fused shape is off by a centimetre where the fingers were: 85% explained passes it, not a mesh's."""
    parts = [_part(*f) for f in SEEN_FOUR]
    mesh, fused = _model(parts, {"turn_deg": 360.0}), _model(parts, {"turn_deg": 360.0, "frames_fused": 200})
    assert fused.fused and not mesh.fused and not (fused.short or fused.partial)
    assert not any(_model(parts, {"frames_fused": bad}).fused for bad in (0, True, "200", 2.5))
    k = CameraIntrinsics(64, 48, 50.0, 50.0, 32.0, 24.0)
    depth = np.full((48, 64), 1.0, np.float32)
    T = np.diag([1.0, -1.0, -1.0, 1.0])
    T[2, 3] = 1.0 + HALF
    face, _ = _face(2, 1.0)
    cluster = np.concatenate([face, face[: len(face) * 3 // 17] + (0.0, 0.0, 0.2)])  # 85% explained
    config = VerifyConfig(stride=1)
    assert config.min_coverage_fused < 0.85 < config.min_coverage
    verdicts = [verify(depth, k, T, model, cluster, config) for model in (mesh, fused)]
    assert [v.coverage for v in verdicts] == [pytest.approx(0.851, abs=0.01)] * 2
    assert [v.accepted for v in verdicts] == [False, True]


def test_a_whole_turn_record_needs_a_higher_score_than_a_short_one():
    """A score of about 0.55 (fit 0.65, coverage 0.85) passes a short record, not a whole turn's:
    a taught lego explained a duck's cluster at 0.45-0.55, right poses of whole records scored 0.6 up."""
    parts = [_part(*f) for f in SEEN_FOUR]
    whole = _model(parts, {"turn_deg": 360.0, "frames_fused": 200})
    short = _model(parts, {"turn_deg": 100.0, "frames_fused": 200})
    assert short.short and not whole.short and whole.fused
    k = CameraIntrinsics(64, 48, 300.0, 300.0, 32.0, 24.0)  # the top face spans 30 x 30 pixels
    depth = np.full((48, 64), 1.0, np.float32)
    depth[:, 32 + 15 - 10 :] = 1.3  # the camera saw past a third of the top face: the model fills seen space
    T = np.diag([1.0, -1.0, -1.0, 1.0])
    T[2, 3] = 1.0 + HALF
    face, _ = _face(2, 1.0)
    cluster = np.concatenate([face, face[: len(face) * 3 // 17] + (0.0, 0.0, 0.2)])  # 85% explained
    config = VerifyConfig(stride=1)
    verdicts = [verify(depth, k, T, model, cluster, config) for model in (whole, short)]
    for v in verdicts:
        assert config.min_score < v.score < config.min_score_full
        assert v.fit >= config.min_fit and v.coverage >= config.min_coverage_fused
    assert [v.accepted for v in verdicts] == [False, True]


def test_a_pose_standing_in_the_table_is_refused():
    """A model pushed into the table hides its lower part behind the table top, where the
    depth check sees nothing wrong: the table itself refuses it."""
    model = _model([_part(*f) for f in SEEN_FOUR])
    k = CameraIntrinsics(64, 48, 50.0, 50.0, 32.0, 24.0)
    depth = np.full((48, 64), 1.0, np.float32)  # the camera looks down on the cube's top at 1 m
    T = np.diag([1.0, -1.0, -1.0, 1.0])
    T[2, 3] = 1.0 + HALF
    face, _ = _face(2, 1.0)
    config = VerifyConfig(stride=1)
    table_under_it = (np.array([0.0, 0.0, -1.0]), 1.0 + 2 * HALF)  # height = 1.1 m - z: the bottom at 0
    table_higher = (np.array([0.0, 0.0, -1.0]), 1.0 + 2 * HALF - 0.03)  # the cube's lower 3 cm in it
    resting, sunk = (verify(depth, k, T, model, face, config, support_camera=t) for t in (table_under_it, table_higher))
    assert resting.accepted and resting.below == 0.0
    assert sunk.below == pytest.approx(0.15, abs=0.03)  # the three sides' lower fifth, below the 1 cm tolerance
    assert not sunk.accepted and (sunk.fit, sunk.coverage, sunk.score) == (resting.fit, resting.coverage, resting.score)
    assert verify(depth, k, T, model, face, config).accepted  # no table known: not judged


def test_completed_surface_in_the_table_does_not_refuse_a_pose():
    """Completion's guess of the unseen bottom may bulge into the table; what was seen may not."""
    seen = [_part(*f) for f in SEEN_FOUR]
    guessed_bottom = _part(2, -1.0, seen=False, shift=(0.0, 0.0, -0.02))  # 2 cm too low: all of it in the table
    seen_bottom = _part(2, -1.0, seen=True, shift=(0.0, 0.0, -0.02))
    k = CameraIntrinsics(64, 48, 50.0, 50.0, 32.0, 24.0)
    depth = np.full((48, 64), 1.0, np.float32)
    T = np.diag([1.0, -1.0, -1.0, 1.0])
    T[2, 3] = 1.0 + HALF
    face, _ = _face(2, 1.0)
    table = (np.array([0.0, 0.0, -1.0]), 1.0 + 2 * HALF)  # the true bottom at height 0
    config = VerifyConfig(stride=1)
    completed = verify(depth, k, T, _model([*seen, guessed_bottom]), face, config, support_camera=table)
    observed = verify(depth, k, T, _model([*seen, seen_bottom]), face, config, support_camera=table)
    assert completed.below == 0.0 and completed.accepted
    assert observed.below == pytest.approx(0.2, abs=0.02) and not observed.accepted  # one face of five


def test_poses_checked_together_get_the_verdicts_each_gets_alone():
    """``verify_many`` (one product and one search for all poses, a z-buffer box per pose) gives each
    pose the verdict ``verify`` gives it: right, turned, slid, out of the image and behind the camera."""
    from scipy.spatial.transform import Rotation

    from grasper.verify import verify_many

    model = _model([_part(*f) for f in SEEN_FOUR] + [_part(0, 1.0, seen=False)], {"frames_fused": 100})
    k = CameraIntrinsics(64, 48, 50.0, 50.0, 32.0, 24.0)
    depth = np.full((48, 64), 1.0, np.float32)
    depth[:10] = 0.0  # no readings along the top rows
    face, normals = _face(2, 1.0)
    rng = np.random.default_rng(2)
    poses = []
    for i in range(12):
        T = np.diag([1.0, -1.0, -1.0, 1.0])
        T[:3, :3] = T[:3, :3] @ Rotation.from_rotvec(rng.normal(0.0, 0.4 * (i % 3), 3)).as_matrix()
        T[:3, 3] = [rng.normal(0.0, 0.03 * (i % 4)), 0.0, 1.0 + HALF]
        poses.append(T)
    poses[-2][:3, 3] = [2.0, 0.0, 1.0]  # out of the image
    poses[-1][2, 3] = -1.0  # behind the camera
    config = VerifyConfig(stride=1)
    table = (np.array([0.0, 0.0, -1.0]), 1.0 + 2 * HALF)
    clusters = np.stack([face] * len(poses))
    cluster_normals = np.stack([normals] * len(poses))
    many = verify_many(depth, k, np.stack(poses), model, clusters, config, None, cluster_normals, table)
    alone = [verify(depth, k, T, model, face, config, None, normals, table) for T in poses]
    assert many == alone
    assert 0 < sum(v.accepted for v in alone) < len(alone)  # some accepted, some not
    assert alone[-1].compared == alone[-2].compared == 0


def test_icp_leans_on_the_seen_surface_of_a_whole_turn_record_not_on_a_completed_bulge(monkeypatch):
    """Half the cube's top was completed 12 mm too high: refined from the true pose, the seen half
    holds the cube within 3 mm; counted like seen surface, the bulge pulls it about 6 mm."""
    import grasper.models as models
    from grasper.config import RefineConfig
    from grasper.refine import refine

    top, top_n = _face(2, 1.0, inset=0.0)
    seen_half = top[:, 0] < 0.0
    bulge = top[~seen_half] + (0.0, 0.0, 0.012)
    sides = [_part(*f) for f in [(0, -1.0), (0, 1.0), (1, 1.0), (1, -1.0), (2, -1.0)]]
    parts = sides + [
        (top[seen_half], top_n[seen_half], np.full(seen_half.sum(), True)),
        (bulge, top_n[~seen_half], np.full(len(bulge), False)),
    ]
    provenance = {"turn_deg": 360.0, "frames_fused": 200}
    scene = np.concatenate([top, _face(0, 1.0)[0]])  # the camera sees the true top and one side
    config = RefineConfig(distances_m=(0.015, 0.006), iterations=30)
    z, shipped = {}, models.COMPLETED_ICP_WEIGHT
    assert shipped < 1.0
    for weight in (shipped, 1.0):
        monkeypatch.setattr(models, "COMPLETED_ICP_WEIGHT", weight)
        model = _model(parts, provenance)
        assert model.icp_weights is not None and model.icp_weights.min() == pytest.approx(weight)
        z[weight] = abs(np.linalg.inv(refine(scene, model, np.eye(4), config).T_model_scene)[2, 3])
    assert z[shipped] < 0.003
    assert z[1.0] > 0.004
    short = _model(parts, {"turn_deg": 100.0, "frames_fused": 200})
    assert short.icp_weights is None  # a short record is mostly completed: all of it counts


def test_a_lone_pose_that_would_topple_is_refused():
    """An object alone on the table rests on it: a pose whose centre, seen from above, is outside
    what it stands on (a cube on one edge, tilted 20 degrees) would fall, and is refused; a pose
    resting on its face is kept, and where the object could lean on a neighbour it is not judged."""
    from scipy.spatial.transform import Rotation

    model = _model([_part(*f) for f in SEEN_FOUR])
    k = CameraIntrinsics(64, 48, 50.0, 50.0, 32.0, 24.0)
    depth = np.full((48, 64), 1.0, np.float32)
    T = np.diag([1.0, -1.0, -1.0, 1.0])
    T[2, 3] = 1.0 + HALF
    face, _ = _face(2, 1.0)
    config = VerifyConfig(stride=1)
    posed = model.dense @ T[:3, :3].T + T[:3, 3]

    def table(normal):
        normal = np.asarray(normal, dtype=float)
        return normal, float(-(posed @ normal).min())  # its top through the model's lowest point

    level = table([0.0, 0.0, -1.0])
    tilted = table(Rotation.from_rotvec([np.radians(20.0), 0.0, 0.0]).apply([0.0, 0.0, -1.0]))
    resting = verify(depth, k, T, model, face, config, support_camera=level, balance=True)
    # the record lacks its +x side: its centre sits 1.2 cm toward -x, 3.8 cm inside the bottom's edge
    assert resting.accepted and resting.balance_m == pytest.approx(HALF - HALF / 4, abs=0.003)
    on_edge = verify(depth, k, T, model, face, config, support_camera=tilted, balance=True)
    assert on_edge.balance_m < -0.01 and not on_edge.accepted
    assert (on_edge.fit, on_edge.coverage, on_edge.below) == (resting.fit, resting.coverage, 0.0)
    leaning = verify(depth, k, T, model, face, config, support_camera=tilted)
    assert leaning.accepted and leaning.balance_m == np.inf


def test_a_cluster_is_alone_when_no_other_comes_within_the_lean_gap():
    from types import SimpleNamespace

    from grasper.localize import _alone
    from grasper.scene import Cluster

    def cluster(x):
        points = np.array([[x, 0.0, 0.0], [x + 0.05, 0.0, 0.0]])
        return Cluster(points, np.zeros((2, 2), dtype=np.int64))

    scene = SimpleNamespace(clusters=[cluster(0.0), cluster(0.06), cluster(0.5)])  # the first two 1 cm apart
    assert [_alone(scene, i, 0.02) for i in range(3)] == [False, False, True]
    assert _alone(scene, 0, 0.005)
    assert _alone(SimpleNamespace(clusters=[cluster(0.0)]), 0, 0.02)
