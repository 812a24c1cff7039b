"""Support search with a KD-tree into padded arrays, so all later work is batched."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class Neighbourhood:
    """``index[i, :count[i]]`` are the nodes within ``radius`` of node ``i`` (itself first)."""

    index: np.ndarray  # (N, m) int, padded with the node itself
    mask: np.ndarray  # (N, m) bool
    radius: float

    @property
    def count(self) -> np.ndarray:
        return self.mask.sum(axis=1)

    @property
    def width(self) -> int:
        return self.index.shape[1]


def find_neighbours(points: np.ndarray, radius: float, workers: int = -1) -> Neighbourhood:
    """All nodes within ``radius`` (closed ball, relative tolerance 1e-9), sorted by distance.

    Only arrays are built (no per-node Python lists): the counts first, then a k-nearest query
    bounded by the radius, with k the largest count.
    """
    tree = cKDTree(points)
    r = radius * (1 + 1e-9)
    counts = tree.query_ball_point(points, r=r, return_length=True, workers=workers)
    width = int(counts.max())
    dist, index = tree.query(points, k=width, distance_upper_bound=r, workers=workers)
    if width == 1:
        dist, index = dist[:, None], index[:, None]
    mask = np.isfinite(dist)
    own = np.arange(len(points))[:, None]
    index = np.where(mask, index, own)  # padding points at the node itself (weight masked out)
    # Canonical order: by distance, ties by offset (quantised), padding last. Nodes with the same
    # neighbour pattern (the interior of a uniform grid) then have identical rows, which the local
    # fits exploit; within a row the order does not change any result.
    dim = points.shape[1]
    bits = 62 // (dim + 1)
    scale = float(2 ** (bits - 2))
    rel = (points[index] - points[:, None, :]) / r  # in [-1, 1]
    key = np.where(mask, np.round(np.sqrt((rel**2).sum(-1)) * scale), 2.0 ** (bits - 1)).astype(np.int64)
    for axis in range(dim):
        key = (key << bits) + np.round((rel[..., axis] + 1) * scale).astype(np.int64)
    order = np.argsort(key, axis=1, kind="stable")
    index = np.take_along_axis(index, order, 1)
    mask = np.take_along_axis(mask, order, 1)
    return Neighbourhood(index.astype(np.int64), mask, radius)
