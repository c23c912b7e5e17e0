"""teacher.mask_colour: the segmenter's hand / object boundary corrected by the demonstration's colours."""

from __future__ import annotations

import numpy as np
import pytest

from teacher.mask_colour import MaskColourConfig, relabel_by_colour

SKIN = (120, 75, 50)
SLEEVE = (60, 140, 70)
YELLOW = (225, 195, 40)


def _demo(object_rgb=YELLOW, frames=12, seed=0):
    """Frames of a hand (palm, sleeve) holding a disc before the palm, drifting across the image.

    Returns the colour images, the true labels and "segmenter" labels that call the disc hand
    but for a corner in two frames of three (as the shipped segmenter does a small object
    before the palm),
    and in half the others the palm right round the disc object.
    """
    rng = np.random.default_rng(seed)
    h, w = 60, 80
    colour = np.zeros((frames, h, w, 3), np.uint8)
    colour[:] = (200, 200, 210)  # the wall
    truth = np.zeros((frames, h, w), np.uint8)
    v, u = np.mgrid[0:h, 0:w]
    for t in range(frames):
        dx = t % 5
        sleeve = (v > 30) & (v < 44) & (u < 30 + dx)
        palm = (v > 18) & (v < 48) & (u >= 30 + dx) & (u < 52 + dx)
        disc = (v - 33) ** 2 + (u - 46 - dx) ** 2 < 8**2
        truth[t][sleeve | palm] = 1
        truth[t][disc] = 2
        colour[t][sleeve] = SLEEVE
        colour[t][palm] = SKIN
        colour[t][disc] = object_rgb
    gain = rng.uniform(0.85, 1.15, size=(frames, 1, 1, 1))  # the light changes a little
    colour = np.clip(colour * gain + rng.normal(0, 5, colour.shape), 0, 255).astype(np.uint8)
    labels = truth.copy()
    for t in range(frames):
        if t % 3:  # the object called hand, but for a corner of it
            labels[t][(truth[t] == 2) & ~((v < 29) & (u > 48 + dx))] = 1
        elif t % 2 == 0:  # the palm right round the disc called object
            ring = ((v - 33) ** 2 + (u - 46 - t % 5) ** 2 < 10**2) & (truth[t] == 1)
            labels[t][ring] = 2
    return colour, truth, labels


def _iou(labels, truth, value):
    a, b = labels == value, truth == value
    return (a & b).sum() / max((a | b).sum(), 1)


def test_an_object_called_hand_is_given_back_by_its_colour():
    colour, truth, labels = _demo()
    assert _iou(labels, truth, 2) < 0.5
    new, what = relabel_by_colour(colour, labels, MaskColourConfig())
    assert _iou(new, truth, 2) > 0.9 and _iou(new, truth, 1) > 0.95
    assert what.applied and what.to_object > 0.05
    assert (new == 0).sum() == (labels == 0).sum() and ((new == 0) == (labels == 0)).all()  # background stays
    assert (labels == _demo()[2]).all()  # the input is not changed


def test_an_object_coloured_like_the_hand_keeps_the_segmenters_labels():
    """Where the colours agree they say nothing: the segmenter's boundary stands."""
    colour, truth, labels = _demo(object_rgb=SKIN)
    new, what = relabel_by_colour(colour, labels, MaskColourConfig())
    moved = (new != labels).mean()
    assert moved < 0.002 and what.to_object < 0.02


def test_when_too_much_would_move_nothing_does():
    colour, _, labels = _demo()
    new, what = relabel_by_colour(colour, labels, MaskColourConfig(max_share=0.01))
    assert not what.applied and "refused" in what.why and (new == labels).all()


def test_a_direction_that_would_move_too_much_is_refused_and_the_other_stands():
    """Only one direction over ``max_share``: its moves are refused, the other's are kept (a duck
    whose object pixels the colours would give 31% to the hand still gets its hand pixels back).
    """
    colour, _, labels = _demo()
    _, full = relabel_by_colour(colour, labels, MaskColourConfig())
    assert full.to_object > 0 and full.to_hand > 0 and full.to_object != full.to_hand
    limit = (full.to_object + full.to_hand) / 2  # between the two: the larger one is refused
    new, what = relabel_by_colour(colour, labels, MaskColourConfig(max_share=limit))
    assert what.applied and "partly" in what.why
    moved = new != labels
    assert moved.any()
    if full.to_object > full.to_hand:  # hand -> object refused: only object pixels went to the hand
        assert what.to_object == 0 and what.to_hand == full.to_hand
        assert ((labels[moved] == 2) & (new[moved] == 1)).all()
    else:
        assert what.to_hand == 0 and what.to_object == full.to_object
        assert ((labels[moved] == 1) & (new[moved] == 2)).all()


def test_disabled_or_one_label_missing_changes_nothing():
    colour, _, labels = _demo()
    new, what = relabel_by_colour(colour, labels, MaskColourConfig(enabled=False))
    assert new is labels and not what.applied
    only_hand = np.where(labels == 2, 1, labels).astype(np.uint8)
    new, what = relabel_by_colour(colour, only_hand, MaskColourConfig())
    assert (new == only_hand).all() and not what.applied


def test_mismatched_shapes_are_refused():
    colour, _, labels = _demo()
    with pytest.raises(ValueError, match="does not match"):
        relabel_by_colour(colour[:3], labels)


def test_a_patch_coloured_like_the_object_apart_from_it_stays_hand():
    """Table beside the sleeve's end that the segmenter called hand, coloured like the object:
    the object is one piece in the hand, so the patch goes back (it fused into the record as
    a smear of table before)."""
    colour, truth, labels = _demo()
    colour[:, 50:56, 2:10] = YELLOW  # a patch at the sleeve's far end, called hand
    labels[:, 50:56, 2:10] = 1
    new, _ = relabel_by_colour(colour, labels, MaskColourConfig())
    assert (new[:, 50:56, 2:10] == 1).all()
    assert _iou(new, truth, 2) > 0.9
