"""Grasp choice: fingers centred on the shape, the pre-grasp posture checked, the arm kept off the table."""

from __future__ import annotations

import numpy as np
import pytest

from demograsp.hsr.gripper import MAX_OPENING_M, fingertip_depth
from demograsp.hsr.kinematics import JOINTS_BY_NAME
from grasper.choose import (
    GraspChooser,
    SceneView,
    _about,
    _centred,
    _deepening,
    _pivot_depth,
    _seen_through,
    _squared,
    _tilt,
    _toward_centre,
)
from grasper.config import ChooseConfig
from grasper.scene import SupportPlane


def _slab(y0: float, y1: float, depth: float) -> np.ndarray:
    """Points filling a slab between y0 and y1 (palm frame = base frame here) around the pinch depth."""
    g = np.stack(
        np.meshgrid(np.linspace(-0.03, 0.03, 7), np.linspace(y0, y1, 21), np.linspace(depth - 0.02, depth + 0.02, 9)),
        -1,
    )
    return g.reshape(-1, 3)


def test_fingers_are_centred_on_the_section_between_them():
    config = ChooseConfig()
    opening = 0.08
    depth = fingertip_depth(opening)
    # a 4 cm section sitting 1.5 cm off the middle of the fingers, as a person's pinch often does
    T, new_opening = _centred(np.eye(4), opening, _slab(-0.005, 0.035, depth), config)
    assert np.allclose(T[:3, :3], np.eye(3))
    assert T[1, 3] == pytest.approx(0.015, abs=1e-9) and T[0, 3] == T[2, 3] == 0.0  # slid along the closing axis only
    assert new_opening == opening  # the section fits the recorded opening
    # a section wider than the recorded opening widens it; one wider than the gripper refuses the grasp
    _, wider = _centred(np.eye(4), opening, _slab(-0.05, 0.05, depth), config)
    assert wider == pytest.approx(0.1 + config.centre_margin_m)
    assert _centred(np.eye(4), opening, _slab(-0.08, 0.08, depth), config)[1] is None
    assert 0.16 > MAX_OPENING_M


def _box_surface(half: tuple[float, float, float], centre: np.ndarray, step: float = 0.004) -> np.ndarray:
    """Points on the faces of a box (palm frame)."""
    return _box_with_normals(half, centre, step)[0]


def test_a_slanted_pinch_is_squared_up_to_the_faces_between_the_fingers():
    config = ChooseConfig(square_axes=("fingers", "approach"))
    opening = 0.08
    depth = fingertip_depth(opening)
    # a 4 x 6 x 5 cm box (x across the fingers, y along the closing axis, z along the approach) at the pinch point
    box = _box_surface((0.02, 0.03, 0.025), np.array([0.0, 0.0, depth]))
    for axis in (2, 0):  # a pinch slanted 20 degrees about the approach, then about the finger axis
        slanted = _about(axis, 20.0, depth)
        squared, turn = _squared(slanted, opening, box, config)
        assert turn in (-15.0, -22.5)  # turned back to within 5 degrees (7.5-degree steps)
        closing = squared[:3, 1]
        assert np.degrees(np.arccos(min(abs(closing[1]), 1.0))) < 8.0  # closes across the y faces again
        assert np.allclose(squared @ np.array([0.0, 0.0, depth, 1.0]), [0.0, 0.0, depth, 1.0])  # about the pinch point
    assert _squared(np.eye(4), opening, box, config) == (pytest.approx(np.eye(4)), 0.0)  # a square pinch stays
    # by default only the turn across the fingers is tried
    assert _squared(_about(2, 20.0, depth), opening, box, ChooseConfig())[1] == 0.0
    assert _squared(_about(0, 20.0, depth), opening, box, ChooseConfig())[1] < 0.0
    # a round section is as wide every way: the taught grasp stays
    a = np.linspace(0.0, 2 * np.pi, 90, endpoint=False)
    z = np.arange(-0.03, depth + 0.05, 0.004)
    ring = np.broadcast_arrays(0.03 * np.cos(a)[:, None], 0.03 * np.sin(a)[:, None], z[None])
    can = np.stack(ring, -1).reshape(-1, 3)
    spun = _about(2, 20.0, depth)
    assert _squared(spun, opening, can, config) == (pytest.approx(spun), 0.0)


def _box_with_normals(half, centre, step: float = 0.004) -> tuple[np.ndarray, np.ndarray]:
    """(points, outward normals) on the faces of a box."""
    points, normals = [], []
    axes = [np.arange(-h, h + 1e-9, step) for h in half]
    for k in range(3):
        i, j = [a for a in range(3) if a != k]
        u, v = np.meshgrid(axes[i], axes[j])
        for sign in (-1.0, 1.0):
            face = np.zeros((u.size, 3))
            face[:, i], face[:, j], face[:, k] = u.ravel(), v.ravel(), sign * half[k]
            points.append(face + centre)
            normals.append(np.tile(np.eye(3)[k] * sign, (u.size, 1)))
    return np.concatenate(points), np.concatenate(normals)


def test_a_grasp_on_surface_the_camera_saw_through_is_dropped():
    from demograsp.camera import CameraIntrinsics

    config = ChooseConfig()
    opening = 0.08
    depth = fingertip_depth(opening)
    # the stored section between the fingers: a 4 x 6 x 5 cm box at the pinch point (palm frame = base frame)
    points, normals = _box_with_normals((0.02, 0.03, 0.025), np.array([0.0, 0.0, depth]))
    # a camera 0.5 m behind the palm looking along the approach: it sees the box's -z face
    T_camera_base = np.eye(4)
    T_camera_base[2, 3] = 0.5
    k = CameraIntrinsics.from_fov(160, 120, 60.0)
    near_face_m = 0.5 + depth - 0.025

    def seen_through(depth_m: float) -> bool:
        view = SceneView(np.full((k.height, k.width), depth_m, np.float32), k, T_camera_base)
        return _seen_through(np.eye(4), opening, points, normals, view, config)

    assert not seen_through(near_face_m)  # the frame shows the surface where the record has it
    assert seen_through(near_face_m + 0.3)  # the camera saw the wall behind it: the record's surface is not there
    assert not seen_through(near_face_m - 0.2)  # something nearer hides it: no evidence either way
    assert not seen_through(0.0)  # no reading: no evidence
    assert not seen_through(near_face_m + 0.005)  # within the tolerance
    assert not _seen_through(
        np.eye(4),
        opening,
        points,
        normals,
        SceneView(np.full((k.height, k.width), 2.0), k, T_camera_base),
        ChooseConfig(seen_through_fraction=None),
    )
    # a section the camera sees from behind (all its points face away) says nothing
    assert not _seen_through(
        np.eye(4),
        opening,
        points[normals[:, 2] > 0.5],
        normals[normals[:, 2] > 0.5],
        SceneView(np.full((k.height, k.width), 2.0), k, T_camera_base),
        config,
    )


def test_fingertips_short_of_a_cans_widest_section_are_slid_past_it():
    config = ChooseConfig()
    opening = 0.08
    depth = fingertip_depth(opening)
    r = 0.033
    # a can lying across the fingers (its axis along the palm x), its axis 1 cm beyond the fingertips:
    # closed there, the fingers would meet its near side and squeeze it out of the hand
    a = np.linspace(0.0, 2 * np.pi, 180, endpoint=False)
    x = np.arange(-0.04, 0.041, 0.004)
    ring = np.stack([np.zeros_like(a), r * np.cos(a), depth + 0.01 + r * np.sin(a)], -1)
    can = (ring[None] + np.stack([x, 0 * x, 0 * x], -1)[:, None]).reshape(-1, 3)
    slide = _deepening(np.eye(4), opening, can, config)
    assert 0.01 < slide <= config.deepen_max_m
    slid = np.eye(4)
    slid[2, 3] = slide
    assert _deepening(slid, opening, can, config) < 0.003  # slid once, the tips pass the widest part
    # the widest part then lies between the fingers, at least engage_m inside the tips (to a bin)
    assert depth + slide >= depth + 0.01 - 0.31 * r + config.engage_m - config.deepen_bin_m
    # a box's flat sides are as wide from its near face on: a grasp reaching past that face stays
    box = _box_surface((0.02, 0.03, 0.03), np.array([0.0, 0.0, depth + 0.005]))
    assert _deepening(np.eye(4), opening, box, config) == 0.0
    assert _deepening(np.eye(4), opening, can, ChooseConfig(engage_m=None)) == 0.0
    # never more than deepen_max_m
    far = can + np.array([0.0, 0.0, 0.2])
    assert _deepening(np.eye(4), opening, far, config) <= config.deepen_max_m


def test_a_pinch_near_a_cans_rim_is_slid_towards_its_middle():
    config = ChooseConfig()
    opening = 0.08
    depth = fingertip_depth(opening)
    # a can 10 cm long along the palm x (across the fingers), pinched 1.5 cm from its end
    a = np.linspace(0.0, 2 * np.pi, 90, endpoint=False)
    x = np.arange(-0.015, 0.0851, 0.004)
    ring = np.stack([np.zeros_like(a), 0.03 * np.cos(a), depth - 0.03 + 0.03 * np.sin(a)], -1)
    can = (ring[None] + np.stack([x, 0 * x, 0 * x], -1)[:, None]).reshape(-1, 3)
    centroid = can.mean(axis=0)
    always = lambda T, o: True  # noqa: E731
    T, new_opening, slide = _toward_centre(np.eye(4), opening, can, centroid, always, config)
    assert slide == pytest.approx(config.toward_centre_max_m)  # 3.5 cm to the middle: the longest slide
    assert T[0, 3] == pytest.approx(slide) and abs(T[1, 3]) < 1e-3 and T[2, 3] == 0.0
    assert new_opening >= 0.06  # still fits the can's 6 cm section
    # the slid grasp must be clear; the half slide is tried next; neither clear: the grasp stays
    half = lambda T, o: T[0, 3] < 0.02  # noqa: E731
    assert _toward_centre(np.eye(4), opening, can, centroid, half, config)[2] == pytest.approx(slide / 2)
    never = lambda T, o: False  # noqa: E731
    T, same, slide = _toward_centre(np.eye(4), opening, can, centroid, never, config)
    assert slide == 0.0 and same == opening and np.array_equal(T, np.eye(4))
    # a pinch already near the middle, or the slide turned off, moves nothing
    assert _toward_centre(np.eye(4), opening, can, np.array([0.004, 0.0, 0.0]), always, config)[2] == 0.0
    off = ChooseConfig(toward_centre_max_m=0.0)
    assert _toward_centre(np.eye(4), opening, can, centroid, always, off)[2] == 0.0
    # where the section is wider than the gripper opens, the grasp stays
    wide = can * np.array([1.0, 3.0, 1.0])
    assert _toward_centre(np.eye(4), opening, wide, centroid, always, config)[2] == 0.0


def test_a_grasp_round_a_cans_body_is_tilted_about_the_can_and_a_pinch_of_an_edge_about_the_fingertips():
    config = ChooseConfig()
    opening = 0.07
    tip = fingertip_depth(opening)
    # a hand round a can: its centre on the approach axis, 4.5 cm in front of the palm (the fingertips reach further)
    can = np.array([0.005, -0.004, 0.045])
    assert tip > 0.06
    depth = _pivot_depth(np.eye(4), can, opening, config)
    assert depth == pytest.approx(0.045)
    tilted = _tilt(90.0, depth)
    # tilted a quarter turn, the closing line still runs through the can's centre: its offset across
    # the fingers stays what it was (5 mm), where a turn about the fingertips swings it by their distance
    local = (np.linalg.inv(tilted) @ np.r_[can, 1.0])[:3]
    assert abs(local[0]) < 0.006 and abs(local[1] + 0.004) < 1e-9 and local[2] == pytest.approx(0.045 + 0.005, abs=1e-3)
    swung = (np.linalg.inv(_tilt(90.0, tip)) @ np.r_[can, 1.0])[:3]
    assert abs(swung[0]) > tip - 0.045 - 0.006
    # a box pinched at its edge (its centre 6 cm across the fingers), a centre behind the palm, or the
    # option off: about the fingertips, as before
    assert _pivot_depth(np.eye(4), np.array([0.06, 0.0, 0.04]), opening, config) == tip
    assert _pivot_depth(np.eye(4), np.array([0.0, 0.0, -0.01]), opening, config) == tip
    assert _pivot_depth(np.eye(4), can, opening, ChooseConfig(tilt_about_centre_m=0.0)) == tip
    # a centre beyond the fingertips: the tilt turns at the fingertips
    assert _pivot_depth(np.eye(4), np.array([0.0, 0.0, 0.2]), opening, config) == pytest.approx(tip)


def test_a_pregrasp_that_pushes_the_base_into_the_table_is_refused():
    chooser = GraspChooser(ChooseConfig())
    plane = SupportPlane(np.array([0.0, 0.0, 1.0]), -0.45, (0.5, 1.1, -0.5, 0.5), 1000)
    clear = chooser.config.ik.base_clearance_m
    x = 0.5 - 0.215 - clear - 0.01  # the base just clear of the table's edge at the grasp
    q = {"odom_x": x, "odom_y": 0.0, "odom_t": 0.0, "arm_lift_joint": 0.2}
    forward, backward = np.eye(4), np.eye(4)  # the approach (palm z) along +x, away from the robot, and along -x
    forward[:3, :3] = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]
    backward[:3, :3] = [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]
    nothing = lambda q, shift=None: []  # noqa: E731 (only the base and the lift are under test)
    assert chooser._pregrasp_clear(q, forward, plane, nothing)  # the pre-grasp backs the base away
    assert not chooser._pregrasp_clear(q, backward, plane, nothing)  # it would drive the base into the table
    # an approach straight down needs the lift 0.1 m higher at the pre-grasp
    down = np.array([[1.0, 0, 0, 0], [0, -1.0, 0, 0], [0, 0, -1.0, 0], [0, 0, 0, 1.0]])
    top = JOINTS_BY_NAME["arm_lift_joint"].upper
    assert chooser._pregrasp_clear(dict(q, arm_lift_joint=top - 0.11), down, plane, nothing)
    assert not chooser._pregrasp_clear(dict(q, arm_lift_joint=top - 0.05), down, plane, nothing)


@pytest.fixture(scope="module")
def robot_and_table():
    import pybullet as p

    from sim.robot.hsr import HSR
    from sim.world.scene import add_table, create_world

    client = create_world()
    table = add_table(client)
    robot = HSR.load(client)
    yield robot, table
    p.disconnect(client)


def test_the_arm_check_agrees_with_the_simulated_robots_body(robot_and_table):
    """Postures that put the arm's links into the table are caught from the robot's own geometry model."""
    from sim.config import TableConfig
    from sim.robot.collisions import robot_collisions

    robot, table = robot_and_table
    t = TableConfig()
    plane = SupportPlane(np.array([0.0, 0.0, 1.0]), -t.top_z_m, (*t.x_m, *t.y_m), 1000)
    config = ChooseConfig()
    check = GraspChooser(config)._arm_collisions(plane, None)
    arm = ("arm_flex_link", "arm_roll_link", "wrist_flex_link", "wrist_ft_sensor_mount_link", "wrist_roll_link")
    rng = np.random.default_rng(3)
    hits = misses = 0
    for _ in range(300):
        q = {n: float(rng.uniform(JOINTS_BY_NAME[n].lower, JOINTS_BY_NAME[n].upper)) for n in JOINTS_BY_NAME}
        q.update(odom_x=float(rng.uniform(0.1, 0.3)), odom_y=float(rng.uniform(-0.3, 0.3)), odom_t=0.0)
        q = {n: q[n] for n in ("odom_x", "odom_y", "odom_t", *arm_joints())}
        deep = [h for h in robot_collisions(robot, q, [table], 0.0) if h.split(" with")[0] in arm]
        clear = not robot_collisions(robot, q, [table], config.arm_clearance_m + 0.02)
        found = check(q)
        if deep:
            hits += 1
            assert found, f"PyBullet: {deep}; the grasper saw nothing at {q}"
        elif clear:
            misses += 1
            assert not found, f"clear by 3 cm in PyBullet, but the grasper saw {found} at {q}"
    assert hits > 10 and misses > 10  # both kinds of posture were drawn


def arm_joints() -> tuple[str, ...]:
    return ("arm_lift_joint", "arm_flex_joint", "arm_roll_joint", "wrist_flex_joint", "wrist_roll_joint")


def _diagonal_pinch_detection(spin_deg: float):
    """A tall 5 x 7 x 20 cm box on the table with one side grasp whose closing axis is turned
    ``spin_deg`` about its approach from the box's thin axis (a person's pinch across the diagonal)."""
    import dataclasses

    from grasper.config import GrasperConfig
    from grasper.localize import Detection, Pose
    from grasper.models import build_model
    from grasper.verify import Verdict
    from library.synthetic import synthetic_record

    record = synthetic_record("tall_box", n_points=3000, size_m=(0.05, 0.07, 0.2))
    opening = 0.08
    T = np.eye(4)
    T[:3, :3] = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]  # approach +x, closing along y
    T[:3, 3] = [-fingertip_depth(opening), 0.0, 0.0]  # the pinch point at the box's centre
    a = np.radians(spin_deg)
    spin = np.eye(4)
    spin[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    grasp = dataclasses.replace(record.grasps[0], T_object_palm=T @ spin, opening_m=opening)
    model = build_model(dataclasses.replace(record, grasps=(grasp,)), "tall_box", GrasperConfig())
    T_base_object = np.eye(4)
    T_base_object[:3, 3] = [0.9, 0.0, 0.45 + 0.1]  # standing on the table top (z = 0.45)
    verdict = Verdict(1.0, 1.0, 1.0, 1.0, 100, True, 1.0)
    plane = SupportPlane(np.array([0.0, 0.0, 1.0]), -0.45, (0.6, 1.2, -0.5, 0.5), 1000)
    return Detection(model, 0, [Pose(T_base_object, verdict)]), plane


def test_a_pinch_too_wide_for_the_gripper_is_turned_about_its_approach_onto_the_faces():
    detection, plane = _diagonal_pinch_detection(60.0)  # across the diagonal: a 14 cm section
    chooser = GraspChooser(ChooseConfig(ik_checks=0, square_deg=0.0))  # squaring alone turns 30 degrees at most
    assert chooser.candidates(detection, plane, None) == []  # no tilt or flip fits the gripper
    spun = chooser.candidates(detection, plane, None, spins_deg=(-60.0, -30.0))
    assert spun and all("spin" in c.source for c in spun)
    y_object = detection.best.T_base_object[:3, 1]
    assert "spin-30" in spun[0].source  # the least turn that fits comes first
    across = [c for c in spun if "spin-60" in c.source]
    assert across and abs(across[0].T_base_palm[:3, 1] @ y_object) > 0.99  # closes across the faces
    assert all(c.opening_m <= MAX_OPENING_M for c in spun)
    # choose offers them only because nothing else was there; with a pinch that fits, no spins
    assert all("spin" in c.source for c in chooser.choose(detection, plane, None))
    fits, plane = _diagonal_pinch_detection(0.0)
    assert not any("spin" in c.source for c in chooser.choose(fits, plane, None))


def _palm(origin, approach, closing=(0.0, 1.0, 0.0)) -> np.ndarray:
    """hand_palm_link with its z along ``approach`` and its y along ``closing`` (made square to it)."""
    z = np.asarray(approach, dtype=float)
    z /= np.linalg.norm(z)
    y = np.asarray(closing, dtype=float) - np.dot(closing, z) * z
    y /= np.linalg.norm(y)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = np.cross(y, z), y, z, origin
    return T


def test_the_hand_check_agrees_with_the_simulated_robots_hand(robot_and_table):
    """Hands whose palm or fingers go into the table (pads: more than 3 mm) are refused; ones clear by 2 cm kept.

    Drawn near the table's top and its near edge, at openings over the gripper's range: a
    finger's outer edge, tilted down, reaches below its fingertip frame, and a box that
    straddles the edge below the top hits the table though none of its corners is over it.
    """
    from demograsp.hsr.gripper import GRIPPER_LINKS, PAD_LINKS, finger_joint_positions, opening_to_motor
    from demograsp.hsr.kinematics import forward_kinematics
    from sim.config import TableConfig
    from sim.robot.collisions import robot_collisions

    robot, table = robot_and_table
    t = TableConfig()
    plane = SupportPlane(np.array([0.0, 0.0, 1.0]), -t.top_z_m, (*t.x_m, *t.y_m), 1000)
    chooser = GraspChooser(ChooseConfig(pregrasp_m=0.0))  # the pose itself
    nothing = np.zeros((0, 3))
    rng = np.random.default_rng(5)
    refused = kept = 0
    drawn = []
    for _ in range(300):
        opening = float(rng.uniform(0.02, MAX_OPENING_M))
        q = {n: float(rng.uniform(JOINTS_BY_NAME[n].lower, JOINTS_BY_NAME[n].upper)) for n in arm_joints()}
        q.update(odom_x=0.0, odom_y=0.0, odom_t=0.0, arm_lift_joint=0.3)
        palm = forward_kinematics("hand_palm_link", q)[:3, 3]
        goal = np.array(
            [rng.uniform(t.x_m[0] - 0.08, t.x_m[0] + 0.15), rng.uniform(-0.2, 0.2), t.top_z_m + rng.uniform(-0.02, 0.1)]
        )
        q.update(odom_x=goal[0] - palm[0], odom_y=goal[1] - palm[1], arm_lift_joint=0.3 + goal[2] - palm[2])
        lift = JOINTS_BY_NAME["arm_lift_joint"]
        if not lift.lower <= q["arm_lift_joint"] <= lift.upper:
            continue
        q.update(finger_joint_positions(opening_to_motor(opening)))
        T = forward_kinematics("hand_palm_link", q)
        hits = [h.split(" with")[0] for h in robot_collisions(robot, q, [table], 0.0, {table: (PAD_LINKS, 0.003)})]
        deep = [h for h in hits if h in GRIPPER_LINKS]
        far = not [h for h in robot_collisions(robot, q, [table], 0.02) if h.split(" with")[0] in GRIPPER_LINKS]
        drawn.append((T, opening, deep, far, q))
    # all of them in one call: the check runs on many poses at once
    verdicts = chooser._clear_many(np.stack([d[0] for d in drawn]), [d[1] for d in drawn], plane, None, nothing)
    for (_, opening, deep, far, q), clear in zip(drawn, verdicts):
        if deep:
            refused += 1
            assert not clear, (
                f"PyBullet: {deep} in the table; the grasper kept the hand at opening {opening:.3f}, q {q}"
            )
        elif far:
            kept += 1
            assert clear, f"clear by 2 cm in PyBullet, the grasper refused the hand at opening {opening:.3f}, q {q}"
    assert refused > 20 and kept > 20  # both kinds of pose were drawn


def test_a_hand_that_crosses_the_tables_edge_below_its_top_on_the_way_in_is_refused():
    """Climbing in from beyond the near edge: clear at the pre-grasp (below the top, off the table) and the grasp."""
    plane = SupportPlane(np.array([0.0, 0.0, 1.0]), -0.45, (0.7, 1.3, -0.5, 0.5), 1000)
    a = np.radians(8.0)
    T = _palm([0.74, 0.0, 0.483], [np.cos(a), 0.0, np.sin(a)])
    nothing = np.zeros((0, 3))
    ends_only = GraspChooser(ChooseConfig(path_step_m=0.1))
    assert ends_only._clear_many(T[None], [0.08], plane, None, nothing)[0]
    assert not GraspChooser()._clear_many(T[None], [0.08], plane, None, nothing)[0]


def test_an_object_on_the_way_in_refuses_the_grasp():
    """Another cluster between the pre-grasp and the grasp (clear of both ends) is hit by the hand coming in."""
    from scipy.spatial import cKDTree

    plane = SupportPlane(np.array([0.0, 0.0, 1.0]), -0.45, (0.7, 1.3, -0.5, 0.5), 1000)
    T = _palm([0.9, 0.0, 0.55], [0.0, 0.0, -1.0], closing=(1.0, 0.0, 0.0))  # straight down
    nothing = np.zeros((0, 3))
    g = np.stack(np.meshgrid(*[np.linspace(-0.004, 0.004, 3)] * 3, indexing="ij"), -1).reshape(-1, 3)
    # A small cube 7 cm above the palm: the pre-grasp is 10 cm up, so the palm passes through it.
    other = cKDTree(g + [0.9, 0.0, 0.62])
    chooser = GraspChooser()
    assert not chooser._clear_many(T[None], [0.08], plane, other, nothing)[0]
    assert GraspChooser(ChooseConfig(pregrasp_m=0.0))._clear_many(T[None], [0.08], plane, other, nothing)[
        0
    ]  # the grasp alone is clear
    assert chooser._clear_many(T[None], [0.08], plane, cKDTree(g + [0.9, 0.3, 0.62]), nothing)[
        0
    ]  # beside the way: kept


def test_passes_sharing_settled_poses_give_what_each_pass_gives_alone():
    """choose() hands its passes one memo: a pose squaring leaves as it is is settled once. Each
    pass with the memo filled by the passes before it gives exactly what it gives alone."""
    for spin_deg in (60.0, 0.0, 20.0):
        detection, plane = _diagonal_pinch_detection(spin_deg)
        chooser = GraspChooser(ChooseConfig(ik_checks=0))
        memo: dict = {}
        for spins, square in (((0.0,), True), ((0.0,), False), ((-60.0, -30.0), True), ((-60.0, -30.0), False)):
            shared = chooser.candidates(detection, plane, None, spins_deg=spins, square=square, memo=memo)
            alone = chooser.candidates(detection, plane, None, spins_deg=spins, square=square)
            assert [(c.source, c.T_base_palm.tolist(), c.opening_m) for c in shared] == [
                (c.source, c.T_base_palm.tolist(), c.opening_m) for c in alone
            ]
        assert memo  # some poses were left as they were and shared


def test_poses_settled_and_squared_together_give_what_each_gives_alone():
    """The candidate checks run on many poses in one set of array passes; each pose's result is its own.

    Palms drawn round a box standing on a table, some slid, deepened, refused as too wide or
    into the table, at two openings: settled all at once and one at a time, the same verdicts
    and poses; squared all at once and one at a time, the same turns.
    """
    from grasper.choose import _squared_many

    plane = SupportPlane(np.array([0.0, 0.0, 1.0]), -0.45, (0.6, 1.4, -0.5, 0.5), 1000)
    box = _box_surface((0.03, 0.05, 0.08), np.array([0.9, 0.0, 0.53]))
    chooser = GraspChooser()
    rng = np.random.default_rng(3)
    poses = []
    for _ in range(40):
        approach = rng.normal(size=3) * [1.0, 1.0, 0.4] + [1.0, 0.0, -0.2]
        closing = np.cross(approach, rng.normal(size=3))
        tip = fingertip_depth(0.08)
        T = _palm([0.9, 0.0, 0.5], approach, closing / np.linalg.norm(closing))
        T[:3, 3] = [0.9, 0.0, 0.5] + rng.uniform(-0.04, 0.04, 3) - tip * T[:3, 2]
        poses.append(T)
    poses = np.stack(poses)
    for opening in (0.06, 0.11):
        together = chooser._settled_many(poses, [opening] * len(poses), box, None, box.mean(axis=0), plane, None, None)
        alone = [
            chooser._settled_many(T[None], [opening], box, None, box.mean(axis=0), plane, None, None)[0] for T in poses
        ]
        assert sum(a is None for a in alone) not in (0, len(alone))  # some refused, some not
        assert len({a[4] for a in alone if a is not None}) == 2  # some clear, some not
        for a, b in zip(together, alone):
            assert (a is None) == (b is None)
            if a is not None:
                assert np.allclose(a[0], b[0], atol=1e-12) and a[1:] == pytest.approx(b[1:], abs=1e-12)
        squared, turns = _squared_many(poses, opening, box, chooser.config)
        for T, S, turn in zip(poses, squared, turns):
            one, one_turn = _squared(T, opening, box, chooser.config)
            assert turn == one_turn and np.allclose(S, one, atol=1e-12)


def test_the_pregrasp_arm_check_by_a_shift_is_the_check_of_the_moved_posture():
    """The pre-grasp posture (base x, y and arm lift moved) is checked as the grasp posture's arm
    points shifted: the same hits as the forward kinematics of the moved posture."""
    from sim.config import TableConfig

    t = TableConfig()
    plane = SupportPlane(np.array([0.0, 0.0, 1.0]), -t.top_z_m, (*t.x_m, *t.y_m), 1000)
    check = GraspChooser()._arm_collisions(plane, None)
    rng = np.random.default_rng(4)
    hit = clear = 0
    for _ in range(200):
        q = {n: float(rng.uniform(JOINTS_BY_NAME[n].lower, JOINTS_BY_NAME[n].upper)) for n in arm_joints()}
        q.update(odom_x=float(rng.uniform(0.1, 0.4)), odom_y=float(rng.uniform(-0.3, 0.3)), odom_t=0.0)
        back = rng.normal(0.0, 0.05, 3)
        moved = dict(q, odom_x=q["odom_x"] + back[0], odom_y=q["odom_y"] + back[1])
        moved["arm_lift_joint"] = q["arm_lift_joint"] + back[2]
        shifted = check(q, back)
        assert shifted == check(moved)
        hit, clear = hit + bool(shifted), clear + (not shifted)
    assert hit > 10 and clear > 10
