"""Shared zenoh transport flags and session configuration (one helper for every service).

Default: peer mode listening on loopback only (``tcp/127.0.0.1``, a free port), multicast
scouting on, so processes on one machine find each other and nothing on a shared robot
network can reach them. Across machines, say so explicitly: ``--listen tcp/0.0.0.0:7447``
on one side and ``--connect tcp/HOST:7447`` on the other, or a full ``--zenoh-config FILE``
(JSON5). Every session also bounds what it accepts to the protocol's message limit
(:mod:`demograsp.protocol.limits`), and gives a multi-megabyte message time to leave: a
publisher with congestion control DROP waits up to ``DROP_WAIT_US`` for room in a full
transmit queue, and up to ``FRAGMENT_DROP_WAIT_US`` for a fragment of a large message,
before dropping it (zenoh's defaults, 1 ms and 50 ms, can lose a fragmented multi-megabyte
message whenever a queue is full). Publishers whose messages must arrive (camera frames, grasp
results) use congestion control BLOCK instead (docs/protocol.md "Congestion").
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from demograsp.errors import InputError
from demograsp.keys import DEFAULT_NAMESPACE, validate_namespace

__all__ = ["add_transport_args", "zenoh_config_from_args", "make_zenoh_config", "open_session"]

_MODES = ("peer", "client", "router")
DROP_WAIT_US = 20_000  # transport/link/tx/queue/congestion_control/drop/wait_before_drop
FRAGMENT_DROP_WAIT_US = 1_000_000  # .../drop/max_wait_before_drop_fragments
DEFAULT_LISTEN = "tcp/127.0.0.1:0"  # loopback only, any free port: other machines cannot connect


def add_transport_args(parser: argparse.ArgumentParser) -> None:
    """Add ``--connect/--listen/--mode/--zenoh-config/--no-multicast/--namespace``."""
    g = parser.add_argument_group("zenoh transport")
    g.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to connect to, e.g. tcp/192.168.1.10:7447 (repeatable)",
    )
    g.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to listen on, e.g. tcp/0.0.0.0:7447 for other machines (repeatable; "
        f"default: {DEFAULT_LISTEN}, this machine only)",
    )
    g.add_argument("--mode", choices=_MODES, default=None, help="zenoh session mode (default: peer)")
    g.add_argument(
        "--zenoh-config",
        type=Path,
        default=None,
        metavar="FILE",
        help="zenoh JSON5 configuration file (flags above override it)",
    )
    g.add_argument(
        "--no-multicast", action="store_true", help="disable multicast scouting (use explicit --connect/--listen)"
    )
    g.add_argument(
        "--namespace", default=DEFAULT_NAMESPACE, help="key prefix demograsp/<namespace>/ (default: %(default)s)"
    )


def _check_endpoint(endpoint: str) -> str:
    proto, sep, rest = endpoint.partition("/")
    if not sep or proto not in ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream") or not rest:
        raise InputError(f"zenoh endpoint {endpoint!r}: expected PROTO/ADDRESS, e.g. tcp/127.0.0.1:7447")
    return endpoint


def make_zenoh_config(
    connect=(), listen=(), mode: str | None = None, config_file: Path | None = None, multicast: bool = True
):
    """Build a ``zenoh.Config`` from explicit settings; raises InputError on bad ones."""
    import zenoh

    from demograsp.protocol.limits import apply_payload_limits

    if config_file is not None:
        if not Path(config_file).is_file():
            raise InputError(f"--zenoh-config {config_file}: no such file")
        try:
            conf = zenoh.Config.from_file(str(config_file))
        except Exception as exc:  # zenoh raises its own error type for a bad file
            raise InputError(f"--zenoh-config {config_file}: not a valid zenoh config: {exc}") from None
    else:
        conf = zenoh.Config()
    if mode is not None:
        if mode not in _MODES:
            raise InputError(f"--mode {mode!r}: choose one of {', '.join(_MODES)}")
        conf.insert_json5("mode", json.dumps(mode))
    elif config_file is None:
        conf.insert_json5("mode", '"peer"')
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps([_check_endpoint(e) for e in connect]))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps([_check_endpoint(e) for e in listen]))
    elif config_file is None:
        conf.insert_json5("listen/endpoints", json.dumps([DEFAULT_LISTEN]))
    if not multicast:
        conf.insert_json5("scouting/multicast/enabled", "false")
    drop = "transport/link/tx/queue/congestion_control/drop"
    conf.insert_json5(f"{drop}/wait_before_drop", str(DROP_WAIT_US))
    conf.insert_json5(f"{drop}/max_wait_before_drop_fragments", str(FRAGMENT_DROP_WAIT_US))
    apply_payload_limits(conf)
    return conf


def zenoh_config_from_args(args: argparse.Namespace):
    """The ``zenoh.Config`` described by the flags of :func:`add_transport_args`."""
    validate_namespace(args.namespace)
    return make_zenoh_config(args.connect, args.listen, args.mode, args.zenoh_config, multicast=not args.no_multicast)


def open_session(conf):
    """Open a zenoh session, turning a failure to listen/connect into a clear InputError."""
    import zenoh

    try:
        return zenoh.open(conf)
    except Exception as exc:  # e.g. address in use, unreachable endpoint
        raise InputError(f"could not open a zenoh session: {exc}") from None
