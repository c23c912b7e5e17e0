"""``demograsp library pull``: mirror a served library into a local cache, over zenoh.

What a grasper on another machine does: fetch only the blobs it lacks (by hash), check
them, switch to the new version atomically; with ``--follow``, again on every
``library/events`` message.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

__all__ = ["add_pull_command"]


def _default_cache() -> Path:
    from demograsp.paths import user_data_dir

    return user_data_dir() / "library-cache"


def _line(report, elapsed_s: float) -> str:
    state = "switched to" if report.switched else "already at"
    return (
        f"{state} version {report.number} ({report.hash[:12]}): fetched {len(report.fetched)} blobs, "
        f"{report.fetched_bytes} bytes, {elapsed_s * 1000:.0f} ms"
    )


def _report_json(report, elapsed_s: float) -> dict:
    return {
        "version": report.number,
        "hash": report.hash,
        "switched": report.switched,
        "fetched_blobs": len(report.fetched),
        "fetched_bytes": report.fetched_bytes,
        "elapsed_s": elapsed_s,
    }


def _pull(args: argparse.Namespace) -> int:
    from demograsp.errors import InputError, NotFoundError
    from demograsp.transport import open_session, zenoh_config_from_args
    from library.remote import RemoteLibrary

    if args.duration < 0 or args.timeout <= 0:
        raise InputError("--duration must be >= 0 and --timeout > 0 (seconds)")
    with open_session(zenoh_config_from_args(args)) as session:
        remote = RemoteLibrary(session, args.cache, args.namespace, timeout_s=args.timeout)
        try:
            t0 = time.perf_counter()
            deadline = time.monotonic() + args.timeout
            while True:  # a fresh session may need a moment before the service answers
                try:
                    report = remote.sync()
                    break
                except NotFoundError:  # no route to the service yet, or none running
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(0.2)
            elapsed = time.perf_counter() - t0
            print(json.dumps(_report_json(report, elapsed)) if args.json else _line(report, elapsed), flush=True)
            if not args.follow:
                return 0
            remote.follow()
            seen, stop_at = report.number, time.monotonic() + args.duration if args.duration else None
            while stop_at is None or time.monotonic() < stop_at:
                if remote.wait_for(seen + 1, timeout_s=0.5):
                    view = remote.view()
                    seen = view.number
                    info = {"version": view.number, "hash": view.hash, "objects": sorted(view.names())}
                    print(
                        json.dumps(info)
                        if args.json
                        else f"now at version {view.number} ({view.hash[:12]}): {', '.join(info['objects']) or '-'}",
                        flush=True,
                    )
        except KeyboardInterrupt:
            pass
        finally:
            remote.close()
    return 0


def add_pull_command(cmds: argparse._SubParsersAction) -> None:
    from demograsp.cligroup import add_json_flag
    from demograsp.transport import add_transport_args

    p = cmds.add_parser(
        "pull",
        help="mirror a served library into a local cache (fetches only missing blobs)",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument(
        "--cache", type=Path, default=_default_cache(), metavar="DIR", help="local blob cache (default: %(default)s)"
    )
    p.add_argument("--follow", action="store_true", help="keep following library/events and switch on each")
    p.add_argument("--duration", type=float, default=0.0, help="with --follow: stop after S seconds (0: never)")
    p.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the service (default: 10)")
    add_json_flag(p)
    add_transport_args(p)
    p.set_defaults(func=_pull)
