"""The planner's stages on tiny synthetic data: scene, matching registry, model cache, grasp checks."""

from __future__ import annotations

import numpy as np
import pytest

from demograsp.camera import CameraIntrinsics
from demograsp.errors import NotFoundError
from demograsp.geometry import frame_from_axes, yaw_pose
from demograsp.protocol import SceneFrame
from grasper.config import GrasperConfig, MatchingConfig
from grasper.matching import MATCHERS, make_matcher
from grasper.scene import segment_scene


def _table_frame(boxes=((1.0, -0.1), (1.0, 0.15))) -> SceneFrame:
    """A camera 1 m above a table at z = 0.45 looking straight down, with 6 cm cubes standing on it."""
    k = CameraIntrinsics.from_fov(640, 480, 70.0)
    T_base_camera = frame_from_axes([0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [1.0, 0.0, 1.45])
    v, u = np.mgrid[0:480, 0:640]
    rays = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u, dtype=float)], axis=-1)
    height = 1.0 - np.zeros((480, 640))  # camera to table top
    depth = height.copy()
    R = T_base_camera[:3, :3]
    for x, y in boxes:  # the cube's top face at 0.06 above the table
        world = T_base_camera[:3, 3] + (rays * 0.94) @ R.T
        inside = (np.abs(world[..., 0] - x) < 0.03) & (np.abs(world[..., 1] - y) < 0.03)
        depth[inside] = 0.94
    return SceneFrame(1, "test", np.full((480, 640, 3), 128, np.uint8), depth.astype(np.float32), k, T_base_camera)


def test_the_table_plane_and_one_cluster_per_object():
    scene = segment_scene(_table_frame())
    assert scene.plane is not None
    assert abs(scene.plane.height(np.array([[1.0, 0.0, 0.45]]))[0]) < 0.005
    assert scene.plane.normal[2] > 0.99
    assert len(scene.clusters) == 2
    centres = sorted(c.centre[1] for c in scene.clusters)
    assert centres == pytest.approx([-0.1, 0.15], abs=0.01)


def test_matchers_are_chosen_by_name():
    assert {"fpfh_ransac", "fpfh_fgr", "fpfh_upright"} <= set(MATCHERS)
    with pytest.raises(NotFoundError, match="matching method 'ppf_magic'.*fpfh_ransac"):
        make_matcher(MatchingConfig(method="ppf_magic"))


def _box_cloud(size=(0.1, 0.06, 0.04), n=3000, seed=0):
    rng = np.random.default_rng(seed)
    half = np.asarray(size) / 2
    axis = rng.integers(0, 3, n)
    sign = rng.choice([-1.0, 1.0], n)
    points = rng.uniform(-half, half, (n, 3))
    points[np.arange(n), axis] = sign * half[axis]
    normals = np.zeros((n, 3))
    normals[np.arange(n), axis] = sign
    points[:, 2] += half[2]  # standing on z = 0
    return points, normals


def _box_model(points, normals, config):
    """The grasper's model of a synthetic box record whose dense surface is ``points``."""
    from grasper.models import build_model
    from library.synthetic import synthetic_record

    base = synthetic_record("box")
    record = type(base)(
        "box",
        type(base.geometry)(base.geometry.vertices_m, base.geometry.faces, points, normals),
        base.grasps,
        base.thumbnail_png,
    )
    return build_model(record, "id", config)


@pytest.mark.parametrize("method", ["fpfh_upright", "fpfh_ransac"])
def test_matching_then_icp_recovers_a_known_pose(method):
    from grasper.refine import refine

    points, normals = _box_cloud((0.1, 0.06, 0.04))
    config = GrasperConfig(matching=MatchingConfig(method=method))
    model = _box_model(points, normals, config)
    T_true = yaw_pose(0.9, 0.1, 0.45, 0.7)  # T_scene_object
    seen = points[points[:, 0] < 0.04]  # one side missing, as a camera sees it
    scene_points = seen @ T_true[:3, :3].T + T_true[:3, 3]
    matcher = make_matcher(config.matching)
    cloud = matcher.features(scene_points, None, viewpoint=np.array([0.0, 0.0, 1.5]))
    hypotheses = matcher.register(cloud, model.match, up=np.array([0.0, 0.0, 1.0]), model_up=model.up_axes)
    assert hypotheses
    best = min(
        (refine(cloud.points, model, h.T_model_scene, config.refine) for h in hypotheses), key=lambda r: r.rmse_m
    )
    T = np.linalg.inv(best.T_model_scene)
    moved = points @ T[:3, :3].T + T[:3, 3]
    truth = points @ T_true[:3, :3].T + T_true[:3, 3]
    from scipy.spatial import cKDTree

    assert cKDTree(truth).query(moved)[0].mean() < 0.005  # ADD-S (a box is symmetric) under 5 mm


def test_models_are_computed_once_per_record_and_features_key(records):
    from grasper.models import ModelCache, load_models

    cache = ModelCache()
    load_models([records["block"]], GrasperConfig(), cache)
    assert cache.built == 1
    load_models([records["block"], records["duck"]], GrasperConfig(), cache)
    assert cache.built == 2  # only the new record
    load_models([records["block"]], GrasperConfig(matching=MatchingConfig(voxel_m=0.008)), cache)
    assert cache.built == 3  # another matcher setting: its own features from the same record


def test_a_grasp_into_the_table_or_another_object_is_not_offered(records, shots, planner_factory):
    from scipy.spatial import cKDTree

    from grasper.choose import GraspChooser
    from grasper.localize import localize
    from grasper.scene import segment_scene

    planner = planner_factory()
    frame = shots["block"].frame
    scene = segment_scene(frame, planner.config.scene)
    detection = localize(frame, scene, 0, planner.models, planner.matcher, planner.config)
    chooser = GraspChooser(planner.config.choose.model_copy(update={"ik_checks": 0}))
    assert chooser.candidates(detection, scene.plane, None)
    # the same object 5 cm lower: every grasp reaches into the table
    sunk = [p for p in detection.poses]
    for pose in sunk:
        pose.T_base_object[2, 3] -= 0.05
    assert chooser.candidates(detection, scene.plane, None) == []
    for pose in sunk:
        pose.T_base_object[2, 3] += 0.05
    # another object all around it: nothing is clear of it
    centre = detection.best.T_base_object[:3, 3]
    ring = centre + np.random.default_rng(0).uniform(-0.12, 0.12, (4000, 3)) * [1, 1, 0.5] + [0, 0, 0.06]
    assert chooser.candidates(detection, scene.plane, cKDTree(ring)) == []


def test_the_upright_sweep_stands_the_model_under_the_cluster_in_every_turn():
    from grasper.matching import upright_sweep
    from grasper.refine import refine

    points, normals = _box_cloud((0.16, 0.06, 0.2))  # a cracker box: big flat faces
    config = GrasperConfig()
    model = _box_model(points, normals, config)
    T_true = yaw_pose(0.9, 0.1, 0.45, 2.2)  # standing on a table at z = 0.45
    seen = points[points[:, 1] < 0.0]  # the camera sees one big face
    scene_points = seen @ T_true[:3, :3].T + T_true[:3, 3]
    up = np.array([0.0, 0.0, 1.0])
    sweep = upright_sweep(scene_points, model.dense, model.up_axes, up, -0.45, 20.0)
    assert len(sweep) == 18 * len(model.up_axes)
    for h in sweep:  # every hypothesis stands the model on the plane with its up axis up
        T = np.linalg.inv(h.T_model_scene)
        assert np.percentile((model.dense @ T[:3, :3].T + T[:3, 3])[:, 2], 1.0) == pytest.approx(0.45, abs=1e-9)
    from scipy.spatial import cKDTree

    truth = cKDTree(points @ T_true[:3, :3].T + T_true[:3, 3])
    errors = []
    for h in sweep:
        T = np.linalg.inv(refine(scene_points, model, h.T_model_scene, config.refine).T_model_scene)
        errors.append(truth.query(points @ T[:3, :3].T + T[:3, 3])[0].mean())
    assert min(errors) < 0.005  # one of the turns refines onto the true pose (ADD-S under 5 mm)


def test_the_upright_sweep_puts_the_models_near_side_on_what_the_camera_saw():
    """The camera sees a box's near face: the box stands behind it, not centred on it, and a
    record's stray point below it does not lift it off the table."""
    from grasper.matching import upright_sweep

    points, normals = _box_cloud((0.16, 0.07, 0.2))
    points, normals = np.vstack([points, [[0.0, 0.0, -0.1]]]), np.vstack([normals, [[0.0, 0.0, -1.0]]])
    config = GrasperConfig()
    model = _box_model(points, normals, config)
    assert model.dense[:, 2].min() < -0.05  # the stray point is in the model
    T_true = yaw_pose(0.9, 0.1, 0.45, 2.2)
    viewpoint = T_true[:3, :3] @ np.array([0.0, -1.0, 0.5]) + T_true[:3, 3]  # on the box's -y side
    seen = points[(normals[:, 1] < 0) | (normals[:, 2] > 0)][:-1]  # the near face and the top, as seen from there
    scene_points = seen @ T_true[:3, :3].T + T_true[:3, 3]
    up = np.array([0.0, 0.0, 1.0])
    centre_true = T_true[:3, :3] @ points[:-1].mean(axis=0) + T_true[:3, 3]

    def nearest_turn(sweep):  # the hypothesis turned most like the truth: how far its centre is
        def turn_error(h):
            R = np.linalg.inv(h.T_model_scene)[:3, :3] @ T_true[:3, :3].T
            return np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))

        T = np.linalg.inv(min(sweep, key=turn_error).T_model_scene)
        return np.linalg.norm((T[:3, :3] @ points[:-1].mean(axis=0) + T[:3, 3] - centre_true)[:2])

    facing = upright_sweep(scene_points, model.dense, model.up_axes, up, -0.45, 20.0, model.dense_normals, viewpoint)
    centred = upright_sweep(scene_points, model.dense, model.up_axes, up, -0.45, 20.0)
    assert nearest_turn(facing) < 0.008 and nearest_turn(centred) > 0.015  # the box is 7 cm deep
    for h in facing:
        T = np.linalg.inv(h.T_model_scene)
        assert np.percentile((model.dense @ T[:3, :3].T + T[:3, 3])[:, 2], 1.0) == pytest.approx(0.45, abs=1e-9)


def test_batched_icp_gives_the_poses_of_one_by_one_icp(records):
    """Hypotheses refined in one batch end where each refined alone ends: they do not interfere."""
    from grasper.config import GrasperConfig
    from grasper.models import build_model
    from grasper.refine import refine, refine_many

    config = GrasperConfig()
    model = build_model(records["mug"], "mug", config)
    rng = np.random.default_rng(3)
    scene = model.dense[rng.choice(len(model.dense), 400, replace=False)] + rng.normal(0, 0.001, (400, 3))
    starts = [yaw_pose(rng.normal(0, 0.01), rng.normal(0, 0.01), 0.0, 0.3 * k) for k in range(12)]
    far = np.eye(4)
    far[:3, 3] = (1.0, 0.0, 0.0)  # nothing within reach: stops at once
    starts.append(far)
    quick = config.refine.model_copy(update={"iterations": 5})
    one = [refine(scene, model, T, quick) for T in starts]
    many = refine_many(scene, model, starts, quick)
    for a, b in zip(one, many):
        assert np.allclose(a.T_model_scene, b.T_model_scene, atol=1e-9)
        assert a.fitness == pytest.approx(b.fitness) and (a.rmse_m == pytest.approx(b.rmse_m) or a.rmse_m == b.rmse_m)
    assert many[-1].fitness == 0.0 and many[-1].rmse_m == float("inf")
    assert refine_many(scene, model, []) == []
