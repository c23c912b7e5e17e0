"""Shape completion: the shipped weights, the loss, the merge that keeps what was seen, and training."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import torch
import trimesh

from demograsp.volume_grid import FREE, SURFACE
from teacher.completion import Completer, CompletionConfig, complete, focal_loss, merge


@pytest.fixture(scope="module")
def completer():
    return Completer.load()


def test_the_shipped_weights_load_and_run_on_a_tiny_grid(completer):
    manifest = completer.manifest
    assert manifest["weights_bytes"] <= 20 * 2**20 and manifest["grid"] % 16 == 0
    assert manifest["data"]["split"]["path"].endswith("split.json") and "seed" in manifest
    observed = np.zeros((2, 16, 16, 16), np.float32)
    observed[SURFACE, 6:10, 6:10, 6] = 1  # a seen patch, the rest unknown
    p = completer.predict(observed)
    assert p.shape == (16, 16, 16) and np.isfinite(p).all() and (0 <= p).all() and (p <= 1).all()


def test_the_mirrored_mean_does_not_depend_on_which_way_the_grid_faces(completer):
    """With ``flips`` a grid and its mirror image are completed alike (mirrored): no
    preference of the network for one side of the grid is left in the guess.
    """
    rng = np.random.default_rng(0)
    observed = np.zeros((2, 16, 16, 16), np.float32)
    observed[SURFACE, 4:12, 3:9, 5] = rng.random((8, 6)) < 0.8  # a seen patch, the rest unknown
    observed[1, :, :, :3] = 1  # free space in front of it
    p = completer.predict(observed, flips=True)
    for axis in range(3):
        q = completer.predict(np.flip(observed, axis=1 + axis).copy(), flips=True)
        assert np.allclose(np.flip(q, axis=axis), p, atol=1e-5)


def test_changed_weights_are_refused(tmp_path, completer):
    from demograsp.errors import FormatError
    from teacher.completion import WEIGHTS_DIR

    (tmp_path / "completion.json").write_text((WEIGHTS_DIR / "completion.json").read_text())
    torch.save({k: v + 1 for k, v in completer.net.state_dict().items()}, tmp_path / "completion.pt")
    with pytest.raises(FormatError, match="not the ones its manifest names"):
        Completer.load(tmp_path / "completion.pt")


def test_the_focal_loss_is_the_class_averaged_one_computed_by_hand():
    logits = torch.tensor([2.0, -1.0, 0.5, -3.0, 0.0])
    target = torch.tensor([1.0, 1.0, 0.0, 0.0, 0.0])
    p = [1 / (1 + math.exp(-v)) for v in logits.tolist()]
    positives = [-((1 - p[0]) ** 2) * math.log(p[0]), -((1 - p[1]) ** 2) * math.log(p[1])]
    negatives = [-(p[k] ** 2) * math.log(1 - p[k]) for k in (2, 3, 4)]
    by_hand = 0.5 * (sum(positives) / 2 + sum(negatives) / 3)
    assert float(focal_loss(logits, target)) == pytest.approx(by_hand, rel=1e-6)
    # only one class present: its mean alone, halved
    assert float(focal_loss(logits[2:], target[2:])) == pytest.approx(0.5 * sum(negatives) / 3, rel=1e-6)


def test_the_merge_keeps_seen_free_space_free_and_seen_surface_solid():
    rng = np.random.default_rng(0)
    p = rng.random((8, 8, 8)).astype(np.float32)
    observed = np.zeros((2, 8, 8, 8), np.float32)
    observed[SURFACE, 2] = 1
    observed[FREE, 5:] = 1
    field = merge(p, observed)
    assert (field[2] == 1).all() and (field[5:] == 0).all()
    assert np.array_equal(field[[0, 1, 3, 4]], p[[0, 1, 3, 4]])


@pytest.fixture(scope="module")
def half_seen_box():
    """A box seen through a third of a turn with a hand on it (the data maker's cast demonstration)."""
    from sim.world.completion_samples import CompletionDataConfig, completion_sample

    mesh = trimesh.creation.box((0.12, 0.07, 0.05))
    cfg = CompletionDataConfig(full_turn_share=0.0, fraction=(0.3, 0.3))
    return mesh, completion_sample(mesh.vertices, mesh.faces, np.random.default_rng(3), cfg), cfg


def test_completion_never_moves_or_removes_the_observed_surface(completer, half_seen_box):
    from scipy.spatial import cKDTree

    from demograsp.volume_grid import DepthView  # noqa: F401  (the views' type)

    _, sample, _ = half_seen_box
    points = sample["surface_points"]
    views = sample["depth_views"]
    result = complete(points, views, CompletionConfig(), completer)
    assert np.array_equal(result.observed, sample["observed"])  # the teacher builds the same input as the data
    solid = result.solid()
    assert solid[result.observed[SURFACE] > 0].all()  # every observed surface voxel stays solid
    assert not solid[result.observed[FREE] > 0].any()  # seen free space stays free
    if len(result.added_points):  # what is added lies away from the observed surface
        distance, _ = cKDTree(points).query(result.added_points)
        assert distance.min() > CompletionConfig().min_far_m
    assert 0.0 <= result.confidence <= 1.0


def test_completed_surface_taken_out_leaves_its_points_and_a_consistent_mesh(completer, half_seen_box):
    _, sample, _ = half_seen_box
    result = complete(sample["surface_points"], sample["depth_views"], CompletionConfig(), completer)
    assert len(result.added_points) > 10 and len(result.added_faces) > 10
    drop_point = np.arange(len(result.added_points)) % 3 == 0
    drop_vertex = result.added_vertices[:, 0] > np.median(result.added_vertices[:, 0])
    less = result.without(drop_point, drop_vertex)
    np.testing.assert_array_equal(less.added_points, result.added_points[~drop_point])
    np.testing.assert_array_equal(less.added_normals, result.added_normals[~drop_point])
    np.testing.assert_array_equal(less.added_vertices, result.added_vertices[~drop_vertex])
    kept = result.added_faces[(~drop_vertex)[result.added_faces].all(axis=1)]
    assert 0 < len(less.added_faces) == len(kept) < len(result.added_faces)
    np.testing.assert_array_equal(less.added_vertices[less.added_faces], result.added_vertices[kept])
    assert len(result.without(drop_point & False, drop_vertex & False).added_faces) == len(result.added_faces)


def test_completion_adds_the_unseen_side_of_a_box(completer, half_seen_box):
    """The shipped network, on a box seen from a third of the way round: it fills in more of the box."""
    from demograsp.volume_grid import mesh_occupancy
    from teacher.completion_training import grid_iou

    mesh, sample, _ = half_seen_box
    result = complete(sample["surface_points"], sample["depth_views"], CompletionConfig(), completer)
    truth = mesh_occupancy(sample["mesh_vertices"], mesh.faces, result.box)
    seen = result.observed[SURFACE] > 0
    completed = result.solid()
    assert (completed & truth).sum() > 1.5 * (seen & truth).sum()
    assert grid_iou(completed, truth) > grid_iou(seen, truth)


def test_train_completion_writes_weights_that_load(tmp_path):
    """A tiny run of the real command (data made by the sim's data maker, 2 steps): weights + manifest."""
    from sim.world.completion_samples import CompletionDataConfig, make_completion_data

    data = tmp_path / "data"
    made = make_completion_data(data, 4, 2, seed=1, config=CompletionDataConfig(grid=16, views_per_turn=8))
    assert made["subsets"]["train"]["samples"] == 4 and made["grid"] == 16
    split = json.loads(made["split"]["path"] and open(made["split"]["path"]).read())
    training = {e["name"] for e in split["shapes"] if e["subset"] == "train"}
    shapes = np.load(data / "train.npz")["shape"]
    assert set(shapes.tolist()) <= training  # only the split's training shapes
    out = tmp_path / "weights"
    done = subprocess.run(
        [sys.executable, "-m", "demograsp.cli", "teacher", "train-completion", "--data", str(data), "--out", str(out)]
        + ["--steps", "2", "--batch-size", "2", "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["validation"]["samples"] == 2
    loaded = Completer.load(out / "completion.pt")
    assert loaded.grid == 16 and loaded.manifest["training"]["steps"] == 2
    assert loaded.predict(np.zeros((2, 16, 16, 16), np.float32)).shape == (16, 16, 16)


def test_the_completed_field_is_meshed_closed_with_outward_normals():
    from demograsp.volume_grid import GridBox
    from teacher.completion import field_mesh

    box = GridBox((-0.05, -0.05, -0.05), 0.1 / 32, 32)
    field = (np.linalg.norm(box.centres(), axis=1) < 0.03).reshape(32, 32, 32).astype(np.float32)
    vertices, faces, normals = field_mesh(field, box)
    radius = np.linalg.norm(vertices, axis=1)
    assert abs(np.median(radius) - 0.03) < box.voxel_m  # the surface sits where the field crosses 0.5
    assert np.mean(np.sum(vertices * normals, axis=1) / radius) > 0.9  # normals point out
    tri = vertices[faces]
    outward = np.sum(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]) * tri.mean(axis=1), axis=1) > 0
    assert outward.all()  # counter-clockwise seen from outside
    assert trimesh.Trimesh(vertices, faces).is_watertight


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--steps", "0"], "--steps 0: input should be greater than or equal to 1"),
        (["--batch-size", "-2"], "--batch-size -2: input should be greater than or equal to 1"),
        (["--data", "/nonexistent/completion"], "--data /nonexistent/completion: no such folder"),
    ],
)
def test_train_completion_refuses_bad_flags_in_one_line(tmp_path, flags, message):
    from sim.world.completion_samples import CompletionDataConfig, make_completion_data

    data = tmp_path / "data"
    make_completion_data(data, 1, 0, seed=2, config=CompletionDataConfig(grid=16, views_per_turn=4))
    argv = ["--data", str(data), "--out", str(tmp_path / "w"), *flags]
    done = subprocess.run(
        [sys.executable, "-m", "demograsp.cli", "teacher", "train-completion", *argv],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "w").exists()
