"""Bounds on what a zenoh session accepts from the network, matching the protocol's message limit.

``decode`` refuses a message over ``MAX_MESSAGE_BYTES`` (64 MiB), but only after zenoh has
received and reassembled all of it: a peer sending 100 MiB (or 1 GiB, zenoh's default
bound) makes the service hold it in memory first. Zenoh can drop such a message while it
arrives instead:

- ``transport/link/rx/max_message_size`` bounds the defragmentation buffer of every link:
  a message larger than it is dropped fragment by fragment as it comes in (zenoh logs it and
  keeps the link; the querier gets no reply, only its own timeout). This is the bound.
- Shared memory bypasses that buffer: a peer on the same machine whose shared-memory pool
  is larger than the bound delivers any size through it. So a session that enforces the
  bound also turns shared memory off (``shared_memory=True`` keeps it, for a session that
  trusts its local peers and wants zero-copy frames).

Apply to a ``zenoh.Config`` before ``zenoh.open``::

    apply_payload_limits(conf)

Checked with eclipse-zenoh 1.10 (tests/demograsp/test_limits.py).
"""

from __future__ import annotations

import json

from demograsp.protocol.codec import MAX_MESSAGE_BYTES

__all__ = ["ZENOH_FRAMING_BYTES", "MAX_RX_MESSAGE_BYTES", "payload_limits_json5", "apply_payload_limits"]

ZENOH_FRAMING_BYTES = 1024 * 1024  # zenoh's own headers around our message: key, selector, attachment
MAX_RX_MESSAGE_BYTES = MAX_MESSAGE_BYTES + ZENOH_FRAMING_BYTES


def payload_limits_json5(max_message_bytes: int = MAX_MESSAGE_BYTES, shared_memory: bool = False) -> dict[str, str]:
    """The zenoh config insertions (key -> JSON5 value) that bound what a session receives.

    Args:
        max_message_bytes: the largest DemoGrasp message to accept (zenoh's framing is added).
        shared_memory: keep zenoh's shared-memory transport, which the bound does not cover.
    """
    if max_message_bytes <= 0:
        raise ValueError(f"max_message_bytes must be positive, got {max_message_bytes}")
    limits = {"transport/link/rx/max_message_size": json.dumps(max_message_bytes + ZENOH_FRAMING_BYTES)}
    if not shared_memory:
        limits["transport/shared_memory/enabled"] = "false"
    return limits


def apply_payload_limits(conf, max_message_bytes: int = MAX_MESSAGE_BYTES, shared_memory: bool = False):
    """Insert :func:`payload_limits_json5` into the ``zenoh.Config`` ``conf``; returns ``conf``."""
    for key, value in payload_limits_json5(max_message_bytes, shared_memory).items():
        conf.insert_json5(key, value)
    return conf
