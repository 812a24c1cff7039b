"""Support search with a KD-tree into padded arrays, so all later work is batched."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .threads import map_blocks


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
#: From this many nodes the supports come from a k-nearest query (parallel over the cores,
#: ``k`` from a sample and doubled until every support fits) instead of the pair query and its
#: grouping, whose scattered writes grow faster than linearly: 1.7-1.9x faster at 10^5 nodes,
#: 2.5-2.7x at 10^6, 1.1-1.3x slower at 10^4, 3x slower at 629 (benchmarks/neighbour_search.py,
#: fourth session). Same result.
KNN_FROM = 50_000
KNN_SAMPLE = 2000  # nodes whose support sizes give the first k
#: KD-tree built by sliding midpoints without the balancing median and bounding-box shrink, with
#: 32 points a leaf: the same supports, 10-15 % faster to build and query from 629 to 10^6 nodes on grids
#: (benchmarks/neighbour_search.py).
TREE_OPTIONS = {"leafsize": 32, "balanced_tree": False, "compact_nodes": False}


def find_neighbours(points: np.ndarray, radius: float) -> Neighbourhood:
    """All nodes within ``radius`` (closed ball, relative tolerance 1e-9), in canonical order.

    Only arrays are built (no per-node Python lists), padded ``(N, m)`` rows with each node
    first; see :data:`KNN_FROM` for the two KD-tree queries that fill them.
    """
    points = np.asarray(points, dtype=float)
    n = len(points)
    r = radius * (1 + 1e-9)
    tree = cKDTree(points, **TREE_OPTIONS)
    index, mask = (_supports_by_pairs if n < KNN_FROM else _supports_by_nearest)(tree, n, r)
    columns = np.ascontiguousarray(points.T)  # by axis, for the offsets

    def order_block(lo: int) -> None:  # blocks are disjoint row ranges: safe in threads
        sl = slice(lo, lo + ORDER_BLOCK)
        order = _canonical_order(columns, index[sl], mask[sl], lo, r)
        flat = (order + (np.arange(len(order)) * order.shape[1])[:, None]).ravel()  # 3x take_along_axis
        index[sl] = np.take(index[sl].ravel(), flat).reshape(order.shape)
        mask[sl] = np.take(mask[sl].ravel(), flat).reshape(order.shape)

    map_blocks(order_block, range(0, n, ORDER_BLOCK))  # threads: 1.6-2x on two cores at 10^6 nodes
    return Neighbourhood(index, mask, radius)


def _supports_by_pairs(tree: cKDTree, n: int, r: float) -> tuple[np.ndarray, np.ndarray]:
    """The tree's pairs within ``r`` (one traversal), grouped per node by a stable sort of their
    first node: a radix sort on 16-bit keys up to 65536 nodes (numpy's stable sort of small
    integers), 3x faster at 629 nodes and 2x at 10^4 than building a sparse pattern, which also
    sorts the columns of every row (the canonical order redoes that anyway)."""
    pairs = tree.query_pairs(r, output_type="ndarray")
    rows = np.concatenate([pairs[:, 0], pairs[:, 1]])
    cols = np.concatenate([pairs[:, 1], pairs[:, 0]])
    del pairs
    keys = rows.astype(np.uint16) if n <= 2**16 else rows
    cols = cols[np.argsort(keys, kind="stable")]
    others = np.bincount(rows, minlength=n)
    del rows, keys
    starts = np.cumsum(others) - others
    width = int(others.max(initial=0)) + 1
    index = np.repeat(np.arange(n, dtype=np.int64)[:, None], width, axis=1)  # padding: the node itself
    mask = np.zeros((n, width), dtype=bool)
    mask[:, 0] = True
    # flat places: node i's neighbours fill its row from slot 1 (1-D writes, 2x faster than 2-D)
    place = np.arange(len(cols)) + np.repeat(np.arange(n) * width + 1 - starts, others)
    index.ravel()[place] = cols
    mask.ravel()[place] = True
    return index, mask


def _supports_by_nearest(tree: cKDTree, n: int, r: float) -> tuple[np.ndarray, np.ndarray]:
    """k nearest within ``r`` for every node; ``k`` starts from the largest support of a
    sample of nodes and doubles until no node has ``k`` neighbours within ``r``."""
    sample = tree.data[np.linspace(0, n - 1, min(n, KNN_SAMPLE)).astype(np.int64)]
    k = int(tree.query_ball_point(sample, r, return_length=True).max()) + 4
    while True:
        k = min(k, n)
        dist, index = tree.query(tree.data, k=k, distance_upper_bound=r, workers=-1)
        if k == n or not np.isfinite(dist[:, -1]).any():
            break
        k *= 2
    mask = np.isfinite(dist)
    del dist
    width = int(mask.sum(axis=1).max())
    mask = np.ascontiguousarray(mask[:, :width])
    index = np.where(mask, index[:, :width], np.arange(n)[:, None])  # padding: the node itself
    return index, mask


def support_offsets(columns: np.ndarray, index: np.ndarray, rows: slice) -> np.ndarray:
    """``x_index[i, j] - x_i`` for the nodes ``rows``, ``(n, m, dim)``, from the coordinates by
    axis ``columns (dim, N)`` (``points.T``, contiguous). One axis at a time, so numpy's inner
    loops run along the ``m`` neighbours instead of the ``dim`` components: 2-3x faster than
    ``points[index] - points[rows, None]``, same values."""
    out = np.empty((*index.shape, len(columns)))
    for axis, column in enumerate(columns):
        np.subtract(np.take(column, index), column[rows, None], out=out[..., axis])
    return out


def _canonical_order(columns, index, mask, lo: int, r: float) -> np.ndarray:
    """Canonical order of one block of rows (coordinates by axis, ``columns (dim, N)``): by
    distance, ties by offset (quantised), padding last. Nodes with the same neighbour pattern
    (the interior of a uniform grid) then have identical rows, which the local fits exploit;
    within a row the order changes no result."""
    dim = len(columns)
    bits = 62 // (dim + 1)
    scale = float(2 ** (bits - 2))
    rows = slice(lo, lo + len(index))
    rel = [np.take(column, index) - column[rows, None] for column in columns]  # per axis, (n, m) each
    square = np.zeros(index.shape)
    for part in rel:
        part *= 1.0 / r  # in [-1, 1]
        square += part * part
    key = np.sqrt(square, out=square)
    key[~mask] = 2.0
    key *= scale
    key = np.rint(key, out=key).astype(np.int64)
    for part in rel:
        part += 1.0
        part *= scale  # offsets quantised into [0, 2 scale]
        key <<= bits
        key += np.rint(part).astype(np.int64)
    return np.argsort(key, axis=1, kind="stable")
