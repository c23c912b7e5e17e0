"""Fixtures shared by every test package."""

from __future__ import annotations

import socket

import pytest

from demograsp.paths import shared_dir
from demograsp.paths import ycb_dir as _ycb_dir


def _required(path, what: str):
    if path is None:
        pytest.skip(f"needs {what} beside the checkout (or $DEMOGRASP_SHARED); absent on this machine")
    return path


@pytest.fixture
def ycb_dir():
    """The shared YCB object folder; skips the test when ../shared is absent."""
    return _required(_ycb_dir(), "../shared/objects/ycb")


@pytest.fixture
def shared():
    """The shared folder (KINEMATICS.md, objects); skips the test when absent."""
    return _required(shared_dir(), "../shared")


@pytest.fixture
def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _envelope(header_text: str, body: bytes = b"") -> bytes:
    import struct

    raw = header_text.encode()
    return b"DGM1" + struct.pack("<I", len(raw)) + raw + body


def hostile_payloads(valid: bytes, count: int = 200, seed: int = 7) -> list[bytes]:
    """Messages a hostile peer sends a service: the crafted headers that once killed
    `demograsp sim serve`, plus seeded byte mutations of a ``valid`` message."""
    import numpy as np

    array = '{{"name":"a","dtype":"uint8","shape":{shape},"offset":{offset},"nbytes":{nbytes}}}'
    crafted = [
        _envelope(
            '{"schema":1,"type":"grasp_command","fields":{},"arrays":['
            + array.format(shape="[4294967296,4294967296]", offset=0, nbytes=0)
            + "]}"
        ),
        _envelope(
            '{"schema":1,"type":"grasp_command","fields":{},"arrays":['
            + array.format(shape="[" + "1" + "0" * 30 + "]", offset=0, nbytes=0)
            + "]}"
        ),
        _envelope(
            '{"schema":1,"type":"grasp_command","fields":{},"arrays":['
            + array.format(shape="[4]", offset="1e999", nbytes=4)
            + "]}",
            b"abcd",
        ),
        _envelope('{"schema":1,"type":"grasp_command","fields":{"command_id":1' + "0" * 5000 + "}}"),
        _envelope('{"schema":true,"type":"grasp_command","fields":{}}'),
        b"",
        b"DGM1",
        b"not a message",
        bytes(range(256)),
    ]
    rng = np.random.default_rng(seed)
    mutated = []
    for _ in range(count):
        data = bytearray(valid)
        for _ in range(int(rng.integers(1, 8))):
            i = int(rng.integers(0, len(data)))
            data[i] = int(rng.integers(0, 256))
        if rng.random() < 0.2:
            data = data[: int(rng.integers(0, len(data)))]
        mutated.append(bytes(data))
    return crafted + mutated


@pytest.fixture
def hostile():
    """``hostile(valid_bytes) -> [payload, ...]`` (see :func:`hostile_payloads`)."""
    return hostile_payloads
