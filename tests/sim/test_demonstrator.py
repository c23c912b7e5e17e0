"""Simulated human demonstrations: grasp posing, the folder format, ground truth, flags."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pybullet
import pytest

from demograsp.demo_folder import GT_MASK_PATH, MASK_HAND, MASK_OBJECT, read_demo_folder
from demograsp.errors import InputError, NotFoundError, UnreachableError
from demograsp.hand import FINGER_NAMES, KEYPOINT_NAMES
from sim.demonstrator.hand_body import HandBody
from sim.demonstrator.hand_grasp import grasp_kind, pose_grasp
from sim.demonstrator.recorder import DemoConfig, record_demo
from sim.world.objects import load_object, object_mesh, resolve_object

SMALL = dict(frames=6, image_scale=0.5, depth_noise=False)


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "mug_side"
    summary = record_demo(DemoConfig(object_name="mug", grasp="side", seed=3, clutter=True, **SMALL), out)
    assert summary.frames_written == 6
    return out


@pytest.mark.parametrize("name,kind", [("mug", "side"), ("mug", "top"), ("block", "side"), ("duck", "top")])
def test_grasp_touches_with_thumb_and_fingers_without_penetration(name, kind):
    client = pybullet.connect(pybullet.DIRECT)
    try:
        spec = resolve_object(name)
        body = load_object(client, spec, np.eye(4))
        hand = HandBody.load(client)
        grasp = pose_grasp(hand, body, np.asarray(object_mesh(spec).vertices), kind)
        assert "thumb" in grasp.fingers_in_contact and len(grasp.fingers_in_contact) >= 3
        # Check independently of the grasp search: every link, signed distances.
        links = [-1] + list(range(pybullet.getNumJoints(hand.body_id, physicsClientId=client)))
        distances = [
            pt[8]
            for link in links
            for pt in pybullet.getClosestPoints(hand.body_id, body, 0.01, linkIndexA=link, physicsClientId=client)
        ]
        assert min(distances) >= -0.002
        for finger in grasp.fingers_in_contact:
            near = [
                pt[8]
                for link in hand.finger_links(finger)
                for pt in pybullet.getClosestPoints(hand.body_id, body, 0.01, linkIndexA=link, physicsClientId=client)
            ]
            assert near and min(near) <= 0.0015, finger
        # Thumb and index close across the object, not side by side; thumb and fingers squeeze.
        assert grasp.opposition > 0.4 and grasp.grip >= 0.3
    finally:
        pybullet.disconnect(client)


def test_unknown_grasp_kind_is_an_input_error():
    with pytest.raises(InputError, match="unknown grasp kind.*side"):
        grasp_kind("pinch-with-elbow")


def test_folder_reads_back_with_open3d(demo_dir):
    o3d = pytest.importorskip("open3d")
    import trimesh
    from scipy.spatial import cKDTree

    folder = read_demo_folder(demo_dir)
    assert folder.frame_count == 6 and not folder.has_masks
    assert not (demo_dir / "mask").exists()
    o3d_intrinsic = o3d.io.read_pinhole_camera_intrinsic(str(demo_dir / "intrinsic.json"))
    assert (o3d_intrinsic.width, o3d_intrinsic.height) == (folder.intrinsics.width, folder.intrinsics.height)
    assert np.allclose(o3d_intrinsic.intrinsic_matrix, folder.intrinsics.matrix())
    meta = json.loads((demo_dir / "meta.json").read_text())
    assert meta["object_name"] == "mug" and meta["grasp"] == "side" and meta["frames"] == 6
    info, gt = folder.gt()
    surface = trimesh.sample.sample_surface(object_mesh(resolve_object("mug")), 20000, seed=0)[0]
    tree = cKDTree(surface)
    for index in (0, 3):
        color = o3d.io.read_image(str(demo_dir / "color" / f"{index:06d}.png"))
        depth = np.asarray(o3d.io.read_image(str(demo_dir / "depth" / f"{index:06d}.png")))
        assert depth.dtype == np.uint16 and np.asarray(color).shape[2] == 3
        mask = np.asarray(o3d.io.read_image(str(demo_dir / GT_MASK_PATH.format(index=index))))
        object_depth = o3d.geometry.Image(np.where(mask == MASK_OBJECT, depth, 0).astype(np.uint16))
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            color, object_depth, depth_scale=1000.0, depth_trunc=3.0, convert_rgb_to_intensity=False
        )
        cloud = o3d.geometry.PointCloud.create_from_rgbd_image(rgbd, o3d_intrinsic)
        points_camera = np.asarray(cloud.points)
        assert len(points_camera) > 200
        T_object_camera = np.linalg.inv(gt["T_camera_object"][index])
        points_object = points_camera @ T_object_camera[:3, :3].T + T_object_camera[:3, 3]
        distance, _ = tree.query(points_object)
        assert np.median(distance) < 0.003 and np.percentile(distance, 90) < 0.006


def test_gt_keypoints_lie_on_the_rendered_hand(demo_dir):
    folder = read_demo_folder(demo_dir)
    info, gt = folder.gt()
    assert info["keypoint_names"] == list(KEYPOINT_NAMES)
    assert gt["keypoints_camera"].shape == (6, 21, 3) and gt["keypoints_px"].shape == (6, 21, 2)
    assert gt["hand_joint_angles"].shape == (6, len(info["joint_names"]))
    K = folder.intrinsics
    visible = checked = 0
    for index in range(folder.frame_count):
        mask, depth = folder.gt_mask(index), folder.depth_m(index)
        assert (mask == MASK_HAND).any() and (mask == MASK_OBJECT).any()
        # The stored pixels are the projection of the stored 3D keypoints.
        kp = gt["keypoints_camera"][index]
        uv = np.stack([K.fx * kp[:, 0] / kp[:, 2] + K.cx, K.fy * kp[:, 1] / kp[:, 2] + K.cy], axis=1)
        assert np.allclose(uv, gt["keypoints_px"][index])
        for k, ((u, v), z) in enumerate(zip(uv, kp[:, 2])):
            r, c = int(round(v)), int(round(u))
            assert 0 <= r < K.height and 0 <= c < K.width  # the hand stays in view
            window = (slice(max(r - 2, 0), r + 3), slice(max(c - 2, 0), c + 3))
            checked += 1
            if 0 < depth[r, c] < z - 0.013:
                continue  # more than a capsule radius in front: hidden by the object or another finger
            visible += 1
            # A visible keypoint is inside its capsule (radius about 1 cm): the hand's surface is
            # rendered at or next to its pixel, at about its depth.
            on_hand = (mask[window] == MASK_HAND) & (depth[window] > 0)
            assert on_hand.any(), (index, KEYPOINT_NAMES[k], u, v)
            assert np.abs(depth[window][on_hand] - z).min() < 0.015, (index, KEYPOINT_NAMES[k], u, v)
    assert visible >= 0.25 * checked  # a power grasp hides many keypoints behind the object


def test_fraction_keeps_the_first_frames(tmp_path):
    full = record_demo(DemoConfig(frames=10, seed=5, image_scale=0.25, depth_noise=False), tmp_path / "full")
    part = record_demo(
        DemoConfig(frames=10, seed=5, fraction=0.3, image_scale=0.25, depth_noise=False), tmp_path / "part"
    )
    assert (full.frames_written, part.frames_written) == (10, 3)
    _, gt_full = read_demo_folder(tmp_path / "full").gt()
    folder = read_demo_folder(tmp_path / "part")
    _, gt_part = folder.gt()
    assert folder.frame_count == 3 and folder.meta["frames_total"] == 10 and folder.meta["fraction"] == 0.3
    assert np.allclose(gt_part["T_world_object"], gt_full["T_world_object"][:3])
    # One full turn: the object's yaw advances by 360/10 degrees per frame.
    R0, R1 = gt_full["T_world_object"][0][:3, :3], gt_full["T_world_object"][1][:3, :3]
    yaw = np.degrees(np.arctan2(R0[1, 0], R0[0, 0]) - np.arctan2(R1[1, 0], R1[0, 0])) % 360
    assert min(abs(yaw - 324), abs(yaw - 36)) < 6


@pytest.mark.parametrize(
    "changes,match",
    [
        (dict(frames=1), "--frames 1"),
        (dict(frames=5000), "--frames 5000"),
        (dict(fraction=0.0), "--fraction 0.0"),
        (dict(fraction=1.5), "--fraction 1.5"),
        (dict(grasp="sideways"), "unknown grasp kind"),
    ],
)
def test_impossible_settings_are_refused(tmp_path, changes, match):
    with pytest.raises(InputError, match=match):
        record_demo(DemoConfig(**{**SMALL, **changes}), tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_unknown_object_and_occupied_out_dir(tmp_path):
    with pytest.raises(NotFoundError, match="unknown object 'mugg'.*mug"):
        record_demo(DemoConfig(object_name="mugg", **SMALL), tmp_path / "out")
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="not empty.*--overwrite"):
        record_demo(DemoConfig(**SMALL), tmp_path / "busy")
    with pytest.raises(InputError, match="not a demonstration folder"):
        record_demo(DemoConfig(**SMALL), tmp_path / "busy", overwrite=True)
    assert (tmp_path / "busy" / "notes.txt").read_text() == "mine"


_SLAB_URDF = """<?xml version="1.0"?>
<robot name="slab"><link name="base_link">
<inertial><mass value="5"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
<visual><origin xyz="0 0 0.15"/><geometry><box size="0.45 0.5 0.3"/></geometry></visual>
<collision><origin xyz="0 0 0.15"/><geometry><box size="0.45 0.5 0.3"/></geometry></collision>
</link></robot>
"""


def test_an_object_too_big_for_a_hand_is_refused(tmp_path):
    (tmp_path / "objects" / "Slab").mkdir(parents=True)
    (tmp_path / "objects" / "Slab" / "model.urdf").write_text(_SLAB_URDF)
    config = DemoConfig(object_name="Slab", object_dirs=[tmp_path / "objects"], grasp="side", **SMALL)
    with pytest.raises(UnreachableError, match="no 'side' hand grasp.*opposite sides"):
        record_demo(config, tmp_path / "demo")
    assert not (tmp_path / "demo").exists() and not (tmp_path / "demo.partial").exists()


def test_interrupted_recording_leaves_no_folder(tmp_path):
    class Interrupt:
        def __init__(self):
            self.frames = 0

        def update(self, n=1):
            self.frames += n
            if self.frames == 2:
                raise KeyboardInterrupt

        def close(self):
            pass

    with pytest.raises(KeyboardInterrupt):
        record_demo(DemoConfig(**SMALL), tmp_path / "demo", progress=Interrupt())
    assert list(tmp_path.iterdir()) == []


def test_record_demo_command(tmp_path, capsys):
    from sim.commands.record_demo import add_record_demo_command

    parser = argparse.ArgumentParser()
    add_record_demo_command(parser.add_subparsers())
    out = tmp_path / "demo"
    args = parser.parse_args(
        [
            "record-demo",
            "--out",
            str(out),
            "--object",
            "block",
            "--grasp",
            "top",
            "--frames",
            "4",
            "--image-scale",
            "0.25",
            "--write-masks",
            "--json",
        ]
    )
    assert args.func(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["frames_written"] == 4 and summary["grasp"] == "top"
    assert set(summary["fingers_in_contact"]) <= set(FINGER_NAMES) and "thumb" in summary["fingers_in_contact"]
    folder = read_demo_folder(out)
    assert folder.has_masks and set(np.unique(folder.mask(0))) <= {0, MASK_HAND, MASK_OBJECT}
    assert folder.meta["masks"] is True
    args = parser.parse_args(["record-demo", "--out", str(out), "--frames", "4"])
    with pytest.raises(InputError, match="--overwrite"):
        args.func(args)


def test_grasp_kinds_are_the_shared_ones():
    from demograsp.grasp_kinds import GRASP_KINDS as NAMES
    from library.record import GRASP_KINDS as STORED
    from sim.demonstrator.hand_grasp import GRASP_KINDS

    assert tuple(GRASP_KINDS) == NAMES == STORED
