"""The simulated HSR's kinematics equal the real robot's (KINEMATICS.md) and PyBullet agrees."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from demograsp.hsr.kinematics import JOINTS, JOINTS_BY_NAME, MAX_OPENING_M, forward_kinematics, joint_transform


@pytest.fixture
def world():
    import pybullet as p

    from sim.robot.hsr import HSR

    client = p.connect(p.DIRECT)
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    robot = HSR.load(client, (0.3, -0.2, 0.4))
    yield client, robot
    p.disconnect(client)


def _numbers(text: str) -> list[float]:
    return [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?", text)]


def _markdown_joints(shared) -> dict[str, dict]:
    """Rows of the chain table in KINEMATICS.md: name -> type, origin numbers, axis, limits."""
    path = shared / "hsr" / "KINEMATICS.md"
    if not path.is_file():
        pytest.skip(f"{path} is absent: cannot compare against the published numbers")
    rows = {}
    for line in path.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 8 or not cells[0].endswith("_joint"):
            continue
        name, kind, _, origin, axis, lower, upper, vel = cells
        rows[name] = {"kind": kind, "origin": origin, "axis": axis, "lower": lower, "upper": upper, "vel": vel}
    assert len(rows) >= 8, f"could not read the joint table of {path}"
    return rows


def test_arm_joints_match_kinematics_md(shared):
    rows = _markdown_joints(shared)
    for name in (
        "arm_lift_joint",
        "arm_flex_joint",
        "arm_roll_joint",
        "wrist_flex_joint",
        "wrist_roll_joint",
        "hand_motor_joint",
        "hand_l_proximal_joint",
        "hand_r_proximal_joint",
        "hand_palm_joint",
    ):
        row, spec = rows[name], JOINTS_BY_NAME[name]
        if row["kind"].startswith("fixed"):
            assert spec.kind == "fixed"
        else:
            assert row["kind"].startswith(spec.kind), name
            assert spec.lower == pytest.approx(float(row["lower"])), name
            assert spec.upper == pytest.approx(float(row["upper"])), name
            assert spec.velocity == pytest.approx(float(row["vel"])), name
            sign = -1.0 if row["axis"].startswith("-") else 1.0
            letter = row["axis"].strip("+-")
            expected_axis = sign * np.eye(3)["xyz".index(letter)]
            assert np.allclose(spec.axis, expected_axis), name
        origin = _numbers(row["origin"].replace("pi", str(math.pi)))
        if origin and row["origin"] != "-":
            assert np.allclose(spec.xyz, origin[:3]), name
            if len(origin) >= 6:
                assert np.allclose(spec.rpy, origin[3:6], atol=1e-6), name


def test_mimic_distal_and_notes_match_kinematics_md(shared):
    rows = _markdown_joints(shared)
    row = rows["hand_l/r_mimic_distal_joint"]
    for side in ("l", "r"):
        spec = JOINTS_BY_NAME[f"hand_{side}_mimic_distal_joint"]
        assert (spec.lower, spec.upper) == (float(row["lower"]), float(row["upper"]))
        assert spec.xyz == (0, 0, 0.07)
    text = (shared / "hsr" / "KINEMATICS.md").read_text()
    assert "0.752" in text and JOINTS_BY_NAME["torso_lift_joint"].xyz[2] == 0.752
    assert "-0.079796 0.022 0.215172" in text
    assert JOINTS_BY_NAME["head_rgbd_sensor_joint"].xyz == (-0.079796, 0.022, 0.215172)
    assert "0.135" in text and MAX_OPENING_M == 0.135


def test_ft_sensor_frames_cancel():
    q = {}
    T_mount = forward_kinematics("wrist_ft_sensor_mount_link", q)
    T_roll = forward_kinematics("wrist_roll_link", q)
    assert np.allclose(T_mount, T_roll, atol=1e-12)


def test_pybullet_joint_limits_and_velocities(world):
    import pybullet as p

    client, robot = world
    for spec in JOINTS:
        info = p.getJointInfo(robot.body_id, robot.joint_index[spec.name], physicsClientId=client)
        kind = {p.JOINT_REVOLUTE: "revolute", p.JOINT_PRISMATIC: "prismatic", p.JOINT_FIXED: "fixed"}[info[2]]
        assert kind == spec.kind, spec.name
        if spec.kind != "fixed":
            assert info[8] == pytest.approx(spec.lower) and info[9] == pytest.approx(spec.upper), spec.name
            assert info[11] == pytest.approx(spec.velocity), spec.name
            assert np.allclose(info[13], spec.axis), spec.name
        assert info[12].decode() == spec.child


def test_pybullet_link_frames_follow_the_chain(world):
    client, robot = world
    rng = np.random.default_rng(3)
    q = {
        n: float(rng.uniform(JOINTS_BY_NAME[n].lower, JOINTS_BY_NAME[n].upper))
        for n in (
            "arm_lift_joint",
            "arm_flex_joint",
            "arm_roll_joint",
            "wrist_flex_joint",
            "wrist_roll_joint",
            "head_pan_joint",
            "head_tilt_joint",
        )
    }
    q["hand_motor_joint"] = 0.4
    robot.reset_joints(q)
    state = robot.joint_positions()
    # Every link frame PyBullet reports is its parent's frame times the joint's origin and motion.
    for spec in JOINTS:
        if spec.parent == "world":
            continue
        T_parent = robot.T_world_link(spec.parent)
        expected = T_parent @ joint_transform(spec, state.get(spec.name, 0.0))
        assert np.allclose(robot.T_world_link(spec.child), expected, atol=1e-5), spec.child
    for link in ("hand_palm_link", "head_rgbd_sensor_link", "hand_l_finger_tip_frame"):
        assert np.allclose(robot.T_world_link(link), forward_kinematics(link, state), atol=1e-5), link


def test_torso_follows_half_the_arm_lift(world):
    _, robot = world
    robot.reset_joints({"arm_lift_joint": 0.5})
    assert robot.joint_positions()["torso_lift_joint"] == pytest.approx(0.25)


def test_camera_is_an_optical_frame_and_can_look_at_the_table(world):
    _, robot = world
    robot.point_head_at([1.0, 0.0, 0.45])
    T = robot.T_world_camera()
    ray = np.array([1.0, 0.0, 0.45]) - T[:3, 3]
    assert np.degrees(np.arccos(T[:3, 2] @ ray / np.linalg.norm(ray))) < 0.5
    assert T[2, 1] < 0  # image y (down) points down in the world when the head is upright


def test_gripper_opening_range(world):
    from demograsp.errors import InputError

    _, robot = world
    robot.set_gripper_opening(0.135)
    assert robot.gripper_opening() == pytest.approx(0.135, abs=1e-3)
    robot.set_gripper_opening(0.05)
    assert robot.gripper_opening() == pytest.approx(0.05, abs=1e-3)
    with pytest.raises(InputError, match="outside 0 .. 0.135"):
        robot.set_gripper_opening(0.2)


def test_the_shared_walk_over_many_links_equals_each_links_own_chain():
    """``forward_kinematics_many`` (the grasper's arm check; joint motions applied in place) gives
    each link's ``forward_kinematics`` pose, at joint values drawn over the whole ranges."""
    from demograsp.hsr.kinematics import forward_kinematics_many

    links = ["base_link", "arm_flex_link", "wrist_roll_link", "hand_palm_link", "head_rgbd_sensor_link", "world"]
    rng = np.random.default_rng(0)
    for _ in range(100):
        q = {j.name: float(rng.uniform(max(j.lower, -3.0), min(j.upper, 3.0))) for j in JOINTS}
        for link, T in zip(links, forward_kinematics_many(links, q)):
            assert np.allclose(T, forward_kinematics(link, q), atol=1e-12), link
    with pytest.raises(KeyError):
        forward_kinematics_many(["no_such_link"], {})
