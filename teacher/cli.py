"""``demograsp teach`` and ``demograsp teacher ...``.

Subcommands of ``demograsp teacher`` come from a registry of ``(module, function)``
pairs; each function adds one subparser. The modules stay light at import time (heavy
imports inside the handlers) so ``--help`` is instant.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

from demograsp.cligroup import add_config_flag, add_group, add_json_flag
from demograsp.transport import add_transport_args

__all__ = ["register", "TEACHER_COMMANDS"]

# name -> (module, function adding the subcommand to ``demograsp teacher``)
TEACHER_COMMANDS: dict[str, tuple[str, str]] = {
    "train-segmenter": ("teacher.segmenter_training", "add_train_segmenter_command"),
    "train-completion": ("teacher.completion_cli", "add_train_completion_command"),
}


def _serve(args: argparse.Namespace) -> int:
    from teacher.teach_cli import run_serve

    return run_serve(args)


def _teach(args: argparse.Namespace) -> int:
    from teacher.teach_cli import run_teach

    return run_teach(args)


def register(sub: argparse._SubParsersAction) -> None:
    teach = sub.add_parser(
        "teach",
        help="turn one demonstration folder into a new library version (object shape, hand, HSR grasp)",
        description="Teach an object from one demonstration folder (SPEC layout: color/, depth/, intrinsic.json, "
        "meta.json): segment hand and object, track and fuse them, fit the hand, map it to an HSR grasp, and store "
        "the record as a new library version. Reads only color/, depth/, intrinsic.json, meta.json (and mask/ with "
        "--masks); never gt/.",
    )
    teach.add_argument("demo_dir", type=Path, metavar="DEMO_DIR", help="demonstration folder")
    teach.add_argument("--name", help="object name, 1-64 letters, digits, _ or - (default: meta.json's object_name)")
    teach.add_argument("--library", type=Path, help="library folder (default: the per-user library)")
    teach.add_argument(
        "--debug-dir",
        type=Path,
        metavar="DIR",
        help="write mask overlays, projected keypoints, fused meshes (PLY) and an HTML page here",
    )
    teach.add_argument(
        "--masks",
        action="store_true",
        help="use the folder's mask/ instead of the segmenter (recorded in the record; no headline figure may use it)",
    )
    teach.add_argument(
        "--no-completion",
        action="store_true",
        help="store the fused surface without shape completion (the paper's ablation)",
    )
    teach.add_argument("--quiet", action="store_true", help="no progress bars")
    teach.add_argument(
        "--remote",
        action="store_true",
        help="upload to a running `demograsp teacher serve` (found with the transport flags) instead "
        "of teaching here; the result reads the same",
    )
    add_config_flag(teach)
    add_json_flag(teach)
    add_transport_args(teach)
    teach.set_defaults(func=_teach)

    _, group = add_group(sub, "teacher", "the teacher service and the training of its learned parts")
    serve = group.add_parser(
        "serve",
        help="answer teach requests over zenoh: demonstrations uploaded in chunks, taught one at a time",
        description="Serve the `teach` queryable: a demonstration arrives in bounded chunks, is taught (one at a "
        "time, a bounded queue waiting), and becomes a new version of the library: a local folder (--library) or "
        "the one `demograsp library serve` serves over zenoh (the default).",
    )
    serve.add_argument(
        "--library",
        type=Path,
        default=None,
        help="write into this library folder (default: through the library service over zenoh)",
    )
    serve.add_argument("--cache", type=Path, default=None, help="local mirror of a served library (default: per-user)")
    serve.add_argument(
        "--chunk-bytes", type=int, default=8 * 1024 * 1024, help="the most one upload chunk may carry (default: 8 MiB)"
    )
    serve.add_argument("--work-dir", type=Path, default=None, help="where uploads are held while they arrive")
    serve.add_argument(
        "--upload-timeout",
        type=float,
        default=30.0,
        help="drop an upload after this many seconds without a chunk (default: %(default)s)",
    )
    serve.add_argument(
        "--max-queued",
        type=int,
        default=1,
        help="demonstrations that may wait while one is taught (default: %(default)s)",
    )
    add_config_flag(serve)
    add_transport_args(serve)
    serve.set_defaults(func=_serve)
    for module, func in TEACHER_COMMANDS.values():
        getattr(importlib.import_module(module), func)(group)
