"""Fixtures of the library tests: tiny synthetic records, a library in tmp_path, zenoh configs."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from library.store import Library
from library.synthetic import synthetic_grasp, synthetic_record

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def make_record():
    """Factory: ``make_record(name, seed, **kw)`` -> a small valid Record (box mesh, 300 points)."""
    return synthetic_record


@pytest.fixture
def make_grasp():
    return synthetic_grasp


@pytest.fixture
def library_dir(tmp_path) -> Path:
    return tmp_path / "lib"


@pytest.fixture
def lib(library_dir):
    with Library(library_dir) as library:
        yield library


@pytest.fixture
def two_object_library(library_dir, make_record):
    """A library with versions 1 (mug) and 2 (mug, drill)."""
    with Library(library_dir) as library:
        library.add(make_record("mug", 1))
        library.add(make_record("drill", 2))
        yield library


def zenoh_config(listen=(), connect=()):
    """Peer config on loopback with multicast scouting off (as zenoh-python's own tests do)."""
    from demograsp.transport import make_zenoh_config

    return make_zenoh_config(connect=list(connect), listen=list(listen), multicast=False)


def run_python(*args, timeout=60, **kw) -> subprocess.CompletedProcess:
    """Run ``python ARGS`` in the repo with the test's interpreter."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run(
        [sys.executable, *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout, **kw
    )
