"""Hand and object surface told apart by colour, beside the fitted hand.

The segmenter errs the same way in every frame, so the label consensus keeps its errors,
and the hand holds the object still, so they fuse into surface. Two kinds, both measured on
the simulated demonstrations:

- fingers called object are fused into the object volume where they held it, 15-18 mm
  above the object's own surface (a finger's thickness). Where the fitted hand is more than
  ``strip_radius_m`` off, :func:`teacher.hand_fit.on_hand_surface` misses them (13-27% of
  the banana's, foam brick's and lego's object points were such fingers);
- a small object held before the palm is called hand, and its surface is fused into the
  hand volume (the duck's record held 30% of its surface, within 5 mm).

Colour tells them apart. Each point's chromaticity is compared with two sets of samples:
the hand's (fused hand surface on the fitted hand) and the object's (object surface far
from the fitted hand). An object point near the fitted hand whose nearest samples are
nearly all the hand's is hand; a hand point away from the fitted hand, beside the object
surface, whose nearest samples are nearly all the object's is object. Where the object is
coloured like the hand, the two sets overlap: when too few samples of either kind are told
for their own by the others, nothing moves.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from demograsp.config import Section

__all__ = ["HandColourConfig", "hand_coloured_before_fit", "split_by_colour"]


class HandColourConfig(Section):
    """Settings of :func:`split_by_colour`.

    Attributes:
        radius_m: only object points this close to the fitted hand's surface may go (0: none do).
        away_m: only hand points farther than this from the fitted hand's surface may be object.
        object_near_m: and only those within this of the object surface (0: none are).
        hand_near_m: fused hand points this close to the fitted hand's surface are its colour samples.
        object_far_m: object points farther than this from the fitted hand are the object's
            samples; when fewer than ``min_samples`` are (a small object the hand wraps), the
            farthest ``object_far_share`` of the object points are.
        object_far_share: see ``object_far_m``.
        min_brightness: darker colours (r+g+b of 0-255 channels) say little about hue: they
            are no samples.
        min_samples: fewer samples of either kind and nothing is removed.
        max_samples: each kind is thinned (seeded) to at most this many, and both to the same count.
        neighbours: the nearest samples (in chromaticity) a point is judged by.
        min_hand_share: an object point is hand when at least this share of them are the
            hand's; a hand point is object when at least this share are the object's.
        min_told: and nothing moves unless at least this share of each kind's samples, each
            judged so by the others, is told for its own kind (the colours are apart): the
            soup can's and the dark hand's were told 0.75 and 0.77, the other eleven
            evaluation objects' 0.83-1.0.
        spacing_m: spacing of the samples of the fitted hand's surface that distances are taken to.
        seed: of the thinning and the surface samples: the same input gives the same mask.
        before_fit: also leave hand-coloured object points out of what the hand fit sees
            (:func:`hand_coloured_before_fit`, the same settings; the fused hand surface stands
            for the hand there).
    """

    radius_m: float = Field(0.025, ge=0.0, le=0.1)
    away_m: float = Field(0.008, ge=0.0, le=0.1)
    object_near_m: float = Field(0.04, ge=0.0, le=0.2)
    hand_near_m: float = Field(0.005, gt=0.0, le=0.05)
    object_far_m: float = Field(0.03, gt=0.0, le=0.2)
    object_far_share: float = Field(0.25, gt=0.0, lt=1.0)
    min_brightness: float = Field(60.0, ge=0.0, le=765.0)
    min_samples: int = Field(30, ge=1)
    max_samples: int = Field(3000, ge=10)
    neighbours: int = Field(15, ge=1)
    min_hand_share: float = Field(0.8, gt=0.5, le=1.0)
    min_told: float = Field(0.8, ge=0.0, le=1.0)
    spacing_m: float = Field(0.0015, gt=0.0002, le=0.02)
    seed: int = 0
    before_fit: bool = True


def _chroma(colors: np.ndarray) -> np.ndarray:
    c = np.asarray(colors, dtype=np.float64)
    return c[:, :2] / np.maximum(c.sum(axis=1, keepdims=True), 1.0)


def _bright(colors: np.ndarray, config: HandColourConfig) -> np.ndarray:
    return np.asarray(colors, dtype=np.float64).sum(axis=1) >= config.min_brightness


def _judge(colors, to_hand, hand_colors, hand_side, config: HandColourConfig):
    """A function giving each colour's share of hand samples among its nearest, or None where
    the two kinds' colours overlap.

    The hand's samples are ``hand_colors[hand_side]``; the object's, the object points
    farther than ``object_far_m`` from the hand (``to_hand``), or its farthest share. Both
    are thinned to the same count; each sample is judged by the others, and where too few
    of either kind are told for their own (a dark red can in a dark hand) it gives None.
    """
    from scipy.spatial import cKDTree

    far = to_hand > config.object_far_m
    if far.sum() < config.min_samples:
        far = to_hand >= np.quantile(to_hand, 1.0 - config.object_far_share)
    object_side = far & _bright(colors, config)
    m = min(int(hand_side.sum()), int(object_side.sum()), config.max_samples)
    if m < config.min_samples:
        return None
    rng = np.random.default_rng(config.seed)
    hand_samples = _chroma(hand_colors[rng.choice(np.flatnonzero(hand_side), m, replace=False)])
    object_samples = _chroma(colors[rng.choice(np.flatnonzero(object_side), m, replace=False)])
    samples = cKDTree(np.concatenate([hand_samples, object_samples]))  # the first m are the hand's
    k = min(config.neighbours, 2 * m - 1)
    _, own = samples.query(np.concatenate([hand_samples, object_samples]), k=k + 1)
    hand_votes = (np.asarray(own)[:, 1:] < m).mean(axis=1)
    told = min(
        float(np.mean(hand_votes[:m] >= config.min_hand_share)),
        float(np.mean(1.0 - hand_votes[m:] >= config.min_hand_share)),
    )
    if told < config.min_told:
        return None

    def hand_share(colours: np.ndarray) -> np.ndarray:
        if len(colours) == 0:
            return np.zeros(0)
        _, nearest = samples.query(_chroma(colours), k=k)
        return (np.asarray(nearest).reshape(len(colours), k) < m).mean(axis=1)

    return hand_share


def _near_and_hand_coloured(colors, to_hand, hand_share, config: HandColourConfig) -> np.ndarray:
    """Object points within ``radius_m`` of the hand whose nearest colour samples are nearly all the hand's."""
    hand_coloured = np.zeros(len(colors), dtype=bool)
    if config.radius_m > 0:
        near = np.flatnonzero(to_hand < config.radius_m)
        hand_coloured[near[hand_share(colors[near]) >= config.min_hand_share]] = True
    return hand_coloured


def hand_coloured_before_fit(
    points: np.ndarray,
    colors: np.ndarray | None,
    hand_points: np.ndarray,
    hand_colors: np.ndarray | None,
    config: HandColourConfig = HandColourConfig(),
) -> np.ndarray:
    """Which object points are hand by their colour, judged before the hand is fitted: (N,) bool.

    The object surface handed to the hand fit holds the fingers the segmenter called object
    (fingertips at the object's edge, in most frames): to the fit they are object surface on
    the true fingers, so its no-penetration and contact terms push the fingers off their true
    place (a thumb fitted 23 mm off on a validation shape, 1.2 mm with those points taken out).
    Here the fused hand surface itself stands for the hand: its bright points are the hand's
    colour samples, the object points farther than ``object_far_m`` from it the object's, and
    object points within ``radius_m`` of it whose nearest samples are nearly all the hand's are
    hand (the same rules as :func:`split_by_colour`; all False where the colours overlap or
    there are no colours).
    """
    n = len(points)
    if n == 0 or len(hand_points) == 0 or colors is None or hand_colors is None or config.radius_m <= 0:
        return np.zeros(n, dtype=bool)
    from scipy.spatial import cKDTree

    to_hand = cKDTree(hand_points).query(points)[0]
    hand_share = _judge(colors, to_hand, hand_colors, _bright(hand_colors, config), config)
    if hand_share is None:
        return np.zeros(n, dtype=bool)
    return _near_and_hand_coloured(colors, to_hand, hand_share, config)


def split_by_colour(
    points: np.ndarray,
    colors: np.ndarray | None,
    hand_points: np.ndarray,
    hand_colors: np.ndarray | None,
    hand_vertices: np.ndarray,
    hand_faces: np.ndarray,
    config: HandColourConfig = HandColourConfig(),
) -> tuple[np.ndarray, np.ndarray]:
    """Which object points are hand, and which hand points are object, by their colour.

    Args:
        points, colors: the fused object surface (model frame) and its RGB (0-255), (N, 3).
        hand_points, hand_colors: the fused hand surface (model frame) and its RGB, (H, 3).
        hand_vertices, hand_faces: the fitted hand's mesh (model frame).
        config: the settings.

    Returns:
        ``(hand_coloured, object_coloured)``: (N,) bool, the object points within
        ``radius_m`` of the fitted hand whose nearest samples are nearly all the hand's (to
        remove from the object); (H,) bool, the hand points farther than ``away_m`` from the
        fitted hand and within ``object_near_m`` of the object surface whose nearest samples
        are nearly all the object's (to add to it). Both all False when there are no colours,
        no fitted hand, or too few samples of either kind to judge by.
    """
    n, h = len(points), len(hand_points)
    none = (np.zeros(n, dtype=bool), np.zeros(h, dtype=bool))
    if n == 0 or h == 0 or colors is None or hand_colors is None or len(hand_faces) == 0:
        return none
    from scipy.spatial import cKDTree

    from teacher.hand_fit import hand_surface_samples

    tree = cKDTree(hand_surface_samples(hand_vertices, hand_faces, config.spacing_m, config.seed)[0])
    to_hand = tree.query(points)[0]
    hand_to_hand = tree.query(hand_points)[0]
    hand_side = (hand_to_hand < config.hand_near_m) & _bright(hand_colors, config)
    hand_share = _judge(colors, to_hand, hand_colors, hand_side, config)
    if hand_share is None:
        return none
    hand_coloured = _near_and_hand_coloured(colors, to_hand, hand_share, config)
    object_coloured = np.zeros(h, dtype=bool)
    if config.object_near_m > 0:
        off = (hand_to_hand > config.away_m) & (
            cKDTree(points).query(hand_points, distance_upper_bound=config.object_near_m)[0] < np.inf
        )
        off = np.flatnonzero(off)
        object_coloured[off[1.0 - hand_share(hand_colors[off]) >= config.min_hand_share]] = True
    return hand_coloured, object_coloured
