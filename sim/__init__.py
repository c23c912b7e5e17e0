"""The simulated world: a Toyota HSR in PyBullet, table scenes, an RGB-D head camera,
grasp execution judged by physics, and a human demonstrator that records
demonstration folders.

Frames: the world is PyBullet's (z up); the robot's ``base_footprint`` starts at the
origin facing +x; cameras use optical frames (z forward, x right, y down). Docs:
docs/objects-and-scenes.md, docs/demonstration-folder.md, docs/protocol.md.

Names are imported lazily so ``import sim`` (and ``demograsp --help``) stays instant.
"""

from __future__ import annotations

import importlib

_WHERE = {
    # robot
    "HSR": "sim.hsr",
    "solve_whole_body_ik": "sim.ik",
    "IKResult": "sim.ik",
    # grasps
    "GraspCandidate": "sim.grasping",
    "GraspResult": "sim.grasping",
    "execute_grasp": "sim.grasping",
    "oracle_grasps": "sim.oracle",
    # objects and scenes
    "ObjectSpec": "sim.objects",
    "builtin_objects": "sim.objects",
    "folder_objects": "sim.objects",
    "resolve_object": "sim.objects",
    "object_mesh": "sim.objects",
    "Scene": "sim.scene",
    "create_world": "sim.scene",
    "build_scene": "sim.scene",
    # camera
    "CameraIntrinsics": "sim.camera",
    "HSR_HEAD_INTRINSICS": "sim.camera",
    "DepthNoise": "sim.camera",
    "render": "sim.camera",
    "look_at": "sim.camera",
    # demonstrations
    "Hand": "sim.hand",
    "DemoConfig": "sim.demonstrator",
    "record_demo": "sim.demonstrator",
    "read_demo_folder": "sim.demo_folder",
    # world, service, evaluation
    "SimWorld": "sim.world",
    "WorldConfig": "sim.world",
    "serve": "sim.service",
    "run_trial": "sim.evaluation",
    "run_trials": "sim.evaluation",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'sim' has no attribute {name!r}")
