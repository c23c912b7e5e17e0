"""Grasp execution with the simulated HSR, judged by the physics: oracle grasps of the built-ins."""

from __future__ import annotations

import numpy as np
import pytest

from sim.world.objects import builtin_objects

SEEDS = range(10)


@pytest.mark.parametrize("name", sorted(builtin_objects()))
def test_oracle_grasp_of_each_builtin_succeeds(name):
    from sim.evaluation.harness import run_trials

    outcomes = run_trials([name], len(SEEDS), seed0=SEEDS[0])
    assert [r.seed for r in outcomes] == list(SEEDS)
    successes = [r for r in outcomes if r.success]
    report = [(r.reason, r.detail) for r in outcomes]
    assert len(successes) >= 9, f"{name}: {len(successes)}/10 succeeded: {report}"
    for result in outcomes:
        assert result.planning_attempts >= 1
        if result.success:
            assert result.lifted_m > 0.05  # the physics moved it up with the hand
            assert result.timings_s["sim_time"] > 3.0


@pytest.fixture
def scene_and_robot():
    import pybullet as p

    from sim.robot.hsr import HSR
    from sim.world.scene import build_scene, create_world

    client = create_world()
    scene = build_scene(client, [builtin_objects()["block"]], seed=0, area=1)
    yield scene, HSR.load(client)
    p.disconnect(client)


def test_unreachable_candidate_is_reported_not_raised(scene_and_robot):
    from sim.robot.grasping import GraspCandidate, execute_grasp

    scene, robot = scene_and_robot
    T = np.diag([1.0, -1.0, -1.0, 1.0])
    T[:3, 3] = [0.85, 0.0, 2.0]
    result = execute_grasp(scene, robot, "block", [GraspCandidate(T, 0.08, "too_high")])
    assert not result.success and result.reason == "unreachable"
    assert result.planning_attempts == 1
    assert "too_high: unreachable" in result.attempt_reasons[0]


def test_grasp_that_closes_on_air_is_missed(scene_and_robot):
    from sim.evaluation.oracle import oracle_grasps
    from sim.robot.grasping import GraspCandidate, execute_grasp

    scene, robot = scene_and_robot
    good = oracle_grasps(scene, "block")[0]
    T = good.T_world_palm.copy()
    T[1, 3] += 0.15  # 15 cm to the side of the block: nothing between the fingers
    result = execute_grasp(scene, robot, "block", [GraspCandidate(T, good.opening_m, "beside")])
    assert result.reason == "missed", result.detail


def test_impossible_opening_and_unknown_object_are_input_errors(scene_and_robot):
    from demograsp.errors import InputError, NotFoundError
    from sim.robot.grasping import GraspCandidate, execute_grasp

    scene, robot = scene_and_robot
    with pytest.raises(InputError, match="opening 0.2000 m is outside"):
        execute_grasp(scene, robot, "block", [GraspCandidate(np.eye(4), 0.2)])
    with pytest.raises(NotFoundError, match="no object 'teapot'"):
        execute_grasp(scene, robot, "teapot", [])


def test_gripper_holds_a_one_kilogram_object(tmp_path):
    """The finger pads' friction and grip hold 1 kg (the issue's figure) through lift and 3 s hold."""
    from sim.evaluation.harness import run_trials

    folder = tmp_path / "objects" / "HeavyBox"
    folder.mkdir(parents=True)
    (folder / "model.urdf").write_text(
        '<robot name="heavy"><link name="base"><inertial><origin xyz="0 0 0.05"/><mass value="1.0"/>'
        '<inertia ixx="0.0012" iyy="0.0012" izz="0.0006" ixy="0" ixz="0" iyz="0"/></inertial>'
        '<visual><origin xyz="0 0 0.05"/><geometry><box size="0.06 0.06 0.10"/></geometry></visual>'
        '<collision><origin xyz="0 0 0.05"/><geometry><box size="0.06 0.06 0.10"/></geometry></collision>'
        '<contact><lateral_friction value="0.8"/></contact></link></robot>'
    )
    results = run_trials(["HeavyBox"], 3, object_dirs=[tmp_path / "objects"])
    assert sum(r.success for r in results) >= 2, [(r.reason, r.detail) for r in results]
    assert all(r.lifted_m > 0.05 for r in results if r.success)


def test_changing_the_physics_step_keeps_every_duration():
    """The hold, close and lift durations are simulated seconds, not a count of 1/240 s steps."""
    from sim.config import PhysicsConfig, SimConfig
    from sim.evaluation.harness import run_trials

    default = run_trials(["block"], 1, seed0=1)[0]
    coarse = run_trials(["block"], 1, seed0=1, sim_config=SimConfig(physics=PhysicsConfig(time_step_s=1 / 120)))[0]
    assert default.success and coarse.success, [(r.reason, r.detail) for r in (default, coarse)]
    assert coarse.timings_s["sim_time"] == pytest.approx(default.timings_s["sim_time"], abs=0.02)
    assert default.timings_s["sim_time"] > 3.0


def test_tilted_candidates_of_a_wide_object_pinch_where_the_upright_one_does(tmp_path):
    """For a width whose opening is capped at the gripper's range, the tilted fallbacks once
    recovered the width from the opening and pinched several mm off."""
    import pybullet as p

    from demograsp.hsr.gripper import OPENING_MARGIN_M, approach_opening, palm_to_pad_depth
    from demograsp.hsr.kinematics import MAX_OPENING_M
    from sim.evaluation.oracle import oracle_grasps
    from sim.world.objects import folder_objects
    from sim.world.scene import build_scene, create_world

    folder = tmp_path / "objects" / "WideBox"
    folder.mkdir(parents=True)
    box = '<geometry><box size="0.06 0.115 0.08"/></geometry>'
    (folder / "model.urdf").write_text(
        '<robot name="wide"><link name="base"><inertial><origin xyz="0 0 0.04"/><mass value="0.2"/>'
        '<inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>'
        f'<visual><origin xyz="0 0 0.04"/>{box}</visual><collision><origin xyz="0 0 0.04"/>{box}</collision>'
        "</link></robot>"
    )
    assert approach_opening(0.115) == MAX_OPENING_M < 0.115 + OPENING_MARGIN_M  # the capped case
    client = create_world()
    try:
        scene = build_scene(client, [folder_objects(tmp_path / "objects")["WideBox"]], seed=0, area=1)
        candidates = {c.label: c for c in oracle_grasps(scene, "WideBox")}
    finally:
        p.disconnect(client)

    def pinch(c):
        return c.T_world_palm[:3, 3] + c.T_world_palm[:3, 2] * palm_to_pad_depth(c.width_m)

    tilted = [c for label, c in candidates.items() if label.startswith("top_major") and "_tilted" in label]
    assert tilted, sorted(candidates)
    for c in tilted:
        upright = candidates[c.label.split("_tilted")[0]]
        assert c.width_m == pytest.approx(0.115, abs=0.004)
        assert np.allclose(pinch(c), pinch(upright), atol=1e-3), c.label


def _plate(tmp_path, height_m=0.008):
    folder = tmp_path / "objects" / "Plate"
    folder.mkdir(parents=True)
    box = f'<geometry><box size="0.09 0.05 {height_m}"/></geometry>'
    (folder / "model.urdf").write_text(
        f'<robot name="plate"><link name="base"><contact><lateral_friction value="0.9"/></contact>'
        f'<inertial><origin xyz="0 0 {height_m / 2}"/><mass value="0.06"/>'
        '<inertia ixx="2e-5" iyy="3e-5" izz="4e-5" ixy="0" ixz="0" iyz="0"/></inertial>'
        f'<visual><origin xyz="0 0 {height_m / 2}"/>{box}</visual>'
        f'<collision><origin xyz="0 0 {height_m / 2}"/>{box}</collision></link></robot>'
    )
    return tmp_path / "objects"


def test_a_thin_flat_object_is_pinched_along_the_table_top(tmp_path):
    """An 8 mm plate: the pads close along the table (the old 1 cm fingertip clearance made it in_collision)."""
    from sim.config import GraspingConfig, OracleConfig, SimConfig
    from sim.evaluation.harness import run_trials

    objects = _plate(tmp_path)
    results = run_trials(["Plate"], 3, object_dirs=[objects])
    assert sum(r.success for r in results) >= 2, [(r.reason, r.detail) for r in results]
    old = SimConfig(
        grasping=GraspingConfig(fingertip_table_touch_m=0.0), oracle=OracleConfig(tip_table_clearance_m=0.01)
    )
    before = run_trials(["Plate"], 3, object_dirs=[objects], sim_config=old)
    assert not any(r.success for r in before) and all(r.reason == "in_collision" for r in before)


def test_the_lift_path_is_checked_against_neighbours(scene_and_robot):
    """A shelf right above the block: the grasp plans without it, the lift collides with it."""
    import pybullet as p

    from sim.evaluation.oracle import oracle_grasps
    from sim.robot.grasping import GraspPlan, plan_grasp
    from sim.world.scene import PlacedObject

    scene, robot = scene_and_robot
    side = next(c for c in oracle_grasps(scene, "block") if c.label.startswith("side"))
    assert isinstance(plan_grasp(scene, robot, "block", side), GraspPlan)
    top = scene.pose("block")[:3, 3] + [0.0, 0.0, 0.12]
    half = [0.15, 0.15, 0.005]
    shelf = p.createMultiBody(
        0,
        p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=scene.client),
        -1,
        top.tolist(),
        physicsClientId=scene.client,
    )
    scene.objects.append(PlacedObject("shelf", scene.objects[0].spec, shelf, np.eye(4)))
    outcome = plan_grasp(scene, robot, "block", side)
    assert not isinstance(outcome, GraspPlan) and "lift path collides" in outcome.detail, outcome
