"""The segmenter: shipped weights, predictions on a rendered demonstration frame, errors, training."""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil

import numpy as np
import pytest

from demograsp.demo_folder import MASK_HAND, MASK_OBJECT, read_demo_folder
from demograsp.errors import FormatError, InputError, NotFoundError
from teacher.segmentation import (
    WEIGHTS_PATH,
    CropBox,
    Segmenter,
    SegmenterConfig,
    close_box,
    crop_box,
    refine_with_depth,
)
from teacher.segmenter_training import iou


@pytest.fixture(scope="module")
def segmenter() -> Segmenter:
    return Segmenter.load()


def _demo_frames(tmp_path_factory, name, grasp, seed, object_dirs=(), frames=1):
    """640x480 frames spread over one turn of a simulated demonstration of an evaluation object
    (drawn appearance): [(rgb, depth_m, true labels), ...].
    """
    from sim.demonstrator.recorder import DemoConfig, record_demo

    out = tmp_path_factory.mktemp("demo") / name
    fraction = 1.0 if frames > 1 else 0.125
    record_demo(
        DemoConfig(
            object_name=name, object_dirs=list(object_dirs), grasp=grasp, frames=8, fraction=fraction, seed=seed
        ),
        out,
    )
    folder = read_demo_folder(out)
    picked = range(0, folder.frame_count, max(folder.frame_count // frames, 1))[:frames]
    return [(folder.color(i), folder.depth_m(i), folder.gt_mask(i)) for i in picked]


def test_the_shipped_weights_are_what_the_manifest_says(segmenter):
    manifest = json.loads(WEIGHTS_PATH.with_suffix(".json").read_text())
    assert manifest["weights_sha256"] == hashlib.sha256(WEIGHTS_PATH.read_bytes()).hexdigest()
    assert WEIGHTS_PATH.stat().st_size == manifest["weights_bytes"] < 20 * 2**20
    assert {"training", "segmenter", "data", "validation", "machine", "trained_by"} <= set(manifest)
    # every training of the chain (make segmenter: seed 0, seed 1 from its weights, seed 2 from those with
    # the close look) on training shapes
    chain, step = [], manifest
    while step is not None:
        chain.append(step)
        step = step.get("initialised_from")
    assert [c["seed"] for c in chain] == [2, 1, 0]
    assert manifest["segmenter"]["close_look"] and "--close-look" in manifest["trained_by"]
    for c in chain:
        assert c["data"]["task"] == "segmentation" and f"--seed {c['seed']}" in c["data"]["made_by"]
        assert set(c["data"]["evaluation_objects_excluded"]) >= {"mug", "duck", "block", "lego"}
    assert manifest["validation"]["full_resolution"]["iou_object"] > 0.5
    assert all(p.device.type == "cpu" for p in segmenter.net.parameters())


@pytest.mark.parametrize("name,grasp,seed", [("mug", "side", 5), ("duck", "top", 6)])
def test_a_turn_of_an_evaluation_object_is_segmented(segmenter, tmp_path_factory, name, grasp, seed):
    """Six views over three quarters of a turn, as the teacher labels them: the network, then the
    demonstration's own colours (teacher.mask_colour). The thresholds guard against regressions; they are
    below the 0.90 target (benchmarks/segmentation_bench.py and teach_bench.py report per object). The
    network alone has a lower floor: on this mug's look (light skin, grey sleeve, teal brick wall) the
    shipped network calls much of the red mug hand (object IoU over all eight frames of the turn 0.44,
    the weights before it 0.59; over the six views here 0.50), which the colours put right (0.92 over
    the eight, 0.96 over the six).
    """
    from teacher.mask_colour import relabel_by_colour

    frames = _demo_frames(tmp_path_factory, name, grasp, seed, frames=6)
    network = []
    for rgb, depth, truth in frames:
        labels, confidence = segmenter.predict(rgb, depth)
        assert labels.shape == truth.shape and labels.dtype == np.uint8
        assert set(np.unique(labels)) <= {0, MASK_HAND, MASK_OBJECT}
        assert 0.0 < confidence <= 1.0
        network.append(labels)
    network = np.stack(network)
    truth = np.stack([t for _, _, t in frames])
    taught, _ = relabel_by_colour(np.stack([rgb for rgb, _, _ in frames]), network)
    assert iou(network, truth, MASK_OBJECT) > 0.3 and iou(network, truth, MASK_HAND) > 0.75
    assert iou(taught, truth, MASK_OBJECT) > 0.8 and iou(taught, truth, MASK_HAND) > 0.9


def test_the_close_look_changes_labels_only_in_its_square(segmenter, tmp_path_factory):
    """The second pass relabels the square about the first pass's object pixels, nothing outside it."""
    first = Segmenter(segmenter.net, segmenter.config.model_copy(update={"close_look": False}))
    looked = 0
    for rgb, depth, _ in _demo_frames(tmp_path_factory, "duck", "side", 8, frames=3):
        (plain, _), (closer, _) = first.predict(rgb, depth), segmenter.predict(rgb, depth)
        square = close_box(plain, crop_box(depth, segmenter.config), segmenter.config)
        if square is None:
            assert np.array_equal(plain, closer)
            continue
        looked += 1
        inside = np.zeros(plain.shape, bool)
        r0, c0 = max(int(np.floor(square.v0)), 0), max(int(np.floor(square.u0)), 0)
        inside[r0 : int(np.ceil(square.v0 + square.side)), c0 : int(np.ceil(square.u0 + square.side))] = True
        assert np.array_equal(plain[~inside], closer[~inside])
    assert looked > 0  # a duck in a hand is small: the segmenter looks closer


def test_the_close_square_is_about_the_object():
    config = SegmenterConfig()
    labels = np.zeros((480, 640), np.uint8)
    labels[200:250, 300:340] = MASK_OBJECT  # 50 rows x 40 columns
    labels[100:400, 340:360] = MASK_HAND
    labels[470, 10] = MASK_OBJECT  # a stray pixel does not widen it
    box = CropBox(100.0, 50.0, 400.0, 0.4, 0.9)
    square = close_box(labels, box, config)
    assert square.side == pytest.approx(50 * config.close_scale, rel=0.05)
    centre = (square.u0 + square.side / 2, square.v0 + square.side / 2)
    assert centre == pytest.approx((320, 225), abs=1)
    assert (square.near_m, square.far_m) == (0.4, 0.9)
    assert close_box(labels, CropBox(100.0, 50.0, 90.0, 0.4, 0.9), config) is None  # no closer than the crop
    assert close_box(np.zeros((480, 640), np.uint8), box, config) is None  # no object pixels


@pytest.mark.shared
def test_a_ycb_demonstration_frame_is_segmented(segmenter, tmp_path_factory, ycb_dir):
    [(rgb, depth, truth)] = _demo_frames(tmp_path_factory, "YcbMustardBottle", "side", 7, [ycb_dir])
    (labels, _), (again, _) = segmenter.predict_many([rgb, rgb], [depth, depth])
    assert np.array_equal(labels, again)
    assert iou(labels, truth, MASK_OBJECT) > 0.7 and iou(labels, truth, MASK_HAND) > 0.7


def test_an_empty_scene_has_no_hand_and_no_object(segmenter):
    rgb = np.full((120, 160, 3), 200, dtype=np.uint8)
    depth = np.full((120, 160), 2.0, dtype=np.float32)
    labels, confidence = segmenter.predict(rgb, depth)
    assert labels.shape == (120, 160) and (labels == 0).all() and confidence == 0.0


@pytest.mark.parametrize(
    "rgb,depth,match",
    [
        (np.zeros((48, 64, 3), np.float32), np.ones((48, 64), np.float32), "rgb must be uint8"),
        (np.zeros((48, 64), np.uint8), np.ones((48, 64), np.float32), r"rgb must be uint8 of shape \(H, W, 3\)"),
        (np.zeros((48, 64, 3), np.uint8), np.ones((48, 60), np.float32), r"depth must be \(H, W\) = \(48, 64\)"),
        (np.zeros((48, 64, 3), np.uint8), np.ones((48, 64), np.uint16), "depth must be float metres"),
        (np.zeros((8, 8, 3), np.uint8), np.ones((8, 8), np.float32), "too small"),
    ],
)
def test_bad_frames_are_input_errors(segmenter, rgb, depth, match):
    with pytest.raises(InputError, match=match):
        segmenter.predict(rgb, depth)


def test_bad_batches_are_input_errors(segmenter):
    rgb, depth = np.zeros((48, 64, 3), np.uint8), np.ones((48, 64), np.float32)
    with pytest.raises(InputError, match="2 colour images but 1 depth"):
        segmenter.predict_many([rgb, rgb], [depth])
    with pytest.raises(InputError, match="same size"):
        segmenter.predict_many([rgb, np.zeros((50, 64, 3), np.uint8)], [depth, np.ones((50, 64), np.float32)])


def test_the_crop_holds_the_nearest_things():
    depth = np.full((480, 640), 1.8, dtype=np.float32)
    depth[200:300, 250:330] = 0.5  # the hand and object
    depth[400:, :] = 0.0  # no readings
    box = crop_box(depth, SegmenterConfig())
    assert box.near_m == pytest.approx(0.5)
    assert box.u0 < 250 and box.u0 + box.side > 330 and box.v0 < 200 and box.v0 + box.side > 300
    assert box.side < 160


def test_depth_settles_the_boundary_against_the_background():
    import torch

    depth = np.full((40, 40), 1.5, dtype=np.float32)
    depth[10:30, 10:30] = 0.5  # the object, 20 x 20 pixels
    depth[10:30, 10] = 0.0  # a column the sensor lost at the edge
    logits = torch.zeros(3, 40, 40)
    logits[0] = 1.0
    logits[2] = 0.5  # of hand and object, the object is the likelier everywhere
    logits[2, 12:28, 12:32] = 2.0  # the network: two pixels short on three sides, two over on the right
    box = CropBox(0.0, 0.0, 40.0, 0.5, 1.0)
    refined = refine_with_depth(logits, depth, box, SegmenterConfig())
    truth = np.zeros((40, 40), np.uint8)
    truth[10:30, 11:30] = MASK_OBJECT
    assert np.array_equal(refined, truth)  # the lost column stays background, as the network said
    plain = refine_with_depth(logits, depth, box, SegmenterConfig(depth_refine=False))
    assert np.array_equal(plain, logits.argmax(0).numpy())


def test_weights_that_do_not_match_their_manifest_are_refused(tmp_path):
    with pytest.raises(NotFoundError, match="train-segmenter"):
        Segmenter.load(tmp_path / "none.pt")
    shutil.copy(WEIGHTS_PATH, tmp_path / "seg.pt")
    manifest = json.loads(WEIGHTS_PATH.with_suffix(".json").read_text())
    (tmp_path / "seg.json").write_text(json.dumps({**manifest, "weights_sha256": "0" * 64}))
    with pytest.raises(FormatError, match="not the manifest's"):
        Segmenter.load(tmp_path / "seg.pt")


def test_train_segmenter_makes_its_data_by_subprocess_and_is_reproducible(tmp_path, monkeypatch, capsys):
    from teacher.segmenter_training import add_train_segmenter_command

    monkeypatch.setenv("DEMOGRASP_CACHE", str(tmp_path / "cache"))
    parser = argparse.ArgumentParser()
    add_train_segmenter_command(parser.add_subparsers())
    tiny = ["--steps", "2", "--batch-size", "2", "--seed", "3", "--json"]
    args = parser.parse_args(
        ["train-segmenter", "--count", "2", "--val-count", "1", "--out", str(tmp_path / "a"), *tiny]
    )
    assert args.func(args) == 0
    data = next((tmp_path / "cache" / "training_data").iterdir())
    made = json.loads((data / "manifest.json").read_text())
    assert made["task"] == "segmentation" and made["frames"] == {"train": 2, "val": 1}
    args = parser.parse_args(["train-segmenter", "--data", str(data), "--out", str(tmp_path / "b"), *tiny])
    assert args.func(args) == 0
    capsys.readouterr()
    a, b = (json.loads((tmp_path / d / "segmenter.json").read_text()) for d in ("a", "b"))
    assert a["weights_sha256"] == b["weights_sha256"]  # same seed, same data: the same weights
    assert a["data"]["made_by"].startswith("demograsp sim make-training-data")
    trained = Segmenter.load(tmp_path / "b" / "segmenter.pt")
    labels, _ = trained.predict(np.zeros((60, 80, 3), np.uint8), np.ones((60, 80), np.float32))
    assert labels.shape == (60, 80)
    # a further training from those weights keeps where they came from
    more = ["--data", str(data), "--out", str(tmp_path / "c"), "--init", str(tmp_path / "b" / "segmenter.pt")]
    args = parser.parse_args(["train-segmenter", *more, "--learning-rate", "0.001", "--no-close-look", *tiny])
    assert args.func(args) == 0
    c = json.loads((tmp_path / "c" / "segmenter.json").read_text())
    assert b["segmenter"]["close_look"] and not c["segmenter"]["close_look"] and "--no-close-look" in c["trained_by"]
    assert c["initialised_from"]["weights_sha256"] == b["weights_sha256"] and b["initialised_from"] is None
    assert c["training"]["learning_rate"] == 0.001 and "--init" in c["trained_by"]
    assert c["weights_sha256"] != b["weights_sha256"]
    args = parser.parse_args(["train-segmenter", "--data", str(data), "--init", str(tmp_path / "none.pt"), *tiny])
    with pytest.raises(InputError, match="--init"):
        args.func(args)


def test_weights_from_before_the_close_look_are_used_without_it(tmp_path):
    """A manifest that predates the close look (no ``close_look`` key) means weights trained without it."""
    manifest = json.loads(WEIGHTS_PATH.with_suffix(".json").read_text())
    del manifest["segmenter"]["close_look"]
    shutil.copy(WEIGHTS_PATH, tmp_path / "segmenter.pt")
    (tmp_path / "segmenter.json").write_text(json.dumps(manifest))
    assert not Segmenter.load(tmp_path / "segmenter.pt").config.close_look
    assert Segmenter.load().config.close_look  # the shipped weights learned it
