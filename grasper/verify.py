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
  counts every point; it must clear ``min_coverage_all_full`` (``min_coverage_all`` for a partial or short record).
- ``colour``: of the explained points bright enough to have a hue, the fraction whose
  chromaticity agrees with the model's nearest point (1 when the record has no colours).

- ``below``: the fraction of the model's points more than ``support_tolerance_m`` below the
  table top. An object stands on the table; a model pushed into it hides the part below
  from the camera (the table is in front of it there), so ``fit`` cannot see it: a
  banana-sized record posed half into the table explains a duck's cluster about as well
  as its own banana (coverage 0.83-0.9, fit 0.65-0.79, colour 0.75-0.8), with 8-25% of its
  points under the top; right poses leave at most a few per cent there (the records'
  stray points). Of a completed record only the surface the demonstration saw counts:
  completion's guess of the unseen sides is not where the object is (a soup can taught from a
  side grasp, completed 10-17 mm past its top, stood right side down with 7-19% of its points,
  all of the bulge, in the table, and was refused in 5 of 25 scenes).
- ``balance_m``: for an object standing alone on the table, how far (m) the model's centre,
  seen from above, lies inside the outline of the points it rests on (those within
  ``support_band_m`` of the table top, or of its lowest point when it floats a little):
  negative, the object would topple. Nothing holds a lone object up but the table, so a
  pose that would fall is not how it stands: a taught duck posed on a lego brick's cluster
  explained 82-88% of it at fit 0.93-0.99 and colour 0.94-0.99, its centre 1-3.4 mm
  outside its support, while the right poses of the benchmark's 60 single-object scenes
  had theirs 9.6 mm or more inside. Judged only where asked (``balance=True``: the cluster
  has no neighbour it could lean on) and for records of a whole turn (a partial record's
  centre is biased to the side it saw).

A wrong object (or none of the library's) leaves part of the cluster unexplained, pokes
into seen free space or into the table, or has the wrong colours where it lies; the pose
is accepted when each clears its limit and the product of fit, coverage and colour, the
score, clears ``min_score_full`` (``min_score`` for a partial or short record).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from grasper.config import VerifyConfig

__all__ = ["Verdict", "verify", "verify_many"]


@dataclass(frozen=True)
class Verdict:
    """Render-check result: ``fit``, ``coverage``, ``colour``, ``score`` (their product), pixels compared, accepted;
    ``coverage_all``, ``below`` and ``balance_m`` as the module says.
    """

    fit: float
    coverage: float
    colour: float
    score: float
    compared: int
    accepted: bool
    coverage_all: float = 0.0
    below: float = 0.0
    balance_m: float = math.inf  # inf: not judged


def _posed_many(T: np.ndarray, points: np.ndarray, *, move: bool = True) -> np.ndarray:
    """(S, N, 3): ``points`` turned (and with ``move``, moved) by each of the (S, 4, 4) poses, in one
    matrix product (N, 3) x (3, 3S).
    """
    S = len(T)
    R = np.ascontiguousarray(T[:, :3, :3].transpose(2, 0, 1)).reshape(3, 3 * S)  # column block s: R_s^T
    out = (np.asarray(points, dtype=np.float64) @ R).reshape(-1, S, 3)
    if move:
        out += T[:, :3, 3]
    return out.transpose(1, 0, 2)


def _fit_many(depth_m: np.ndarray, intrinsics, T: np.ndarray, posed: np.ndarray, model, config: VerifyConfig):
    """``fit`` and pixels compared per pose; ``posed``: (S, N, 3) the model's dense points in the camera frame.

    The z-buffers of all poses in one pass: each pose renders into its own box of pixels
    (the bounds of its projection), so no full image is allocated per pose.
    """
    S = len(T)
    normals = _posed_many(T, model.dense_normals, move=False)
    front = (np.einsum("snj,snj->sn", posed, normals) < 0) & (posed[..., 2] > 1e-3)
    observed = getattr(model, "dense_observed", None)
    weight = np.ones(posed.shape[1]) if observed is None else np.where(observed, 1.0, config.completed_weight)
    fits, compared = np.zeros(S), np.zeros(S, dtype=np.int64)
    pose, n = np.nonzero(front)
    if not len(pose):
        return fits, compared
    p, weight = posed[pose, n], weight[n]
    s = config.stride
    k = intrinsics
    h, w = depth_m.shape
    u = np.rint((k.fx * p[:, 0] / p[:, 2] + k.cx) / s).astype(np.int64)
    v = np.rint((k.fy * p[:, 1] / p[:, 2] + k.cy) / s).astype(np.int64)
    inside = (u >= 0) & (v >= 0) & (u * s < w) & (v * s < h)
    pose, u, v, z, weight = pose[inside], u[inside], v[inside], p[inside, 2], weight[inside]
    if not len(z):
        return fits, compared
    # each pose's own box of pixels, the boxes one after another
    u0, v0 = np.full(S, np.iinfo(np.int64).max), np.full(S, np.iinfo(np.int64).max)
    u1, v1 = np.full(S, -1), np.full(S, -1)
    np.minimum.at(u0, pose, u)
    np.minimum.at(v0, pose, v)
    np.maximum.at(u1, pose, u)
    np.maximum.at(v1, pose, v)
    cols = np.where(u1 >= u0, u1 - u0 + 1, 0)
    area = cols * np.where(v1 >= v0, v1 - v0 + 1, 0)
    start = np.concatenate([[0], np.cumsum(area)[:-1]])
    key = start[pose] + (v - v0[pose]) * cols[pose] + (u - u0[pose])
    rendered = np.full(int(area.sum()), np.inf)
    np.minimum.at(rendered, key, z)  # z-buffer: the nearest point of each pixel
    nearest = z <= rendered[key]
    pixel_weight = np.zeros_like(rendered)
    pixel_weight[key[nearest]] = weight[nearest]  # the weight of the point the pixel shows
    pixels, first = np.unique(key, return_index=True)
    r, wt, owner = rendered[pixels], pixel_weight[pixels], pose[first]
    measured = depth_m[v[first] * s, u[first] * s].astype(np.float64)
    seen = measured > 0
    r, measured, wt, owner = r[seen], measured[seen], wt[seen], owner[seen]
    tol = config.depth_tolerance_m + config.depth_tolerance_rel * r
    agree = np.abs(measured - r) <= tol
    violate = measured > r + tol
    compared = np.bincount(owner, agree | violate, minlength=S).astype(np.int64)
    good = np.bincount(owner, np.where(agree, wt, 0.0), minlength=S)
    total = good + np.bincount(owner, np.where(violate, wt, 0.0), minlength=S)
    fits = np.where(total > 0, good / np.where(total > 0, total, 1.0), 0.0)
    return fits, compared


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


_BALANCE_DIRECTIONS = 32  # the support outline's extent is taken in this many directions about the normal


def _balance(posed: np.ndarray, heights: np.ndarray, normal: np.ndarray, band_m: float) -> np.ndarray:
    """(S,): signed distance (m) of each posed model's centre, projected on the table, inside the
    convex outline of its points within ``band_m`` of the table top (of its lowest point if that
    is above the top); negative outside. The outline's extent is taken in evenly spaced
    directions (the distance then errs by at most 1 - cos(pi / directions), 0.5%).
    """
    a = np.cross(normal, [1.0, 0.0, 0.0])
    if np.linalg.norm(a) < 0.1:
        a = np.cross(normal, [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(normal, a)
    angles = np.linspace(0.0, 2 * np.pi, _BALANCE_DIRECTIONS, endpoint=False)
    directions = np.outer(np.cos(angles), a) + np.outer(np.sin(angles), b)  # (K, 3), in the table's plane
    out = np.empty(len(posed))
    for s in range(len(posed)):
        h = heights[s]
        support = posed[s][h <= max(float(h.min()), 0.0) + band_m]
        centre = posed[s].mean(axis=0)
        out[s] = float(np.min((support @ directions.T).max(axis=0) - directions @ centre))
    return out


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
    balance: bool = False,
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
            p above it is ``normal @ p + offset``), or None: then ``below`` and ``balance_m`` are not judged.
        balance: judge ``balance_m`` (the object stands alone: only the table can hold it up).
    """
    normals = None if cluster_normals is None else np.asarray(cluster_normals)[None]
    return verify_many(
        depth_m,
        intrinsics,
        np.asarray(T_camera_model, dtype=np.float64)[None],
        model,
        np.asarray(cluster_model, dtype=np.float64)[None],
        config,
        cluster_colours,
        normals,
        support_camera,
        balance,
    )[0]


def verify_many(
    depth_m: np.ndarray,
    intrinsics,
    T_camera_models: np.ndarray,
    model,
    cluster_models: np.ndarray,
    config: VerifyConfig = VerifyConfig(),
    cluster_colours: np.ndarray | None = None,
    cluster_normals: np.ndarray | None = None,
    support_camera: tuple[np.ndarray, float] | None = None,
    balance: bool = False,
) -> list[Verdict]:
    """:func:`verify` of S poses of one model at once: ``T_camera_models`` (S, 4, 4), ``cluster_models``
    (S, N, 3) the cluster's points in each pose's model frame, ``cluster_normals`` (S, N, 3) or None;
    the colours are the cluster's, shared. One verdict per pose, in order.
    """
    T = np.asarray(T_camera_models, dtype=np.float64)
    S, P = cluster_models.shape[:2]
    posed = _posed_many(T, model.dense)
    fits, compared = _fit_many(depth_m, intrinsics, T, posed, model, config)
    # one search serves both distances: explained (explained_m) and near enough to excuse (unseen_max_m)
    dist, idx = model.tree.query(
        np.asarray(cluster_models, dtype=np.float64).reshape(-1, 3),
        distance_upper_bound=max(config.explained_m, config.unseen_max_m),
    )
    dist, idx = dist.reshape(S, P), idx.reshape(S, P)
    explained = dist < config.explained_m
    coverage_all = explained.mean(axis=1) if P else np.zeros(S)
    unseen = None
    if cluster_normals is not None:
        unseen = _unseen(model, np.asarray(cluster_normals).reshape(-1, 3), config)
        unseen = None if unseen is None else unseen.reshape(S, P)
    if unseen is not None and config.unseen_max_m > 0 and not getattr(model, "partial", False):
        # a completed record puts a guess of its unseen sides where they are; a partial one has none
        unseen &= dist < config.unseen_max_m
    counted = ~unseen | explained if unseen is not None else np.ones((S, P), dtype=bool)
    counts = counted.sum(axis=1)
    coverage = np.where(counts > 0, explained.sum(axis=1) / np.maximum(counts, 1), 0.0)
    below, balances = np.zeros(S), np.full(S, math.inf)
    whole = not (getattr(model, "partial", False) or getattr(model, "short", False))
    if support_camera is not None and posed.shape[1]:
        normal, offset = support_camera
        heights = posed @ np.asarray(normal, dtype=np.float64) + float(offset)
        sunk = heights < -config.support_tolerance_m
        observed = getattr(model, "dense_observed", None)
        if observed is not None and bool(np.any(observed)):
            sunk = sunk[:, np.asarray(observed, dtype=bool)]  # completion's guess may poke into the table
        below = np.mean(sunk, axis=1)
        if balance and whole:
            balances = _balance(posed, heights, np.asarray(normal, dtype=np.float64), config.support_band_m)
    # a record of a whole turn (or from a mesh) is held to more than a partial or short one
    min_score, min_coverage_all = config.min_score_full, config.min_coverage_all_full
    if getattr(model, "partial", False) or getattr(model, "short", False):
        min_score, min_coverage_all = config.min_score, config.min_coverage_all
    if getattr(model, "partial", False):
        min_coverage = config.min_coverage_partial
    elif getattr(model, "short", False):
        min_coverage = config.min_coverage_short
    elif getattr(model, "fused", False):
        min_coverage = config.min_coverage_fused
    else:
        min_coverage = config.min_coverage
    out = []
    for s in range(S):
        fit, cover = float(fits[s]), float(coverage[s])
        colour = _colour(cluster_colours, model, idx[s], explained[s], config)
        score = fit * cover * colour
        accepted = (
            fit >= config.min_fit
            and cover >= min_coverage
            and coverage_all[s] >= min_coverage_all
            and colour >= config.min_colour
            and score >= min_score
            and below[s] <= config.max_below_support
            and balances[s] >= config.min_balance_m
        )
        out.append(
            Verdict(
                fit,
                cover,
                colour,
                score,
                int(compared[s]),
                bool(accepted),
                float(coverage_all[s]),
                float(below[s]),
                float(balances[s]),
            )
        )
    return out
