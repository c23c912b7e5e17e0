"""The whole-body IK's base: whether it gets to a solution by a straight drive or only round the table."""

from __future__ import annotations

import numpy as np

from demograsp.hsr.ik import base_path_blocked, palm_pose, whole_body_ik

TABLE = (0.6, 1.1, -0.5, 0.5)  # x0, x1, y0, y1 (m), as the grasper sees a table's visible part


def test_a_drive_through_a_table_is_blocked_and_one_beside_it_is_not():
    assert base_path_blocked((0.0, 0.0), (1.45, 0.0), [TABLE], 0.025)
    assert not base_path_blocked((0.0, 0.0), (0.3, 0.0), [TABLE], 0.025)  # short of it
    assert not base_path_blocked((0.0, -0.9), (1.45, -0.9), [TABLE], 0.025)  # past its side
    assert not base_path_blocked((0.0, 0.0), (1.45, 0.0), [], 0.025)


def _facing_back() -> np.ndarray:
    """A palm over the table whose approach points back at the robot (and a little sideways)."""
    z = np.array([-0.84, 0.54, 0.08])
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = [0.92, 0.19, 0.56]
    return T


def test_a_palm_facing_back_at_the_robot_is_reached_from_the_far_side_and_says_so():
    """The seeds put the base where such a palm comes from: beyond the table. The simulator
    accepts that (it moves through free space as a navigation would); the result says the base
    gets there only round the table, and asked to prefer a straight drive the IK looks on."""
    result = whole_body_ik(_facing_back(), footprints=[TABLE])
    assert result.success and result.q["odom_x"] > TABLE[1]
    assert not result.path_clear and "round an obstacle" in result.detail
    preferred = whole_body_ik(_facing_back(), footprints=[TABLE], prefer_clear_path=True)
    assert preferred.success
    if preferred.path_clear:  # a straight-drive solution was found: from the robot's side
        assert preferred.q["odom_x"] < TABLE[0]
    else:  # none: every restart was tried first
        assert preferred.restarts > result.restarts


def test_a_pose_reached_from_the_robots_side_has_a_clear_path():
    q = {"odom_x": 0.2, "odom_y": 0.1, "odom_t": 0.1, "arm_lift_joint": 0.2, "arm_flex_joint": -1.2}
    q |= {"arm_roll_joint": 0.0, "wrist_flex_joint": -0.37, "wrist_roll_joint": 0.0}
    for prefer in (False, True):
        result = whole_body_ik(palm_pose(q), footprints=[TABLE], prefer_clear_path=prefer)
        assert result.success and result.path_clear, result.detail


def test_the_ik_forward_kinematics_and_its_jacobian_agree_with_the_robot_model():
    """The IK's own fast walk down the palm chain gives the model's palm pose, and its
    derivatives match finite differences of it."""
    from demograsp.hsr.ik import palm_pose_jacobian
    from demograsp.hsr.kinematics import JOINTS_BY_NAME, WHOLE_BODY_JOINTS

    rng = np.random.default_rng(7)
    for _ in range(20):
        x = np.array(
            [rng.uniform(-1, 1) for _ in WHOLE_BODY_JOINTS[:3]]
            + [rng.uniform(JOINTS_BY_NAME[n].lower, JOINTS_BY_NAME[n].upper) for n in WHOLE_BODY_JOINTS[3:]]
        )
        T, dp, dR = palm_pose_jacobian(x)
        assert np.allclose(T, palm_pose(dict(zip(WHOLE_BODY_JOINTS, x))), atol=1e-12)
        for i in range(len(x)):
            step = np.zeros(len(x))
            step[i] = 1e-6
            ahead, back = (palm_pose(dict(zip(WHOLE_BODY_JOINTS, x + s))) for s in (step, -step))
            assert np.allclose(dp[:, i], (ahead[:3, 3] - back[:3, 3]) / 2e-6, atol=1e-6)
            assert np.allclose(dR[:, :, i], (ahead[:3, :3] - back[:3, :3]) / 2e-6, atol=1e-6)
