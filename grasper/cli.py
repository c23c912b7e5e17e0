"""``demograsp grasper serve``.

The grasper (point-pair-feature matching with RANSAC against every stored object, HSR
grasp from the demonstrated hand) is not part of this build yet: the command exists with
its final flags and says so plainly instead of pretending to work.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from demograsp.cligroup import add_group
from demograsp.transport import add_transport_args

__all__ = ["register"]

_MISSING = (
    "the grasper (PPF matching + RANSAC against the library, HSR grasp from thumb, index and wrist) "
    "is not built yet; `demograsp sim evaluate --source oracle` runs grasps from the true object pose meanwhile"
)


def _not_built(args: argparse.Namespace) -> int:
    from demograsp.errors import NotBuiltError

    raise NotBuiltError(_MISSING)


def register(sub: argparse._SubParsersAction) -> None:
    _, group = add_group(sub, "grasper", "the grasper service (not built yet)")
    serve = group.add_parser(
        "serve",
        help="scene frames in, grasps out (not built yet)",
        description="Subscribe to camera frames and publish grasps. " + _MISSING,
    )
    serve.add_argument("--library", type=Path, help="local library cache folder")
    add_transport_args(serve)
    serve.set_defaults(func=_not_built)
