"""Fixtures shared by every test package."""

from __future__ import annotations

import socket

import pytest

from demograsp.paths import shared_dir, ycb_dir as _ycb_dir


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
