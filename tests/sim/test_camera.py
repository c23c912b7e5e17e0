"""The rendered camera agrees with its intrinsics: projection within 1 px, depth within 2 mm."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from demograsp.camera import HSR_HEAD_INTRINSICS, CameraIntrinsics, backproject, look_at, project
from demograsp.errors import FormatError
from sim.world.render import DepthNoise, render


def _sphere(client, center, radius=0.01, rgba=(1, 0, 0, 1)):
    vis = p.createVisualShape(p.GEOM_SPHERE, radius=radius, rgbaColor=rgba, physicsClientId=client)
    return p.createMultiBody(0, -1, vis, basePosition=list(center), physicsClientId=client)


def _box(client, center, half_extents, orientation=(0, 0, 0, 1)):
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=list(half_extents), physicsClientId=client)
    return p.createMultiBody(
        0, -1, vis, basePosition=list(center), baseOrientation=list(orientation), physicsClientId=client
    )


def test_hsr_head_intrinsics_match_the_xtion():
    k = HSR_HEAD_INTRINSICS
    assert (k.width, k.height) == (640, 480)
    assert k.hfov_deg == pytest.approx(58.0, abs=0.01)
    assert 43.0 < k.vfov_deg < 47.0


def test_known_points_project_within_one_pixel(client):
    T_world_camera = look_at([0.0, 0.0, 1.0], [1.0, 0.2, 0.6])
    T_camera_world = np.linalg.inv(T_world_camera)
    rng = np.random.default_rng(0)
    k = HSR_HEAD_INTRINSICS
    # Points spread over the image at 0.8-1.5 m.
    pts_cam = []
    for _ in range(6):
        u, v = rng.uniform(60, k.width - 60), rng.uniform(60, k.height - 60)
        z = rng.uniform(0.8, 1.5)
        pts_cam.append([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z])
    pts_cam = np.array(pts_cam)
    pts_world = (T_world_camera[:3, :3] @ pts_cam.T).T + T_world_camera[:3, 3]
    ids = [_sphere(client, c, radius=0.012) for c in pts_world]
    frame = render(client, T_world_camera, k)
    expected = project(pts_cam, k)
    for body, (u, v), pt in zip(ids, expected, pts_cam):
        rows, cols = np.nonzero(frame.segmentation == body)
        assert rows.size > 10, "sphere not visible"
        # The sphere's silhouette is symmetric about the projection of its centre to well under 1 px.
        assert abs(cols.mean() - u) < 1.0 and abs(rows.mean() - v) < 1.0
        # Depth at the centre pixel: the sphere's front surface, radius closer along the ray.
        z_front = frame.depth_m[int(round(v)), int(round(u))]
        ray = pt / np.linalg.norm(pt)
        assert z_front == pytest.approx((np.linalg.norm(pt) - 0.012) * ray[2], abs=0.002)
    np.testing.assert_allclose(T_camera_world @ T_world_camera, np.eye(4), atol=1e-9)


def test_depth_is_linearised_and_backprojects_onto_the_surface(client):
    # A wall 1.2 m in front of the camera, tilted 30 deg about the vertical axis.
    quat = p.getQuaternionFromEuler([0, 0, np.radians(30)])
    _box(client, [1.2, 0.0, 1.0], [0.01, 1.5, 1.5], quat)
    T_world_camera = look_at([0.0, 0.0, 1.0], [1.0, 0.0, 1.0])
    k = HSR_HEAD_INTRINSICS.scaled(0.5)
    frame = render(client, T_world_camera, k)
    pts = backproject(frame.depth_m, k)
    pts = pts[pts[:, 2] > 0]
    assert len(pts) > 0.9 * k.width * k.height
    world = (T_world_camera[:3, :3] @ pts.T).T + T_world_camera[:3, 3]
    normal = np.array([np.cos(np.radians(30)), np.sin(np.radians(30)), 0.0])
    front_face = np.array([1.2, 0.0, 1.0]) - 0.01 * normal
    dist = (world - front_face) @ normal
    assert np.abs(dist).max() < 0.002


def test_depth_noise_grows_with_distance_and_drops_edges():
    rng = np.random.default_rng(1)
    near = np.full((100, 100), 0.6, np.float32)
    far = np.full((100, 100), 2.5, np.float32)
    noise = DepthNoise()
    out_near, out_far = noise.apply(near, rng), noise.apply(far, rng)
    sd_near, sd_far = np.std(out_near[out_near > 0]), np.std(out_far[out_far > 0])
    assert 0.0005 < sd_near < 0.004  # about a millimetre at 0.6 m
    assert sd_far > 4 * sd_near
    step = np.full((50, 50), 1.0, np.float32)
    step[:, 25:] = 2.0
    out = noise.apply(step, rng)
    assert (out[:, 24:26] == 0).mean() > 0.3  # edge pixels lost
    assert (out[:, :20] == 0).mean() < 0.02
    assert np.array_equal(DepthNoise(enabled=False).apply(step, rng), step)
    assert (noise.apply(np.full((10, 10), 5.0, np.float32), rng) == 0).all()  # beyond range


def test_intrinsics_round_trip_open3d_json():
    import open3d as o3d

    k = HSR_HEAD_INTRINSICS
    d = k.to_open3d_json()
    assert CameraIntrinsics.from_open3d_json(d) == k
    o3d_k = o3d.camera.PinholeCameraIntrinsic(k.width, k.height, k.fx, k.fy, k.cx, k.cy)
    np.testing.assert_allclose(np.asarray(o3d_k.intrinsic_matrix), k.matrix())
    with pytest.raises(FormatError, match="intrinsic_matrix"):
        CameraIntrinsics.from_open3d_json({"width": 640})


def test_look_at_gives_an_upright_optical_frame(client):
    T = look_at([0.0, 0.0, 1.0], [1.0, 0.0, 1.0])
    np.testing.assert_allclose(T[:3, 0], [0, -1, 0], atol=1e-12)  # x right
    np.testing.assert_allclose(T[:3, 1], [0, 0, -1], atol=1e-12)  # y down
    left_high = _sphere(client, [1.0, 0.2, 1.15], radius=0.03)
    frame = render(client, T, HSR_HEAD_INTRINSICS.scaled(0.5))
    rows, cols = np.nonzero(frame.segmentation == left_high)
    k = frame.intrinsics
    assert cols.mean() < k.cx and rows.mean() < k.cy  # world-left appears left, world-up appears up
