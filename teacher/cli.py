"""``demograsp teach`` and ``demograsp teacher ...``.

Subcommands of ``demograsp teacher`` come from a registry of ``(module, function)``
pairs; each function adds one subparser. The modules stay light at import time (heavy
imports inside the handlers) so ``--help`` is instant.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

from demograsp.cligroup import add_group, add_json_flag
from demograsp.transport import add_transport_args

__all__ = ["register", "TEACHER_COMMANDS"]

_MISSING = (
    "the teaching pipeline (segmentation, TSDF fusion with hand-object tracking, shape completion, "
    "hand fit, HSR grasp) is not built yet"
)

# name -> (module, function adding the subcommand to ``demograsp teacher``)
TEACHER_COMMANDS: dict[str, tuple[str, str]] = {
    "train-segmenter": ("teacher.segmenter_training", "add_train_segmenter_command"),
}


def _not_built(args: argparse.Namespace) -> int:
    from demograsp.errors import NotBuiltError

    raise NotBuiltError(_MISSING)


def register(sub: argparse._SubParsersAction) -> None:
    teach = sub.add_parser(
        "teach",
        help="turn one demonstration folder into a library record (not built yet)",
        description="Teach an object from a demonstration folder (SPEC layout). " + _MISSING,
    )
    teach.add_argument("demo_dir", type=Path, metavar="DEMO_DIR", help="demonstration folder")
    teach.add_argument("--name", help="object name (default: meta.json's object name)")
    teach.add_argument("--library", type=Path, help="library folder (default: per-user data dir)")
    add_json_flag(teach)
    teach.set_defaults(func=_not_built)

    _, group = add_group(sub, "teacher", "the teacher service and the training of its learned parts")
    serve = group.add_parser(
        "serve",
        help="answer teach requests over zenoh (not built yet)",
        description="Serve the `teach` queryable. " + _MISSING,
    )
    add_transport_args(serve)
    serve.set_defaults(func=_not_built)
    for module, func in TEACHER_COMMANDS.values():
        getattr(importlib.import_module(module), func)(group)
