"""The simulated world: a Toyota HSR in PyBullet, table scenes, an RGB-D head camera,
grasp execution judged by physics, and a human demonstrator that records
demonstration folders.

Sub-packages: ``robot`` (the HSR body, IK collision checks, grasp execution), ``world``
(objects, scenes, camera rendering), ``demonstrator`` (the simulated human), ``evaluation``
(trial harness, grasp sources, reports) and ``commands`` (the CLI). The pure models the
other processes share (camera, HSR kinematics and IK, the hand, the demonstration folder)
live in ``demograsp``.

Frames: the world is PyBullet's (z up); the robot's ``base_footprint`` starts at the
origin facing +x; cameras use optical frames (z forward, x right, y down). Docs:
docs/objects-and-scenes.md, docs/demonstration-folder.md, docs/protocol.md.

Names are imported lazily so ``import sim`` (and ``demograsp --help``) stays instant.
"""

from __future__ import annotations

import importlib

_WHERE = {
    # robot body
    "HSR": "sim.robot.hsr",
    "solve_whole_body_ik": "sim.robot.collisions",
    "GraspCandidate": "sim.robot.grasping",
    "GraspExecution": "sim.robot.grasping",
    "execute_grasp": "sim.robot.grasping",
    # world: objects, scenes, camera rendering
    "ObjectSpec": "sim.world.objects",
    "builtin_objects": "sim.world.objects",
    "folder_objects": "sim.world.objects",
    "resolve_object": "sim.world.objects",
    "object_mesh": "sim.world.objects",
    "Scene": "sim.world.scene",
    "create_world": "sim.world.scene",
    "build_scene": "sim.world.scene",
    "DepthNoise": "sim.world.render",
    "render": "sim.world.render",
    "SimWorld": "sim.world.world",
    "WorldConfig": "sim.world.world",
    # human demonstrator
    "HandBody": "sim.demonstrator.hand_body",
    "DemoConfig": "sim.demonstrator.recorder",
    "record_demo": "sim.demonstrator.recorder",
    # evaluation and service
    "oracle_grasps": "sim.evaluation.oracle",
    "run_trial": "sim.evaluation.harness",
    "run_trials": "sim.evaluation.harness",
    "serve": "sim.service",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'sim' has no attribute {name!r}")
