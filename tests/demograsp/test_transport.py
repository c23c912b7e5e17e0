"""Transport flags build a working zenoh config; bad flags are refused clearly."""

from __future__ import annotations

import argparse
import time

import pytest

from demograsp import keys
from demograsp.errors import InputError
from demograsp.transport import add_transport_args, make_zenoh_config, open_session, zenoh_config_from_args


def _args(argv):
    parser = argparse.ArgumentParser()
    add_transport_args(parser)
    return parser.parse_args(argv)


def test_two_sessions_talk_over_tcp_loopback(free_port):
    endpoint = f"tcp/127.0.0.1:{free_port}"
    a = open_session(zenoh_config_from_args(_args(["--listen", endpoint, "--no-multicast"])))
    b = open_session(zenoh_config_from_args(_args(["--connect", endpoint, "--no-multicast"])))
    try:
        got = []
        key = keys.errors("test")
        sub = b.declare_subscriber(key, lambda s: got.append(s.payload.to_bytes()))
        deadline = time.monotonic() + 5
        while not got and time.monotonic() < deadline:
            a.put(key, b"hello")
            time.sleep(0.05)
        assert got and got[0] == b"hello"
        sub.undeclare()
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--connect", "127.0.0.1:7447"], "expected PROTO/ADDRESS"),
        (["--namespace", "a/b"], "zenoh key token"),
        (["--zenoh-config", "/nonexistent.json5"], "no such file"),
    ],
)
def test_bad_transport_flags(argv, match):
    with pytest.raises(InputError, match=match):
        zenoh_config_from_args(_args(argv))


def test_bad_config_file(tmp_path):
    bad = tmp_path / "z.json5"
    bad.write_text("{ mode: 12 ")
    with pytest.raises(InputError, match="not a valid zenoh config"):
        make_zenoh_config(config_file=bad)


def test_keys_are_namespaced():
    assert keys.camera_rgbd("head") == "demograsp/default/camera/head/rgbd"
    assert keys.library_events("lab") == "demograsp/lab/library/events"
    with pytest.raises(InputError):
        keys.grasps("../x")


def test_default_listens_on_loopback_only_and_bounds_payloads():
    """A robot on a shared network is not reachable unless told to be (--listen)."""
    import json

    from demograsp.protocol.limits import MAX_RX_MESSAGE_BYTES

    conf = zenoh_config_from_args(_args([]))
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]
    assert json.loads(conf.get_json("transport/link/rx/max_message_size")) == MAX_RX_MESSAGE_BYTES
    wide = zenoh_config_from_args(_args(["--listen", "tcp/0.0.0.0:7447"]))
    assert json.loads(wide.get_json("listen/endpoints")) == ["tcp/0.0.0.0:7447"]


def test_two_default_sessions_on_one_machine_find_each_other():
    a = open_session(zenoh_config_from_args(_args([])))
    b = open_session(zenoh_config_from_args(_args([])))
    try:
        got = []
        key = keys.errors("scout")
        sub = b.declare_subscriber(key, lambda s: got.append(1))
        deadline = time.monotonic() + 10
        while not got and time.monotonic() < deadline:
            a.put(key, b"hello")
            time.sleep(0.05)
        assert got
        sub.undeclare()
    finally:
        a.close()
        b.close()
