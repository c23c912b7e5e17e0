"""Table scenes: seeded placement in the right area, settled, apart, on the table."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pybullet as p
import pytest

from demograsp.errors import InputError, NotFoundError
from sim.commands.scene import add_scene_command
from sim.config import TableConfig
from sim.world.objects import builtin_objects, folder_objects, object_mesh, set_object_pose
from sim.world.scene import (
    SCENES,
    build_scene,
    create_world,
    scene_kind,
    table_area,
    trial_area,
)

TABLE = TableConfig()
TABLE_TOP_Z, TABLE_X, TABLE_Y, AREA_MARGIN_M = TABLE.top_z_m, TABLE.x_m, TABLE.y_m, TABLE.area_margin_m


@pytest.fixture
def world():
    client = create_world()
    yield client
    p.disconnect(client)


def _world_bounds(placed) -> np.ndarray:
    """(2, 3) world bounds of an object's visual mesh at its settled pose."""
    T = placed.T_world_object
    vertices = np.asarray(object_mesh(placed.spec).vertices) @ T[:3, :3].T + T[:3, 3]
    return np.stack([vertices.min(axis=0), vertices.max(axis=0)])


def _assert_settled_apart_on_table(scene):
    client, table = scene.client, scene.table_id
    bodies = [o.body_id for o in scene.objects]
    for i, a in enumerate(bodies):
        for b in bodies[i + 1 :]:
            depths = [pt[8] for pt in p.getClosestPoints(a, b, 0.0, physicsClientId=client)]
            assert min(depths, default=0.0) > -0.002, (scene.objects[i].name, "interpenetrates")
        assert p.getContactPoints(a, table, physicsClientId=client), f"{scene.objects[i].name} not touching the table"
        lo, hi = _world_bounds(scene.objects[i])
        assert lo[2] > TABLE_TOP_Z - 0.005, scene.objects[i].name
        assert TABLE_X[0] < lo[0] and hi[0] < TABLE_X[1] and TABLE_Y[0] < lo[1] and hi[1] < TABLE_Y[1]
        # settled means still
        v, w = p.getBaseVelocity(a, physicsClientId=client)
        assert np.linalg.norm(v) < 0.02 and np.linalg.norm(w) < 0.5, scene.objects[i].name


def test_areas_split_the_front_half_in_thirds():
    boxes = [table_area(k) for k in range(3)]
    for xmin, xmax, ymin, ymax in boxes:
        assert xmin == pytest.approx(TABLE_X[0] + AREA_MARGIN_M) and xmax == pytest.approx(1.0)
        assert ymin < ymax
    assert boxes[0][2] == pytest.approx(-0.5 + AREA_MARGIN_M) and boxes[2][3] == pytest.approx(0.5 - AREA_MARGIN_M)
    assert boxes[0][3] == pytest.approx(-1 / 6) == boxes[1][2] and boxes[1][3] == pytest.approx(1 / 6) == boxes[2][2]
    assert table_area(None) == (boxes[0][0], boxes[0][1], boxes[0][2], boxes[2][3])
    assert [trial_area(i) for i in range(5)] == [0, 1, 2, 0, 1]
    with pytest.raises(InputError, match="area 3"):
        table_area(3)


@pytest.mark.parametrize("area", [0, 1, 2])
def test_single_object_lands_in_its_area(area):
    mug = builtin_objects()["mug"]
    xmin, xmax, ymin, ymax = table_area(area)
    for seed in range(3):
        client = create_world()
        try:
            scene = build_scene(client, [mug], seed=seed, area=area)
            (placed,) = scene.objects
            lo, hi = _world_bounds(placed)
            cx, cy = (lo[:2] + hi[:2]) / 2
            # the footprint centre is sampled in the area; the mug's round footprint may turn a little
            assert xmin - 0.02 <= cx <= xmax + 0.02 and ymin - 0.02 <= cy <= ymax + 0.02, (seed, cx, cy)
            assert placed.T_world_object[2, 2] > 0.999, "the mug stands upright"
            _assert_settled_apart_on_table(scene)
        finally:
            p.disconnect(client)


def test_same_seed_same_scene_other_seed_other_scene():
    specs = list(builtin_objects().values())
    poses = []
    for seed in (7, 7, 8):
        client = create_world()
        try:
            poses.append(np.stack([o.T_world_object for o in build_scene(client, specs, seed=seed).objects]))
        finally:
            p.disconnect(client)
    np.testing.assert_allclose(poses[0], poses[1], atol=1e-9)
    assert np.abs(poses[0][:, :2, 3] - poses[2][:, :2, 3]).max() > 0.01


def test_builtin_objects_settle_apart(world):
    scene = build_scene(world, list(builtin_objects().values()), seed=1)
    assert scene.settle_steps > 0
    _assert_settled_apart_on_table(scene)


@pytest.mark.parametrize("seed", [0, 1])
def test_six_objects_settle_apart_on_the_table(world, ycb_dir, seed):
    ycb = folder_objects(ycb_dir)
    names = ["YcbPowerDrill", "YcbCrackerBox", "YcbMustardBottle", "YcbBanana", "YcbTomatoSoupCan", "YcbFoamBrick"]
    scene = build_scene(world, [ycb[n] for n in names], seed=seed)
    assert [o.name for o in scene.objects] == names
    _assert_settled_apart_on_table(scene)
    for placed in scene.objects:
        np.testing.assert_allclose(scene.pose(placed.name), placed.T_world_object, atol=2e-3)


def test_scene_pose_reads_the_physics(world):
    scene = build_scene(world, [builtin_objects()["block"]], seed=0, area=1)
    T = scene.pose("block")
    T[0, 3] += 0.05
    set_object_pose(world, scene.object_named("block").body_id, T)
    np.testing.assert_allclose(scene.pose("block"), T, atol=1e-6)
    assert scene.obstacle_ids(exclude="block") == [scene.table_id]
    with pytest.raises(NotFoundError, match="no object 'mug' in this scene; it holds block"):
        scene.object_named("mug")


def test_bad_scene_requests_are_input_errors(world):
    specs = builtin_objects()
    with pytest.raises(InputError, match="1 to 6 objects, got 0"):
        build_scene(world, [], seed=0)
    with pytest.raises(InputError, match="repeated: mug"):
        build_scene(world, [specs["mug"], specs["mug"]], seed=0)
    with pytest.raises(InputError, match="not one of 0, 1, 2"):
        build_scene(world, [specs["mug"]], seed=0, area=5)


def test_objects_that_do_not_fit_are_an_input_error(world, ycb_dir):
    ycb = folder_objects(ycb_dir)
    big = ["YcbPowerDrill", "YcbCrackerBox", "YcbMustardBottle", "YcbBanana", "YcbMasterChefCan", "YcbGelatinBox"]
    with pytest.raises(InputError, match="cannot place 6 objects .* without overlap"):
        build_scene(world, [ycb[n] for n in big], seed=0, area=0)


def test_scene_kinds_by_name(world):
    specs = builtin_objects()
    assert set(SCENES) >= {"single", "multi"}
    with pytest.raises(InputError, match="'single' takes 1 objects, got 2"):
        scene_kind("single").build(world, [specs["mug"], specs["duck"]], seed=0)
    scene = scene_kind("multi").build(world, [specs["mug"], specs["duck"]], seed=0)
    assert len(scene.objects) == 2
    with pytest.raises(NotFoundError, match="unknown scene kind 'stack'; choose one of single, multi"):
        scene_kind("stack")


def _cli(argv):
    parser = argparse.ArgumentParser()
    add_scene_command(parser.add_subparsers())
    args = parser.parse_args(["scene", *argv])
    return args.func(args)


def test_scene_command_prints_json_and_renders(tmp_path, capsys):
    out = tmp_path / "scene.png"
    assert _cli(["--objects", "mug,lego", "--seed", "3", "--json", "--out", str(out)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["seed"] == 3 and [o["name"] for o in report["objects"]] == ["mug", "lego"]
    for o in report["objects"]:
        assert o["position_m"][2] == pytest.approx(TABLE_TOP_Z, abs=0.01)
        assert np.array(o["T_world_object"]).shape == (4, 4)
    from PIL import Image

    assert Image.open(out).size == (640, 480)


def test_scene_command_table_and_errors(capsys):
    assert _cli(["--objects", "duck", "--area", "2"]) == 0
    assert "duck" in capsys.readouterr().out
    with pytest.raises(NotFoundError, match="unknown object 'duk'"):
        _cli(["--objects", "duk"])
    with pytest.raises(InputError, match="ending in .png"):
        _cli(["--objects", "duck", "--out", "scene.jpg"])
