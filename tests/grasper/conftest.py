"""Fixtures of the grasper tests: true-mesh records of the built-in objects (unit tests only,
never a benchmark figure) and head-camera frames of seeded sim scenes with their ground truth."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

BUILTINS = ("block", "duck", "lego", "mug")


@pytest.fixture(autouse=True, scope="session")
def _cache(tmp_path_factory):
    """Built-in object URDFs go to a fresh cache (never the user's); subprocesses inherit it."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DEMOGRASP_CACHE", str(tmp_path_factory.mktemp("cache")))
        yield


@dataclass
class Shot:
    """A frame and the truth about it: each object's T_base_object."""

    frame: object
    truth: dict[str, np.ndarray]


@pytest.fixture(scope="session")
def records():
    """True-mesh records of the four built-ins, by name (colours from rendered views)."""
    from tests.grasper.truemesh import true_mesh_records

    return {r.name: r for r in true_mesh_records(BUILTINS)}


def _shot(world, seed: int, objects, area=None) -> Shot:
    world.reset(seed=seed, area=area, objects=list(objects))
    T_base_world = np.linalg.inv(world.T_world_base)
    truth = {o.name: T_base_world @ world.scene.pose(o.name) for o in world.scene.objects}
    return Shot(world.capture(), truth)


@pytest.fixture(scope="session")
def shots():
    """Seeded head-camera frames: each built-in alone, and all four on the table."""
    from sim.world.world import SimWorld, WorldConfig

    with SimWorld(WorldConfig(objects=BUILTINS, seed=0)) as world:
        out = {name: _shot(world, 11 + i, [name], area=i % 3) for i, name in enumerate(BUILTINS)}
        out["all"] = _shot(world, 21, BUILTINS)
    return out


@pytest.fixture(scope="session")
def planner_factory(records):
    """``planner_factory(names, **config overrides) -> GraspPlanner`` over true-mesh records (models cached)."""
    from demograsp.config import merge
    from grasper.config import GrasperConfig
    from grasper.models import ModelCache
    from grasper.planner import GraspPlanner

    cache = ModelCache()

    def make(names=BUILTINS, overrides: dict | None = None):
        config = GrasperConfig.model_validate(merge(GrasperConfig().model_dump(), overrides or {}))
        return GraspPlanner([records[n] for n in names], config, cache=cache)

    return make


NO_IK = {"choose": {"ik_checks": 0}}  # service tests: the whole-body IK is tested on its own
