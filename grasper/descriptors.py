"""The global shortlist: which library objects a cluster may be, before any local matching.

A cluster is one side of an object, so it is compared with views of each model, not with
the whole model (the idea of viewpoint feature histograms). At load time every model is
"seen" from ``views`` directions around it: the points facing that way and in front
(an orthographic z-buffer); each view's descriptor is the square-rooted mean of the
matcher's local feature histograms computed on those points alone, plus the view's two
extents across the viewing direction. A cluster gets the same from the camera's side.
The distance to a model is its closest view's, plus a colour term when both sides have
colours (a chromaticity histogram: the cans of the YCB set differ mostly by colour).

Ranking the library is one vector distance per view and model; only the ``shortlist``
best go on to local matching, so the expensive part does not grow with the library.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasper.config import DescriptorConfig

__all__ = [
    "ModelDescriptor",
    "ClusterDescriptor",
    "view_directions",
    "model_descriptor",
    "cluster_descriptor",
    "colour_histogram",
    "DescriptorIndex",
]


def _histogram(features: np.ndarray) -> np.ndarray:
    h = np.asarray(features, dtype=np.float64).mean(axis=0)
    total = h.sum()
    return np.sqrt(h / total) if total > 0 else h  # square root: Hellinger distance as Euclidean


def _extents(points: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """The two extents (m, descending) of ``points`` across ``direction`` (principal axes in that plane)."""
    d = direction / np.linalg.norm(direction)
    a = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(d, a)
    flat = np.stack([points @ a, points @ b], axis=1)
    flat -= flat.mean(axis=0)
    if len(flat) < 3:
        return np.zeros(2)
    _, _, vt = np.linalg.svd(flat, full_matrices=False)
    return np.sort(np.ptp(flat @ np.ascontiguousarray(vt.T), axis=0))[::-1]


def colour_histogram(rgb: np.ndarray | None, config: DescriptorConfig = DescriptorConfig()) -> np.ndarray | None:
    """Square-rooted chromaticity (r, g over r+g+b) histogram of bright enough colours, or None."""
    if rgb is None or len(rgb) == 0:
        return None
    c = np.asarray(rgb, dtype=np.float64)
    s = c.sum(axis=1)
    c, s = c[s >= config.min_brightness], s[s >= config.min_brightness]
    if len(c) < 10:
        return None
    n = config.colour_bins
    r = np.minimum((c[:, 0] / s * n).astype(int), n - 1)
    g = np.minimum((c[:, 1] / s * n).astype(int), n - 1)
    h = np.bincount(r * n + g, minlength=n * n).astype(np.float64)
    return np.sqrt(h / h.sum())


def view_directions(count: int) -> np.ndarray:
    """``count`` unit directions spread evenly over the sphere (Fibonacci lattice)."""
    i = np.arange(count) + 0.5
    z = 1.0 - 2.0 * i / count
    r = np.sqrt(1.0 - z * z)
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def _visible(points: np.ndarray, normals: np.ndarray, direction: np.ndarray, config: DescriptorConfig) -> np.ndarray:
    """Indices of the points seen from far along ``direction`` (facing it, and in front on a z-buffer)."""
    d = direction / np.linalg.norm(direction)
    facing = normals @ d > config.facing
    a = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(d, a)
    cell = config.view_cell_m
    u = np.floor(points @ a / cell).astype(np.int64)
    v = np.floor(points @ b / cell).astype(np.int64)
    key = (u - u.min()) * (v.max() - v.min() + 1) + (v - v.min())
    height = points @ d
    top = np.full(key.max() + 1, -np.inf)
    np.maximum.at(top, key[facing], height[facing])
    return np.flatnonzero(facing & (height >= top[key] - config.view_depth_m))


@dataclass(frozen=True)
class ModelDescriptor:
    """A model's view descriptors: (V, D) histograms, (V, 2) extents, and its colour histogram (or None)."""

    histograms: np.ndarray
    extents: np.ndarray
    colours: np.ndarray | None


@dataclass(frozen=True)
class ClusterDescriptor:
    """A cluster's descriptor: histogram, its two extents across the viewing direction, colour histogram."""

    histogram: np.ndarray
    extents: np.ndarray
    colours: np.ndarray | None


def model_descriptor(
    points: np.ndarray, normals: np.ndarray, colours, matcher, config: DescriptorConfig = DescriptorConfig()
) -> ModelDescriptor:
    """Descriptors of ``config.views`` views of a model cloud (object frame) with ``matcher``'s features."""
    hists, extents = [], []
    for d in view_directions(config.views):
        idx = _visible(points, normals, d, config)
        if len(idx) < 10:
            continue
        view = matcher.features(points[idx], normals[idx])
        if len(view.features) == 0:
            continue
        hists.append(_histogram(view.features))
        extents.append(_extents(view.points, d))
    return ModelDescriptor(np.asarray(hists), np.asarray(extents), colour_histogram(colours, config))


def cluster_descriptor(
    points: np.ndarray, features: np.ndarray, viewpoint: np.ndarray, colours, config: DescriptorConfig
) -> ClusterDescriptor:
    """The descriptor of a cluster cloud seen from ``viewpoint`` (same frame as the points)."""
    direction = np.asarray(viewpoint, dtype=np.float64) - points.mean(axis=0)
    return ClusterDescriptor(_histogram(features), _extents(points, direction), colour_histogram(colours, config))


class DescriptorIndex:
    """Every view of every model stacked, so ranking the library is a few array operations.

    Args:
        descriptors: one :class:`ModelDescriptor` per model, in model order.
        config: weights.
    """

    def __init__(self, descriptors, config: DescriptorConfig = DescriptorConfig()):
        self.config = config
        self.count = len(descriptors)
        hists = [d.histograms for d in descriptors if len(d.histograms)]
        self.histograms = np.concatenate(hists) if hists else np.zeros((0, 1))
        self.extents = np.concatenate([d.extents for d in descriptors if len(d.histograms)] or [np.zeros((0, 2))])
        self.owner = np.concatenate(
            [np.full(len(d.histograms), i) for i, d in enumerate(descriptors)] or [np.zeros(0, int)]
        ).astype(np.int64)
        n = config.colour_bins**2
        self.colours = np.zeros((self.count, n))
        self.has_colours = np.zeros(self.count, dtype=bool)
        for i, d in enumerate(descriptors):
            if d.colours is not None and len(d.colours) == n:
                self.colours[i], self.has_colours[i] = d.colours, True

    def distances(self, cluster: ClusterDescriptor) -> np.ndarray:
        """(M,) distance of the cluster to each model: its closest view, plus colour where both have it."""
        c = self.config
        out = np.full(self.count, np.inf)
        if len(self.histograms) and self.histograms.shape[1] == len(cluster.histogram):
            per_view = np.linalg.norm(self.histograms - cluster.histogram, axis=1)
            per_view += c.size_weight * np.abs(self.extents - cluster.extents).sum(axis=1)
            np.minimum.at(out, self.owner, per_view)
        if cluster.colours is not None:
            colour = np.linalg.norm(self.colours - cluster.colours, axis=1)
            out = out + c.colour_weight * np.where(self.has_colours, colour, 0.0)
        return out

    def shortlist(self, cluster: ClusterDescriptor, allowed=None) -> list[int]:
        """Indices of the ``shortlist`` models closest to the cluster, best first (``allowed``: a mask)."""
        d = self.distances(cluster)
        if allowed is not None:
            d = np.where(allowed, d, np.inf)
        order = np.argsort(d, kind="stable")[: self.config.shortlist]
        return [int(i) for i in order if np.isfinite(d[i])]
