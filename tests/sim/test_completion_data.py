"""Completion training data: training shapes only, seeded, and targets that agree with what was seen."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from demograsp.errors import InputError
from demograsp.volume_grid import FREE, SURFACE
from sim.world.completion_samples import CompletionDataConfig, completion_sample, make_completion_data
from sim.world.training_objects import evaluation_meshes, mesh_sha256, training_shapes
from tests.sim.test_training_data import _split_file

SMALL = CompletionDataConfig(grid=16, views_per_turn=8)


def test_a_cast_demonstration_sees_part_of_the_shape_and_never_carves_into_it():
    mesh = trimesh.creation.cylinder(radius=0.035, height=0.12)
    cfg = CompletionDataConfig(full_turn_share=0.0, fraction=(0.4, 0.4))
    sample = completion_sample(mesh.vertices, mesh.faces, np.random.default_rng(0), cfg)
    observed, truth = sample["observed"], sample["occupancy"]
    assert sample["views"] == round(0.4 * cfg.views_per_turn) and 0.4 == sample["fraction"]
    seen = observed[SURFACE] > 0
    assert 0.2 < (seen & truth).sum() / truth.sum() < 0.8  # part of it seen, not all
    assert (observed[FREE] > 0)[truth].mean() < 0.01  # free space is carved outside the solid only
    assert observed[FREE].sum() > 0.3 * observed[FREE].size  # most of the space around it is seen empty


def test_completion_data_is_seeded_and_refuses_evaluation_meshes(tmp_path):
    shapes = training_shapes(primitives_per_kind=2)
    duck = evaluation_meshes()["duck"][0]
    sneaky = {
        "name": "random_urdf_x",
        "kind": "random_urdf",
        "mesh": "duck.obj",
        "longest_side_m": 0.1,
        "rpy": [0, 0, 0],
        "params_m": [],
        "sha256": mesh_sha256(duck.read_bytes()),
        "subset": "train",
    }
    with pytest.raises(InputError, match="random_urdf_x whose mesh is evaluation object duck"):
        make_completion_data(tmp_path / "bad", 2, 0, split_path=_split_file(tmp_path, shapes[:4], [sneaky]))
    assert not (tmp_path / "bad").exists() and not (tmp_path / "bad.partial").exists()
    split = _split_file(tmp_path, shapes[-8:])  # primitives only: quick
    a = make_completion_data(tmp_path / "a", 3, 1, seed=5, split_path=split, config=SMALL)
    b = make_completion_data(tmp_path / "b", 3, 1, seed=5, split_path=split, workers=2, config=SMALL)
    assert a["subsets"] == b["subsets"]
    for subset in ("train", "val"):
        x, y = np.load(tmp_path / "a" / f"{subset}.npz"), np.load(tmp_path / "b" / f"{subset}.npz")
        assert np.array_equal(x["observed"], y["observed"]) and np.array_equal(x["occupancy"], y["occupancy"])
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "mine.txt").write_text("keep me")
    with pytest.raises(InputError, match="busy: exists"):
        make_completion_data(tmp_path / "busy", 2, 0, split_path=split, config=SMALL)
    assert (tmp_path / "busy" / "mine.txt").read_text() == "keep me"
