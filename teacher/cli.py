"""``demograsp teach`` and ``demograsp teacher serve``.

The teaching pipeline (hand/object segmentation, TSDF fusion with joint hand-object
tracking, shape completion, hand-model fit) is not part of this build yet: the commands
exist with their final flags and say so plainly instead of pretending to work.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from demograsp.cligroup import add_group, add_json_flag
from demograsp.transport import add_transport_args

__all__ = ["register"]

_MISSING = (
    "the teaching pipeline (segmentation, TSDF fusion with hand-object tracking, shape completion, "
    "hand fit) is not built yet; a demonstration folder can already be recorded with "
    "`demograsp sim record-demo` and stored records added with `demograsp library add`"
)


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

    _, group = add_group(sub, "teacher", "the teacher service (not built yet)")
    serve = group.add_parser(
        "serve",
        help="answer teach requests over zenoh (not built yet)",
        description="Serve the `teach` queryable. " + _MISSING,
    )
    add_transport_args(serve)
    serve.set_defaults(func=_not_built)
