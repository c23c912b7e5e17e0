"""One world implementation of the trial set-up: construction, resets, clean-up."""

from __future__ import annotations

import pybullet as p
import pytest

from demograsp.errors import InputError, NotFoundError
from sim.config import SceneConfig, SimConfig
from sim.world.world import SimWorld, WorldConfig


def _connections() -> set[int]:
    return {c for c in range(64) if p.isConnected(c)}


def test_a_world_constructed_directly_resets_and_closes():
    """``SimWorld(config).reset()`` once raised AttributeError after opening a client it never closed."""
    before = _connections()
    world = SimWorld(WorldConfig(objects=["block", "duck"], seed=5))
    assert world.client == -1 and _connections() == before  # nothing opened before the first reset
    world.reset()
    assert p.isConnected(world.client) and [o.name for o in world.scene.objects] == ["block", "duck"]
    world.reset(seed=9, objects=["duck"], area=2)
    assert [o.name for o in world.scene.objects] == ["duck"] and (world.scene.seed, world.scene.area) == (9, 2)
    assert len(_connections()) == len(before) + 1  # the old world was closed
    world.close()
    assert world.client == -1 and _connections() == before


def test_bad_worlds_fail_before_opening_anything():
    with pytest.raises(NotFoundError, match="teapot"):
        SimWorld(WorldConfig(objects=["teapot"]))
    with pytest.raises(InputError, match="image-scale"):
        SimWorld(WorldConfig(objects=["block"], image_scale=9.0))
    world = SimWorld(WorldConfig(objects=["block"]))
    with pytest.raises(InputError, match="not objects of this world"):
        world.reset(objects=["mug"])
    assert world.client == -1


def test_a_failed_reset_closes_its_physics_client():
    world = SimWorld(WorldConfig(objects=["block", "duck"]), SimConfig(scene=SceneConfig(max_objects=1)))
    before = _connections()
    with pytest.raises(InputError, match="holds 1 to 1 objects"):
        world.reset()
    assert world.client == -1 and _connections() == before


def test_frames_carry_the_camera_model():
    with SimWorld.create(WorldConfig(objects=["block"], image_scale=0.25)) as world:
        frame = world.capture()
    assert frame.intrinsics == world.intrinsics() and frame.intrinsics.width == frame.rgb.shape[1] == 160
