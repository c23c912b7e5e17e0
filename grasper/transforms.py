"""Rigid transforms of point arrays, the one way the grasper moves points between frames.

The rotation is transposed into a contiguous copy first: ``points @ R.T`` with the
transposed view sends NumPy's matmul down OpenBLAS's threaded path, which took 60 ms
instead of 0.1 ms for 77k points on a loaded 2-core machine.
"""

from __future__ import annotations

import numpy as np

__all__ = ["transform", "rotate", "to_frame"]


def transform(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``T`` (4x4) applied to (N, 3) points."""
    T = np.asarray(T, dtype=np.float64)
    return np.asarray(points, dtype=np.float64) @ np.ascontiguousarray(T[:3, :3].T) + T[:3, 3]


def rotate(T: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """The rotation of ``T`` (4x4 or 3x3) applied to (N, 3) directions."""
    R = np.asarray(T, dtype=np.float64)[:3, :3]
    return np.asarray(vectors, dtype=np.float64) @ np.ascontiguousarray(R.T)


def to_frame(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N, 3) points expressed in the frame ``T`` (4x4, rigid) stands for: ``inv(T)`` applied, without the inverse."""
    T = np.asarray(T, dtype=np.float64)
    return (np.asarray(points, dtype=np.float64) - T[:3, 3]) @ np.ascontiguousarray(T[:3, :3])
