"""The render check: does the posed model explain the depth image?

Two numbers, both in 0..1:

- ``fit``: the model's surface facing the camera is rendered (dense points, back faces
  culled, a z-buffer at a pixel stride) and compared with the measured depth. A pixel
  where the sensor saw *farther* than the model's surface means the model fills space
  the camera saw through: a violation. ``fit`` = agreeing / (agreeing + violating);
  pixels where something stands in front of the model, or without a reading, say nothing.
  A pixel showing surface that shape completion added (not seen by the demonstration)
  counts ``completed_weight`` of a seen one: completion is a guess, the seen surface is not.
- ``coverage``: the fraction of the cluster's points within ``explained_m`` of the posed model,
  of those it could explain: an unexplained point whose surface normal (turned into the
  model frame) is more than ``unseen_deg`` from every direction the record's demonstration
  saw faces a side the record holds no observation of, and is left out; for a completed
  record only within ``unseen_max_m`` of the model (completion put a guess of that side
  there: farther off, it is not a side the record missed). ``coverage_all``
  counts every point; it must clear ``min_coverage_all``.
- ``colour``: of the explained points bright enough to have a hue, the fraction whose
  chromaticity agrees with the model's nearest point (1 when the record has no colours).

- ``below``: the fraction of the model's points more than ``support_tolerance_m`` below the
  table top. An object stands on the table; a model pushed into it hides the part below
  from the camera (the table is in front of it there), so ``fit`` cannot see it: a
  banana-sized record posed half into the table explains a duck's cluster about as well
  as its own banana (coverage 0.83-0.9, fit 0.65-0.79, colour 0.75-0.8), with 8-25% of its
  points under the top; right poses leave at most a few per cent there (the records'
  stray points and completed wobble).

A wrong object (or none of the library's) leaves part of the cluster unexplained, pokes
into seen free space or into the table, or has the wrong colours where it lies; the pose
is accepted when each clears its limit and the product of fit, coverage and colour, the
score, clears ``min_score``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasper.config import VerifyConfig
from grasper.transforms import rotate, transform

__all__ = ["Verdict", "verify"]


@dataclass(frozen=True)
class Verdict:
    """Render-check result: ``fit``, ``coverage``, ``colour``, ``score`` (their product), pixels compared, accepted."""

    fit: float
    coverage: float
    colour: float
    score: float
    compared: int
    accepted: bool
    coverage_all: float = 0.0
    below: float = 0.0


def _fit(depth_m: np.ndarray, intrinsics, T_camera_model, p: np.ndarray, model, config: VerifyConfig) -> tuple:
    """``p``: the model's dense points posed in the camera frame."""
    n = rotate(T_camera_model, model.dense_normals)
    front = (np.einsum("ij,ij->i", p, n) < 0) & (p[:, 2] > 1e-3)
    observed = getattr(model, "dense_observed", None)
    weight = np.ones(len(p)) if observed is None else np.where(observed, 1.0, config.completed_weight)
    p, weight = p[front], weight[front]
    if not len(p):
        return 0.0, 0
    s = config.stride
    k = intrinsics
    h, w = depth_m.shape
    u = np.rint((k.fx * p[:, 0] / p[:, 2] + k.cx) / s).astype(np.int64)
    v = np.rint((k.fy * p[:, 1] / p[:, 2] + k.cy) / s).astype(np.int64)
    inside = (u >= 0) & (v >= 0) & (u * s < w) & (v * s < h)
    u, v, z, weight = u[inside], v[inside], p[inside, 2], weight[inside]
    if not len(z):
        return 0.0, 0
    cols = (w + s - 1) // s
    key = v * cols + u
    rendered = np.full(((h + s - 1) // s) * cols, np.inf)
    np.minimum.at(rendered, key, z)  # z-buffer: the nearest point of each pixel
    nearest = z <= rendered[key]
    pixel_weight = np.zeros_like(rendered)
    pixel_weight[key[nearest]] = weight[nearest]  # the weight of the point the pixel shows
    pixels = np.unique(key)
    r, wt = rendered[pixels], pixel_weight[pixels]
    measured = depth_m[(pixels // cols) * s, (pixels % cols) * s].astype(np.float64)
    seen = measured > 0
    r, measured, wt = r[seen], measured[seen], wt[seen]
    tol = config.depth_tolerance_m + config.depth_tolerance_rel * r
    agree = np.abs(measured - r) <= tol
    violate = measured > r + tol
    compared = int(agree.sum() + violate.sum())
    total = float(wt[agree].sum() + wt[violate].sum())
    return (float(wt[agree].sum()) / total if total > 0 else 0.0), compared


def _chroma(rgb: np.ndarray, min_brightness: float) -> tuple[np.ndarray, np.ndarray]:
    rgb = np.asarray(rgb, dtype=np.float64)
    s = rgb.sum(axis=1)
    return rgb[:, :2] / np.maximum(s, 1e-9)[:, None], s >= min_brightness


def _colour(cluster_colours, model, idx: np.ndarray, explained: np.ndarray, config: VerifyConfig) -> float:
    if cluster_colours is None or model.dense_colours is None or not explained.any():
        return 1.0
    seen, bright_s = _chroma(np.asarray(cluster_colours)[explained], config.min_brightness)
    ref, bright_m = _chroma(model.dense_colours[idx[explained]], config.min_brightness)
    both = bright_s & bright_m
    if both.sum() < config.min_colour_points:
        return 1.0  # too dark to tell
    return float(np.mean(np.linalg.norm(seen[both] - ref[both], axis=1) <= config.chroma_tolerance))


def _unseen(model, normals: np.ndarray, config: VerifyConfig) -> np.ndarray | None:
    """(N,) bool: normals farther than ``unseen_deg`` from every seen direction of the model."""
    tree = getattr(model, "seen_tree", None)
    if tree is None:
        return None
    chord = 2 * np.sin(np.radians(config.unseen_deg) / 2)
    dist, _ = tree.query(np.asarray(normals, dtype=np.float64), distance_upper_bound=chord)
    return ~np.isfinite(dist)


def verify(
    depth_m: np.ndarray,
    intrinsics,
    T_camera_model: np.ndarray,
    model,
    cluster_model: np.ndarray,
    config: VerifyConfig = VerifyConfig(),
    cluster_colours: np.ndarray | None = None,
    cluster_normals: np.ndarray | None = None,
    support_camera: tuple[np.ndarray, float] | None = None,
) -> Verdict:
    """Check a posed model against the depth image and its cluster.

    Args:
        depth_m: (H, W) metres, 0 = no reading.
        intrinsics: the frame's camera model.
        T_camera_model: the model's pose in the camera (optical) frame.
        model: a :class:`grasper.models.ObjectModel`.
        cluster_model: the cluster's points in the model frame.
        config: tolerances and thresholds.
        cluster_colours: (N, 3) RGB of those points, or None.
        cluster_normals: (N, 3) their unit normals in the model frame (facing the camera), or
            None: then every unexplained point counts against ``coverage``.
        support_camera: the table as (unit normal, offset) in the camera frame (the height of
            p above it is ``normal @ p + offset``), or None: then ``below`` is not judged.
    """
    posed = transform(T_camera_model, model.dense)
    fit, compared = _fit(depth_m, intrinsics, T_camera_model, posed, model, config)
    # one search serves both distances: explained (explained_m) and near enough to excuse (unseen_max_m)
    dist, idx = model.tree.query(cluster_model, distance_upper_bound=max(config.explained_m, config.unseen_max_m))
    explained = dist < config.explained_m
    coverage_all = float(np.mean(explained)) if len(cluster_model) else 0.0
    unseen = _unseen(model, cluster_normals, config) if cluster_normals is not None else None
    if unseen is not None and config.unseen_max_m > 0 and not getattr(model, "partial", False):
        # a completed record puts a guess of its unseen sides where they are; a partial one has none
        unseen &= dist < config.unseen_max_m
    counted = ~unseen | explained if unseen is not None else np.ones(len(explained), dtype=bool)
    coverage = float(explained.sum() / counted.sum()) if counted.any() else 0.0
    colour = _colour(cluster_colours, model, idx, explained, config)
    score = fit * coverage * colour
    below = 0.0
    if support_camera is not None and len(posed):
        normal, offset = support_camera
        heights = posed @ np.asarray(normal, dtype=np.float64) + float(offset)
        below = float(np.mean(heights < -config.support_tolerance_m))
    if getattr(model, "partial", False):
        min_coverage = config.min_coverage_partial
    elif getattr(model, "short", False):
        min_coverage = config.min_coverage_short
    elif getattr(model, "fused", False):
        min_coverage = config.min_coverage_fused
    else:
        min_coverage = config.min_coverage
    accepted = (
        fit >= config.min_fit
        and coverage >= min_coverage
        and coverage_all >= config.min_coverage_all
        and colour >= config.min_colour
        and score >= config.min_score
        and below <= config.max_below_support
    )
    return Verdict(fit, coverage, colour, score, compared, bool(accepted), coverage_all, below)
