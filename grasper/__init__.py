"""The grasper: scene frames in, HSR grasps out, for every library object it finds.

``GraspPlanner`` (transport-free, one public call ``plan(frame, target=None)``) and the zenoh
service around it (:mod:`grasper.service`); ``demograsp grasper serve|query`` on the command
line. Names are imported lazily so ``demograsp --help`` stays instant.
"""

from __future__ import annotations

import importlib

__all__ = ["GraspPlanner", "GrasperConfig", "serve", "ServeConfig"]

_WHERE = {
    "GraspPlanner": "grasper.planner",
    "GrasperConfig": "grasper.config",
    "serve": "grasper.service",
    "ServeConfig": "grasper.service",
}


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'grasper' has no attribute {name!r}")
