"""A session configured with the payload limits drops an oversized query payload and keeps serving.

Real zenoh sessions on tcp/127.0.0.1 with multicast scouting off. The bound is set small
(1 MiB + zenoh's framing) so the oversized payload (8 MiB) stays cheap; the control run
shows the same exchange delivers it without the limits, so the test cannot pass vacuously.
"""

from __future__ import annotations

import threading
import time

import pytest
import zenoh

from demograsp.protocol.codec import MAX_MESSAGE_BYTES
from demograsp.protocol.limits import (
    MAX_RX_MESSAGE_BYTES,
    ZENOH_FRAMING_BYTES,
    apply_payload_limits,
    payload_limits_json5,
)
from demograsp.transport import make_zenoh_config

KEY = "demograsp/limitstest/echo"
BOUND = 1024 * 1024
OVERSIZED = 8 * 1024 * 1024


def test_limits_cover_every_legal_message():
    limits = payload_limits_json5()
    assert int(limits["transport/link/rx/max_message_size"]) == MAX_RX_MESSAGE_BYTES
    assert MAX_RX_MESSAGE_BYTES == MAX_MESSAGE_BYTES + ZENOH_FRAMING_BYTES
    assert limits["transport/shared_memory/enabled"] == "false"
    assert "transport/shared_memory/enabled" not in payload_limits_json5(shared_memory=True)
    with pytest.raises(ValueError, match="positive"):
        payload_limits_json5(0)


def _exchange(server_conf, client_conf, sizes: list[int], timeout: float = 2.0) -> tuple[list[bool], list[int]]:
    """Query ``KEY`` with payloads of ``sizes``; returns (answered per query, payload sizes the server saw)."""
    seen, lock = [], threading.Lock()

    def echo(query):
        with query:
            n = len(query.payload.to_bytes()) if query.payload is not None else 0
            with lock:
                seen.append(n)
            query.reply(KEY, str(n).encode())

    answered = []
    with zenoh.open(server_conf) as server, zenoh.open(client_conf) as client:
        queryable = server.declare_queryable(KEY, echo)
        deadline = time.monotonic() + 10
        while not any(r.ok for r in client.get(KEY, payload=b"hello", timeout=2)):  # until routed
            assert time.monotonic() < deadline, "the echo queryable never answered"
            time.sleep(0.1)
        for size in sizes:
            replies = list(client.get(KEY, payload=b"x" * size, timeout=timeout))
            answered.append(any(r.ok is not None and r.ok.payload.to_bytes() == str(size).encode() for r in replies))
        assert not server.is_closed()
        queryable.undeclare()
    with lock:
        return answered, [n for n in seen if n != len(b"hello")]


@pytest.mark.parametrize("client_pool", [None, 64 * 1024 * 1024])
def test_oversized_payload_is_dropped_and_the_server_keeps_answering(free_port, client_pool):
    """The client may even offer a shared-memory pool larger than the payload: the bound still holds."""
    endpoint = f"tcp/127.0.0.1:{free_port}"
    server = apply_payload_limits(make_zenoh_config(listen=[endpoint], multicast=False), max_message_bytes=BOUND)
    client = make_zenoh_config(connect=[endpoint], multicast=False)
    if client_pool is not None:  # a peer that does offer shared memory (ours turn it off by default)
        client.insert_json5("transport/shared_memory/enabled", "true")
        client.insert_json5("transport/shared_memory/transport_optimization/pool_size", str(client_pool))
    # 8 KiB is over zenoh's shared-memory threshold: a client with a pool would have set it up by then.
    answered, seen = _exchange(server, client, [8192, OVERSIZED, 2000])
    assert answered == [True, False, True]  # refused without a reply; the next query is answered
    assert seen == [8192, 2000]  # the oversized payload never reached the handler


def test_without_the_small_bound_the_same_payload_arrives(free_port):
    """Control: the default bound (the protocol's 64 MiB) lets the 8 MiB payload through."""
    endpoint = f"tcp/127.0.0.1:{free_port}"
    answered, seen = _exchange(
        make_zenoh_config(listen=[endpoint], multicast=False),
        make_zenoh_config(connect=[endpoint], multicast=False),
        [OVERSIZED],
    )
    assert answered == [True] and seen == [OVERSIZED]


def test_shared_memory_bypasses_the_bound(free_port):
    """Why the limits turn shared memory off: with it on, a local peer's large pool carries any size."""
    endpoint = f"tcp/127.0.0.1:{free_port}"
    server = apply_payload_limits(
        make_zenoh_config(listen=[endpoint], multicast=False), max_message_bytes=BOUND, shared_memory=True
    )
    server.insert_json5("transport/shared_memory/enabled", "true")  # make_zenoh_config turned it off
    client = make_zenoh_config(connect=[endpoint], multicast=False)
    client.insert_json5("transport/shared_memory/enabled", "true")
    client.insert_json5("transport/shared_memory/transport_optimization/pool_size", str(64 * 1024 * 1024))
    # The first one sets the pool up. Zenoh sets shared memory up asynchronously: in a long test
    # run the first oversized payload sometimes still goes by TCP (and is dropped), so it is
    # offered a few times; the bypass is shown when one of them arrives whole.
    answered, seen = _exchange(server, client, [8192] + [OVERSIZED] * 5, timeout=3.0)
    assert answered[0] and any(answered[1:]) and OVERSIZED in seen
