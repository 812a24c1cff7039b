"""Support search with a KD-tree into padded arrays, so all later work is batched."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps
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


#: Rows ordered per block: keeps the temporaries of the canonical order cache-sized instead of
#: fresh N x m arrays, whose page faults dominated at 10^6 nodes.
ORDER_BLOCK = 4096


def find_neighbours(points: np.ndarray, radius: float) -> Neighbourhood:
    """All nodes within ``radius`` (closed ball, relative tolerance 1e-9), in canonical order.

    Only arrays are built (no per-node Python lists): the KD-tree's pairs within the radius
    (one traversal, cheaper than a k-nearest query with its per-point heaps), a row-sorted
    sparse pattern of them, and padded ``(N, m)`` rows with each node first.
    """
    points = np.asarray(points, dtype=float)
    n = len(points)
    r = radius * (1 + 1e-9)
    pairs = cKDTree(points).query_pairs(r, output_type="ndarray")
    rows = np.concatenate([pairs[:, 0], pairs[:, 1]])
    cols = np.concatenate([pairs[:, 1], pairs[:, 0]])
    del pairs
    pattern = sps.csr_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(n, n))
    del rows, cols
    others = np.diff(pattern.indptr)
    width = int(others.max(initial=0)) + 1
    index = np.repeat(np.arange(n, dtype=np.int64)[:, None], width, axis=1)  # padding: the node itself
    mask = np.zeros((n, width), dtype=bool)
    mask[:, 0] = True
    owner = np.repeat(np.arange(n), others)
    slot = np.arange(len(owner)) - np.repeat(pattern.indptr[:-1], others) + 1
    index[owner, slot] = pattern.indices
    mask[owner, slot] = True
    del pattern, owner, slot
    for lo in range(0, n, ORDER_BLOCK):
        sl = slice(lo, lo + ORDER_BLOCK)
        order = _canonical_order(points, index[sl], mask[sl], lo, r)
        index[sl] = np.take_along_axis(index[sl], order, 1)
        mask[sl] = np.take_along_axis(mask[sl], order, 1)
    return Neighbourhood(index, mask, radius)


def _canonical_order(points, index, mask, lo: int, r: float) -> np.ndarray:
    """Canonical order of one block of rows: by distance, ties by offset (quantised), padding
    last. Nodes with the same neighbour pattern (the interior of a uniform grid) then have
    identical rows, which the local fits exploit; within a row the order changes no result."""
    dim = points.shape[1]
    bits = 62 // (dim + 1)
    scale = float(2 ** (bits - 2))
    rel = np.take(points, index, axis=0)  # take: ~15x faster than points[index] here
    rel -= points[lo : lo + len(index), None, :]
    rel *= 1.0 / r  # in [-1, 1]
    key = np.sqrt(np.einsum("nmd,nmd->nm", rel, rel))
    key[~mask] = 2.0
    key *= scale
    key = np.rint(key, out=key).astype(np.int64)
    rel += 1.0
    rel *= scale  # offsets quantised into [0, 2 scale]
    for axis in range(dim):
        key <<= bits
        key += np.rint(rel[..., axis]).astype(np.int64)
    return np.argsort(key, axis=1, kind="stable")
