"""The whole-body IK's base: it drives there in a straight line, so a base pose past the table is no solution."""

from __future__ import annotations

import numpy as np

from demograsp.hsr.ik import base_path_blocked, palm_pose, whole_body_ik

TABLE = (0.6, 1.1, -0.5, 0.5)  # x0, x1, y0, y1 (m), as the grasper sees a table's visible part


def test_a_drive_through_a_table_is_blocked_and_one_beside_it_is_not():
    assert base_path_blocked((0.0, 0.0), (1.45, 0.0), [TABLE], 0.025)
    assert not base_path_blocked((0.0, 0.0), (0.3, 0.0), [TABLE], 0.025)  # short of it
    assert not base_path_blocked((0.0, -0.9), (1.45, -0.9), [TABLE], 0.025)  # past its side
    assert not base_path_blocked((0.0, 0.0), (1.45, 0.0), [], 0.025)


def test_a_grasp_facing_back_at_the_robot_is_not_solved_from_the_far_side_of_the_table():
    """A palm over the table whose approach points back at the robot: the seeds put the base
    beyond the table (where a palm facing -x comes from), which the robot cannot drive to."""
    z = np.array([-0.84, 0.54, 0.08])
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = [0.92, 0.19, 0.56]
    result = whole_body_ik(T, footprints=[TABLE])
    if result.success:  # a solution from the robot's side of the table is fine
        assert result.q["odom_x"] < TABLE[0]
    else:
        assert "crosses an obstacle footprint" in result.detail


def test_a_pose_reached_from_the_robots_side_is_still_solved():
    q = {"odom_x": 0.2, "odom_y": 0.1, "odom_t": 0.1, "arm_lift_joint": 0.2, "arm_flex_joint": -1.2}
    q |= {"arm_roll_joint": 0.0, "wrist_flex_joint": -0.37, "wrist_roll_joint": 0.0}
    result = whole_body_ik(palm_pose(q), footprints=[TABLE])
    assert result.success, result.detail
    assert not base_path_blocked((0.0, 0.0), (result.q["odom_x"], result.q["odom_y"]), [TABLE], 0.025)
