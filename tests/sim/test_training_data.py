"""Training shapes and training images: hand-sized, hashed, never an evaluation object, seeded."""

from __future__ import annotations

import json

import numpy as np
import pybullet as p
import pytest

from demograsp.demo_folder import MASK_HAND, MASK_OBJECT, read_demo_folder
from demograsp.errors import InputError
from sim.commands.training_data import make_training_data
from sim.config import SimConfig
from sim.world.objects import load_object, object_mesh
from sim.world.training_objects import (
    evaluation_meshes,
    mesh_sha256,
    shape_mesh_bytes,
    training_shapes,
    training_spec,
    training_split,
)


@pytest.fixture(scope="module")
def shapes():
    return training_shapes(primitives_per_kind=3)


def test_training_shapes_are_hand_sized_and_load(shapes, client):
    picked = [shapes[0], shapes[500]] + [s for s in shapes if s.kind != "random_urdf"][::3]
    assert {s.kind for s in picked} == {"random_urdf", "box", "cylinder", "sphere", "capsule"}
    for shape in picked:
        spec = training_spec(shape)
        mesh = object_mesh(spec)
        assert max(mesh.extents) == pytest.approx(shape.longest_side_m, rel=0.01), shape.name
        assert mesh.bounds[0][2] == pytest.approx(0.0, abs=1e-4)  # resting on its frame
        load_object(client, spec, np.eye(4))
    assert p.getNumBodies(physicsClientId=client) == len(picked)


def test_generated_meshes_are_deterministic(shapes):
    again = training_shapes(primitives_per_kind=3)
    assert again == shapes
    box = next(s for s in shapes if s.kind == "box")
    assert mesh_sha256(shape_mesh_bytes(box)) == mesh_sha256(shape_mesh_bytes(box))
    assert b"vt " in shape_mesh_bytes(box)  # texture coordinates for textured training objects


def test_a_shape_sharing_an_evaluation_mesh_is_dropped(shapes):
    from sim.world.training_objects import TrainingShape

    # A "training shape" whose mesh is the duck's is not allowed into the split.
    duck = TrainingShape("sneaky", "random_urdf", "duck.obj", 0.1, (0.0, 0.0, 0.0))
    document, dropped = training_split(shapes[:20] + [duck])
    assert dropped == ["sneaky"] and "duck" in document["evaluation_objects"]
    assert len(document["shapes"]) == 20


def _small_sim() -> SimConfig:
    base = SimConfig()
    training = base.demonstrator.training.model_copy(update={"frames_per_shape": 2})
    return base.model_copy(update={"demonstrator": base.demonstrator.model_copy(update={"training": training})})


def _split_file(tmp_path, shapes, extra=()):
    document, _ = training_split(shapes)
    document["shapes"] += list(extra)
    path = tmp_path / "split.json"
    path.write_text(json.dumps(document))
    return path


def test_training_data_is_seeded_and_holds_hand_and_object(tmp_path, shapes):
    split = _split_file(tmp_path, shapes)
    kwargs = dict(seed=4, split_path=split, image_scale=0.25, sim=_small_sim())
    one = make_training_data(tmp_path / "one", 3, 2, workers=1, **kwargs)
    two = make_training_data(tmp_path / "two", 3, 2, workers=2, **kwargs)
    assert one["frames"] == {"train": 3, "val": 2} and one["task"] == "segmentation"
    subsets = {e["name"]: e["subset"] for e in json.loads(split.read_text())["shapes"]}
    assert [s["shape"] for s in one["samples"]] == [s["shape"] for s in two["samples"]]
    for sample in one["samples"]:
        assert subsets[sample["shape"]] == sample["subset"]
        folder = read_demo_folder(tmp_path / "one" / sample["folder"])
        other = read_demo_folder(tmp_path / "two" / sample["folder"])
        info, _ = folder.gt()
        assert info["training_shape"]["name"] == sample["shape"] and "appearance" in info
        for k in range(folder.frame_count):
            assert np.array_equal(folder.color(k), other.color(k))  # the same whatever the workers
            mask = folder.gt_mask(k)
            assert set(np.unique(mask)) <= {0, MASK_HAND, MASK_OBJECT} and (mask == MASK_HAND).any()
    assert json.loads((tmp_path / "one" / "manifest.json").read_text())["samples"] == one["samples"]


def test_a_shape_whose_mesh_cannot_be_read_is_passed_over(tmp_path, shapes):
    from dataclasses import asdict

    from sim.commands.training_data import _session

    broken = next(s for s in shapes if s.name == "random_urdf_168")  # its OBJ holds NaN vertices only
    others = [s for s in shapes if s.kind != "random_urdf"][:6]
    job = {
        "out": str(tmp_path),
        "subset": "train",
        "index": 0,
        "seed": 1,
        "shapes": [asdict(broken)] + [asdict(s) for s in others],
        "frames": 1,
        "image_scale": 0.25,
        "depth_noise": False,
        "sim": _small_sim().model_dump(mode="json"),
    }
    result = _session(job)
    assert result["shape"] in {s.name for s in others}  # the next shape that can be held
    assert read_demo_folder(tmp_path / result["folder"]).frame_count == 1
    assert result["failures"][0]["shape"] == "random_urdf_168" and "no triangles" in result["failures"][0]["why"]


def test_training_data_refuses_evaluation_meshes_and_bad_input(tmp_path, shapes):
    duck_path = evaluation_meshes()["duck"][0]
    entry = {
        "name": "random_urdf_x",
        "kind": "random_urdf",
        "mesh": "duck.obj",
        "longest_side_m": 0.1,
        "rpy": [0, 0, 0],
        "params_m": [],
        "sha256": mesh_sha256(duck_path.read_bytes()),
        "subset": "train",
    }
    split = _split_file(tmp_path, shapes[:5], [entry])
    with pytest.raises(InputError, match="random_urdf_x whose mesh is evaluation object duck"):
        make_training_data(tmp_path / "out", 2, 0, split_path=split, image_scale=0.25)
    with pytest.raises(InputError, match="--task 'depth'"):
        make_training_data(tmp_path / "out", 2, 0, task="depth")
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "x").write_text("mine")
    with pytest.raises(InputError, match="--out .*busy: exists"):
        make_training_data(tmp_path / "busy", 2, 0)
    assert not (tmp_path / "out").exists() and not (tmp_path / "out.partial").exists()


def test_some_training_objects_are_coloured_like_skin():
    from sim.commands.training_data import _object_colour
    from sim.demonstrator.appearance import draw_appearance, skin_rgba

    sim = SimConfig()
    cfg, app_cfg = sim.demonstrator.training, sim.demonstrator.appearance
    rng = np.random.default_rng(0)
    appearance = draw_appearance(7, config=app_cfg)
    palette = np.array([skin_rgba(t, app_cfg.skin_palette)[:3] for t in np.linspace(0, 1, 201)])

    def near_skin(rgb):
        return np.abs(palette - rgb).max(axis=1).min() <= cfg.skin_object_jitter + 1e-9

    always = cfg.model_copy(update={"skin_object_probability": 1.0})
    skin = [_object_colour(rng, always, appearance, app_cfg) for _ in range(200)]
    assert all(near_skin(c) for c in skin)
    own = np.asarray(appearance.skin_rgba[:3])
    assert 0.3 < np.mean([np.abs(c - own).max() <= cfg.skin_object_jitter + 1e-9 for c in skin]) < 0.8
    never = cfg.model_copy(update={"skin_object_probability": 0.0})
    drawn = [_object_colour(rng, never, appearance, app_cfg) for _ in range(200)]
    assert np.mean([near_skin(c) for c in drawn]) < 0.5  # random hues: mostly far from any skin
