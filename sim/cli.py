"""``demograsp sim ...``: the PyBullet HSR world's commands.

Subcommands come from a registry of ``(module, function)`` pairs; each function adds one
subparser. The modules must stay light at import time (heavy imports inside handlers).
"""

from __future__ import annotations

import argparse
import importlib

from demograsp.cligroup import add_group

__all__ = ["register", "SIM_COMMANDS"]

# name -> (module, function adding the subcommand)
SIM_COMMANDS: dict[str, tuple[str, str]] = {
    "scene": ("sim.commands.scene", "add_scene_command"),
    "serve": ("sim.commands.serve", "add_serve_command"),
    "record-demo": ("sim.commands.record_demo", "add_record_demo_command"),
    "evaluate": ("sim.commands.evaluate", "add_evaluate_command"),
    "make-training-data": ("sim.commands.training_data", "add_training_data_command"),
    "make-completion-data": ("sim.commands.completion_data", "add_completion_data_command"),
    "training-split": ("sim.commands.training_data", "add_training_split_command"),
}


def register(sub: argparse._SubParsersAction) -> None:
    _, group = add_group(sub, "sim", "the simulated Toyota HSR world: scenes, camera frames, grasps, demonstrations")
    for module, func in SIM_COMMANDS.values():
        getattr(importlib.import_module(module), func)(group)
