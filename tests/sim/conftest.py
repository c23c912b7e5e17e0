"""Fixtures for the sim tests."""

from __future__ import annotations

import pybullet as p
import pytest


@pytest.fixture(autouse=True, scope="session")
def _cache(tmp_path_factory):
    """Derived files (built-in object URDFs) go to a fresh cache, so the tests exercise
    writing them and never touch the user's cache; subprocesses inherit it."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DEMOGRASP_CACHE", str(tmp_path_factory.mktemp("cache")))
        yield


@pytest.fixture
def client():
    """A bare PyBullet physics client in DIRECT mode (no gravity, no ground)."""
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)
