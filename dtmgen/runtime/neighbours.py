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


def find_neighbours(points: np.ndarray, radius: float) -> Neighbourhood:
    """All nodes within ``radius`` (closed ball, with a relative tolerance of 1e-9)."""
    tree = cKDTree(points)
    lists = tree.query_ball_point(points, r=radius * (1 + 1e-9), return_sorted=True)
    counts = np.fromiter((len(a) for a in lists), dtype=np.int64, count=len(lists))
    width = int(counts.max())
    flat = np.concatenate([np.asarray(a, dtype=np.int64) for a in lists])
    rows = np.repeat(np.arange(len(points)), counts)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    cols = np.arange(len(flat)) - np.repeat(starts, counts)
    index = np.repeat(np.arange(len(points))[:, None], width, axis=1)
    mask = np.zeros((len(points), width), dtype=bool)
    index[rows, cols] = flat
    mask[rows, cols] = True
    # put the node itself first (its distance is zero; sorting by distance does that)
    d = np.linalg.norm(points[index] - points[:, None, :], axis=-1)
    d[~mask] = np.inf
    order = np.argsort(d, axis=1, kind="stable")
    return Neighbourhood(np.take_along_axis(index, order, 1), np.take_along_axis(mask, order, 1), radius)
