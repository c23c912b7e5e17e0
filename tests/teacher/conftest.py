"""Fixtures for the teacher tests: one small recorded demonstration and its hand observation."""

from __future__ import annotations

import pytest

from tests.teacher.hand_observations import observation_from_demo, record

# One small side grasp of the mug: 60 frames at half resolution (a few seconds to record).
DEMO = {"object_name": "mug", "grasp": "side", "seed": 0, "frames": 60, "image_scale": 0.5}


@pytest.fixture(autouse=True, scope="session")
def _cache(tmp_path_factory):
    """Derived files (built-in object URDFs) go to a fresh cache, never the user's."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DEMOGRASP_CACHE", str(tmp_path_factory.mktemp("cache")))
        yield


@pytest.fixture(scope="session")
def demo_dir(tmp_path_factory, _cache):
    """A recorded simulated demonstration (with gt/)."""
    return record(tmp_path_factory.mktemp("demo") / "mug_side", **DEMO)


@pytest.fixture(scope="session")
def hand_observation(demo_dir):
    """(HandObservation, GroundTruth) fused from ``demo_dir`` with its gt masks and poses."""
    return observation_from_demo(demo_dir)
