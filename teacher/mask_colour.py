"""The segmenter's hand / object boundary corrected by the demonstration's own colours.

The segmenter errs the same way in many frames of one demonstration: a small object held
before the palm (a yellow duck in a dark hand) is called hand in most of them, however
unlike the hand it looks. Within one demonstration the hand keeps its look (one skin, one
sleeve, one light), so the frames themselves say which colours are the hand's: a colour
histogram of the pixels called hand and one of those called object, over every frame, and
each hand or object pixel goes to the label whose histogram holds its colour ``ratio`` times
more densely. The segmenter's labels are noisy training labels for that colour model, but
their errors are the smaller share of each label, so the model outvotes them; a few rounds,
each from the labels the round before left, take the contamination out of both histograms.

Only the hand / object boundary moves (background stays background, and nothing becomes
background); dark pixels (whose colour says little) keep the segmenter's label; a pixel moves
only where most of its neighbourhood moves too (no speckle); object pixels so added stay
only in pieces of the object mask that hold some of the segmenter's own object pixels (the
object is one thing in the hand: an orange table beside the sleeve's end, called hand and
coloured like a gold brick, stays hand). Where the object is coloured
like the hand (a red can in a dark hand), neither histogram holds the colour much more densely
than the other and nothing moves; and when more than ``max_share`` of a label would move,
the colour model, not the segmenter, is taken to be wrong that way, and none of that label's
pixels move (an object coloured like the skin of a hand mostly sleeve would otherwise take the
fingers; a brown can in a hand with a brown sleeve took the sleeve's lit side: 29% of the hand
pixels); the other label's moves stand (a duck whose object pixels would go 31% to the hand
still gets back the duck pixels called hand: object IoU 0.28 -> 0.79 on the grasper
benchmark's duck folder).

Measured by ``benchmarks/segmentation_bench.py`` (8 evaluation objects, 63 simulated
demonstrations of 30 frames): mean object IoU 0.71 -> 0.85, hand 0.89 -> 0.94, no object worse.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from demograsp.config import Section
from demograsp.demo_folder import MASK_HAND, MASK_OBJECT

__all__ = ["MaskColourConfig", "ColourRelabel", "relabel_by_colour"]


class MaskColourConfig(Section):
    """Settings of :func:`relabel_by_colour` (chosen on renders of training shapes, the segmenter's
    validation data of ``demograsp sim make-training-data``, never on evaluation objects).

    Attributes:
        enabled: correct the segmenter's masks by colour at all (``--masks`` never is).
        bins: histogram bins per RGB channel.
        sigma_bins: Gaussian smoothing of the histograms, in bins (colours near a seen one
            count as seen: the same surface under another light angle).
        ratio: a pixel goes to the other label when that label's histogram holds its colour
            at least this many times more densely (both normalised to sum 1).
        rounds: histogram-and-relabel rounds, each from the labels the round before left.
        min_brightness: pixels darker than this (r+g+b of 0-255 channels) keep their label.
        window_px: side of the neighbourhood a move must be supported in ...
        support: ... by at least this share of the pixels of the same label there moving too.
        max_share: when more than this share of the pixels of a label would move, none of them
            does (the colour model is taken to be wrong that way, not the segmenter); the other
            label's moves stand unless they exceed it too.
        pixel_stride: the histograms count every this-many-th pixel of a row and column.
    """

    enabled: bool = True
    bins: int = Field(16, ge=4, le=64)
    sigma_bins: float = Field(1.0, ge=0.0, le=8.0)
    ratio: float = Field(3.0, gt=1.0)
    rounds: int = Field(4, ge=1, le=20)
    min_brightness: float = Field(15.0, ge=0.0, le=765.0)
    window_px: int = Field(5, ge=1, le=31)
    support: float = Field(0.5, ge=0.0, le=1.0)
    max_share: float = Field(0.25, gt=0.0, le=1.0)
    pixel_stride: int = Field(2, ge=1, le=16)


class ColourRelabel:
    """What :func:`relabel_by_colour` did: shares of the segmenter's hand and object pixels moved.

    Attributes:
        applied: whether any pixel moved (False: disabled, too few pixels, or refused).
        to_object: share of the hand-labelled pixels that became object.
        to_hand: share of the object-labelled pixels that became hand.
        why: why nothing moved, or "".
    """

    def __init__(self, applied: bool, to_object: float = 0.0, to_hand: float = 0.0, why: str = ""):
        self.applied, self.to_object, self.to_hand, self.why = applied, to_object, to_hand, why

    def to_dict(self) -> dict:
        return {
            "applied": self.applied,
            "to_object": round(self.to_object, 4),
            "to_hand": round(self.to_hand, 4),
            "why": self.why,
        }


def _bin_index(rgb: np.ndarray, bins: int) -> np.ndarray:
    q = rgb.astype(np.int32) * bins // 256
    return (q[..., 0] * bins + q[..., 1]) * bins + q[..., 2]


def _boxes(labels: np.ndarray, pad: int) -> list[tuple[int, int, int, int] | None]:
    """Per frame the bounding box (rows, columns) of its hand and object pixels, grown by ``pad``."""
    h, w = labels.shape[1:]
    out = []
    for frame in labels:
        fg = frame > 0
        rows, cols = np.flatnonzero(fg.any(axis=1)), np.flatnonzero(fg.any(axis=0))
        if not len(rows):
            out.append(None)
            continue
        out.append(
            (max(rows[0] - pad, 0), min(rows[-1] + 1 + pad, h), max(cols[0] - pad, 0), min(cols[-1] + 1 + pad, w))
        )
    return out


def _density(index: np.ndarray, bins: int, sigma: float) -> np.ndarray:
    from scipy.ndimage import gaussian_filter

    counts = np.bincount(index, minlength=bins**3).astype(np.float64).reshape(bins, bins, bins)
    if sigma > 0:
        counts = gaussian_filter(counts, sigma)
    return (counts / max(counts.sum(), 1e-12)).reshape(-1)


def _keep_object_pieces(original: np.ndarray, current: np.ndarray, boxes) -> None:
    """Object pixels the colours added stay only in pieces of the object mask that hold some of
    the segmenter's own object pixels: the object is one thing in the hand, and a patch of the
    table beside the sleeve's far end that the segmenter called hand, coloured like the object
    (an orange table, a gold brick), goes back. In place.
    """
    from scipy.ndimage import label

    for t, box in enumerate(boxes):
        if box is None:
            continue
        r0, r1, c0, c1 = box
        now, before = current[t, r0:r1, c0:c1], original[t, r0:r1, c0:c1]
        added = (now == MASK_OBJECT) & (before == MASK_HAND)
        if not added.any():
            continue
        pieces, _ = label(now == MASK_OBJECT)
        own = np.unique(pieces[before == MASK_OBJECT])
        now[added & ~np.isin(pieces, own[own > 0])] = MASK_HAND


def relabel_by_colour(
    color: np.ndarray, labels: np.ndarray, config: MaskColourConfig = MaskColourConfig()
) -> tuple[np.ndarray, ColourRelabel]:
    """The masks with hand and object pixels moved to the label their colour says (see the module).

    Args:
        color: (N, H, W, 3) uint8, the demonstration's frames.
        labels: (N, H, W) uint8, 0 background, 1 hand, 2 object (the segmenter's).
        config: the settings.

    Returns:
        ``(labels, what)``: new (N, H, W) labels (the input is not changed) and what moved.
    """
    from scipy.ndimage import uniform_filter

    labels = np.asarray(labels)
    if not config.enabled:
        return labels, ColourRelabel(False, why="disabled")
    color = np.asarray(color)
    if color.shape[:3] != labels.shape or color.shape[-1] != 3:
        raise ValueError(f"relabel_by_colour: colour {color.shape} does not match labels {labels.shape}")
    boxes = _boxes(labels, config.window_px)
    crops = []  # per frame: (box, bin index, bright) of the box; computed once
    for frame_rgb, box in zip(color, boxes):
        if box is None:
            crops.append(None)
            continue
        r0, r1, c0, c1 = box
        rgb = frame_rgb[r0:r1, c0:c1]
        crops.append((_bin_index(rgb, config.bins), rgb.astype(np.int32).sum(axis=-1) >= config.min_brightness))
    original = labels
    current = labels.copy()
    s = config.pixel_stride
    n_hand = int((original == MASK_HAND).sum())
    n_object = int((original == MASK_OBJECT).sum())
    if n_hand == 0 or n_object == 0:
        return original, ColourRelabel(False, why="the segmenter found no hand or no object pixels")
    for _ in range(config.rounds):
        samples = {MASK_HAND: [], MASK_OBJECT: []}
        for t, crop in enumerate(crops):
            if crop is None:
                continue
            r0, r1, c0, c1 = boxes[t]
            index, bright = crop[0][::s, ::s], crop[1][::s, ::s]
            lab = current[t, r0:r1, c0:c1][::s, ::s]
            for value in samples:
                samples[value].append(index[(lab == value) & bright])
        hand = _density(np.concatenate(samples[MASK_HAND]), config.bins, config.sigma_bins)
        obj = _density(np.concatenate(samples[MASK_OBJECT]), config.bins, config.sigma_bins)
        eps = 1e-6
        ratio = (obj + eps) / (hand + eps)  # > 1: the object's colour
        # each frame's moves come from its own labels and this round's histograms: in place
        for t, crop in enumerate(crops):
            if crop is None:
                continue
            r0, r1, c0, c1 = boxes[t]
            index, bright = crop
            lab = current[t, r0:r1, c0:c1]
            r = ratio[index]
            moves = []
            for value, other, wants in (
                (MASK_HAND, MASK_OBJECT, r > config.ratio),
                (MASK_OBJECT, MASK_HAND, r < 1.0 / config.ratio),
            ):
                mine = lab == value
                move = mine & bright & wants
                if config.window_px > 1 and move.any():  # the share of the label's pixels about it that move
                    rows, cols = np.flatnonzero(move.any(axis=1)), np.flatnonzero(move.any(axis=0))
                    pad = config.window_px // 2 + 1  # the windows of every candidate lie inside this part
                    part = np.s_[max(rows[0] - pad, 0) : rows[-1] + 1 + pad, max(cols[0] - pad, 0) : cols[-1] + 1 + pad]
                    movers = uniform_filter(move[part].astype(np.float32), config.window_px, mode="constant")
                    mine_near = uniform_filter(mine[part].astype(np.float32), config.window_px, mode="constant")
                    move[part] &= movers >= config.support * mine_near
                moves.append((move, other))
            for move, other in moves:
                lab[move] = other
    _keep_object_pieces(original, current, boxes)
    to_object = float(((original == MASK_HAND) & (current == MASK_OBJECT)).sum() / n_hand)
    to_hand = float(((original == MASK_OBJECT) & (current == MASK_HAND)).sum() / n_object)
    over_object, over_hand = to_object > config.max_share, to_hand > config.max_share
    if over_object and over_hand:
        return original, ColourRelabel(
            False,
            to_object,
            to_hand,
            f"refused: {max(to_object, to_hand):.0%} of one label would move (over {config.max_share:.0%})",
        )
    if over_object or over_hand:  # that direction is refused; the other one's moves stand
        kept = original.copy()
        if not over_object:
            kept[(original == MASK_HAND) & (current == MASK_OBJECT)] = MASK_OBJECT
        if not over_hand:
            kept[(original == MASK_OBJECT) & (current == MASK_HAND)] = MASK_HAND
        share, towards = (to_object, "object") if over_object else (to_hand, "hand")
        why = f"partly: {share:.0%} of one label would move to {towards} (over {config.max_share:.0%}), refused"
        return kept, ColourRelabel(True, 0.0 if over_object else to_object, 0.0 if over_hand else to_hand, why)
    return current, ColourRelabel(bool(to_object or to_hand), to_object, to_hand)
