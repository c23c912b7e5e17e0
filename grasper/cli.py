"""``demograsp grasper serve`` and ``demograsp grasper query``.

The parsers only; the handlers (and their heavy imports: NumPy, Open3D, zenoh) live in
:mod:`grasper.commands`, so ``--help`` is instant.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from demograsp.cligroup import add_config_flag, add_group, add_json_flag
from demograsp.transport import add_transport_args

__all__ = ["register"]


# One thread per process for OpenMP (Open3D) and OpenBLAS (NumPy) unless the environment says
# otherwise: on 2 shared cores their thread pools spent more time waiting for each other than
# planning (measured: 270 ms -> 150 ms a frame). Set before NumPy is first imported.
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _one_thread() -> None:
    import os

    for name in _THREAD_VARIABLES:
        os.environ.setdefault(name, "1")


def _serve(args: argparse.Namespace) -> int:
    _one_thread()
    from grasper.commands import run_serve

    return run_serve(args)


def _query(args: argparse.Namespace) -> int:
    _one_thread()
    from grasper.commands import run_query

    return run_query(args)


def _library_flag(parser: argparse.ArgumentParser, help: str) -> None:
    parser.add_argument("--library", type=Path, default=None, metavar="LIB", help=help)


def register(sub: argparse._SubParsersAction) -> None:
    _, group = add_group(
        sub, "grasper", "the grasper: finds every taught object in a frame and sends HSR grasps over zenoh"
    )
    serve = group.add_parser(
        "serve",
        help="scene frames in (camera/*/rgbd), grasp results out (grasps/<camera_id>), the grasp queryable",
        description="Subscribe to every camera's frames and publish a grasp_result for each frame planned "
        "(the newest frame of each camera when they come faster than planning); answer grasp queries. "
        "The library is a local folder (--library) or the one `demograsp library serve` serves over zenoh "
        "(mirrored into --cache); new versions are picked up without a restart.",
    )
    _library_flag(serve, "library folder on this machine (default: the library served over zenoh)")
    serve.add_argument(
        "--cache",
        type=Path,
        default=None,
        metavar="DIR",
        help="without --library: local cache of the served library (default: the per-user grasper-cache)",
    )
    serve.add_argument("--frames", type=int, default=0, help="stop after planning N frames (0: never)")
    serve.add_argument("--duration", type=float, default=0.0, help="stop after S seconds (0: never)")
    add_config_flag(serve)
    add_json_flag(serve)
    add_transport_args(serve)
    serve.set_defaults(func=_serve)

    query = group.add_parser(
        "query",
        help="one grasp request: a saved frame or a camera's next frame; printed as a table or JSON",
        description="Plan grasps for one scene frame. With --library the pipeline runs in this process; "
        "otherwise the request goes to a running `demograsp grasper serve` over zenoh.",
    )
    source = query.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--frame", type=Path, metavar="FILE", help="a scene_frame message file (`demograsp sim scene --save-frame`)"
    )
    source.add_argument("--camera", metavar="ID", help="take the next frame published by camera ID")
    query.add_argument("--target", metavar="NAME", help="only this library object")
    _library_flag(query, "plan here against this library folder (default: ask the grasper service)")
    query.add_argument("--timeout", type=float, default=30.0, help="seconds to wait for a frame or an answer")
    add_config_flag(query)
    add_json_flag(query)
    add_transport_args(query)
    query.set_defaults(func=_query)
