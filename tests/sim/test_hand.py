"""The articulated human hand: joints, keypoints, proportions, forward kinematics."""

from __future__ import annotations

import numpy as np
import pybullet
import pytest

from demograsp.hand import ADULT_HAND, FINGER_NAMES, KEYPOINT_NAMES, SKIN_RGBA, hand_urdf
from sim.demonstrator.hand_body import HandBody


@pytest.fixture
def hand():
    client = pybullet.connect(pybullet.DIRECT)
    try:
        yield HandBody.load(client)
    finally:
        pybullet.disconnect(client)


def _rotation_z(angle: float, xyz=(0.3, -0.2, 1.1)) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = xyz
    return T


def test_joint_and_keypoint_counts(hand):
    assert len(hand.joint_names) >= 15
    for finger in FINGER_NAMES:
        assert len([j for j in hand.joint_names if j.startswith(finger)]) == 4
    assert len(KEYPOINT_NAMES) == 21
    assert KEYPOINT_NAMES[0] == "wrist"
    assert KEYPOINT_NAMES[1:5] == ("thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip")
    assert KEYPOINT_NAMES[5] == "index_mcp" and KEYPOINT_NAMES[20] == "little_tip"
    assert hand.keypoints_world().shape == (21, 3)


def test_adult_proportions(hand):
    kp = dict(zip(KEYPOINT_NAMES, hand.keypoints_world()))
    palm_length = np.linalg.norm(kp["middle_mcp"] - kp["wrist"])
    assert 0.085 <= palm_length <= 0.095
    index, little = ADULT_HAND.finger("index"), ADULT_HAND.finger("little")
    palm_width = (kp["index_mcp"][1] + index.radii_m[0]) - (kp["little_mcp"][1] - little.radii_m[0])
    assert 0.075 <= palm_width <= 0.095
    hand_length = np.linalg.norm(kp["middle_tip"] - kp["wrist"])
    assert 0.17 <= hand_length <= 0.21  # adult hand length (wrist crease to middle fingertip)
    for finger in ("index", "middle", "ring", "little"):
        lengths = ADULT_HAND.finger(finger).lengths_m
        assert lengths[0] > lengths[1] > lengths[2] * 0.95, finger
    # Middle finger longest, little shortest.
    tips = {f: np.linalg.norm(kp[f"{f}_tip"] - kp["wrist"]) for f in ("index", "middle", "ring", "little")}
    assert max(tips, key=tips.get) == "middle" and min(tips, key=tips.get) == "little"


def test_skin_coloured_with_forearm(hand):
    shapes = pybullet.getVisualShapeData(hand.body_id, physicsClientId=hand.client)
    assert shapes and all(np.allclose(s[7], SKIN_RGBA, atol=1e-3) for s in shapes)
    forearm = hand.link_index("forearm")
    assert any(s[1] == forearm for s in shapes)
    lo, hi = pybullet.getAABB(hand.body_id, forearm, physicsClientId=hand.client)
    assert hi[0] <= 0.01 and hi[0] - lo[0] > 0.2  # behind the wrist, forearm-long
    assert "<capsule" in hand_urdf()


def test_keypoints_follow_the_base_pose(hand):
    local = hand.keypoints_world()
    T = _rotation_z(0.7)
    hand.set_pose(T)
    moved = hand.keypoints_world()
    assert np.allclose(moved, local @ T[:3, :3].T + T[:3, 3], atol=1e-6)
    assert np.allclose(hand.T_world_hand(), T, atol=1e-6)


def test_flexion_curls_towards_the_palm_about_the_joint(hand):
    names = list(KEYPOINT_NAMES)
    before = hand.keypoints_world()
    hand.reset_joints({"index_pip": np.pi / 2})
    after = hand.keypoints_world()
    pip, dip, tip = (names.index(f"index_{k}") for k in ("pip", "dip", "tip"))
    # Points proximal to the PIP do not move; distal ones rotate about it rigidly.
    assert np.allclose(after[: pip + 1], before[: pip + 1], atol=1e-9)
    assert np.isclose(np.linalg.norm(after[dip] - after[pip]), np.linalg.norm(before[dip] - before[pip]))
    v_before, v_after = before[tip] - before[pip], after[tip] - after[pip]
    angle = np.arccos(v_before @ v_after / np.linalg.norm(v_before) / np.linalg.norm(v_after))
    assert np.isclose(angle, np.pi / 2, atol=1e-6)
    assert after[tip][2] < -0.03  # the palm faces -z: flexion moves the tip palmar


def test_thumb_opposes_the_index_finger(hand):
    names = list(KEYPOINT_NAMES)
    hand.reset_joints(
        {
            "thumb_cmc_abd": 0.5,
            "thumb_cmc_flex": 0.6,
            "thumb_mcp": 0.5,
            "thumb_ip": 0.5,
            "index_mcp_flex": 0.8,
            "index_pip": 0.8,
            "index_dip": 0.5,
        }
    )
    kp = hand.keypoints_world()
    assert np.linalg.norm(kp[names.index("thumb_tip")] - kp[names.index("index_tip")]) < 0.02


def test_joint_limits_are_respected(hand):
    hand.reset_joints({"index_pip": 5.0, "thumb_ip": -5.0})
    q = hand.joint_positions()
    limits = hand.joint_limits
    assert q["index_pip"] == pytest.approx(limits["index_pip"][1])
    assert q["thumb_ip"] == pytest.approx(limits["thumb_ip"][0])


def test_the_shared_model_and_the_pybullet_body_agree(hand):
    """Forward kinematics of demograsp.hand (what the teacher fits) equals PyBullet's (what is rendered)."""
    from demograsp.hand import forward_kinematics, joint_limits, link_poses

    rng = np.random.default_rng(3)
    for _ in range(5):
        q = {n: float(rng.uniform(lo, hi)) for n, (lo, hi) in joint_limits(ADULT_HAND).items()}
        T = _rotation_z(float(rng.uniform(-3, 3)))
        hand.set_pose(T)
        hand.reset_joints(q)
        assert np.allclose(forward_kinematics(ADULT_HAND, q, T), hand.keypoints_world(), atol=1e-6)
        poses = link_poses(ADULT_HAND, q, T)
        assert np.allclose(poses["forearm"], hand.T_world_link("forearm"), atol=1e-6)


def test_other_hands_scale_and_keep_their_limits():
    from demograsp.hand import hand_length_m, joint_limits

    small = ADULT_HAND.scaled(0.16 / hand_length_m(), {"index": 1.1})
    assert hand_length_m(small) == pytest.approx(0.16)
    assert small.finger("index").lengths_m[0] == pytest.approx(
        ADULT_HAND.finger("index").lengths_m[0] * 0.16 / 0.195 * 1.1
    )
    assert joint_limits(small) == joint_limits(ADULT_HAND)
    with pytest.raises(ValueError, match="unknown finger"):
        ADULT_HAND.scaled(1.0, {"pinky": 1.0})
