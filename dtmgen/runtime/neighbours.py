"""Supports into padded arrays, so all later work is batched: a KD-tree search, or a tensor grid's stencil."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .nodes import Lattice
from .threads import map_blocks


@dataclass(frozen=True)
class Neighbourhood:
    """``index[i][mask[i]]`` are the nodes within ``radius`` of node ``i`` (itself first), in
    canonical order, a prefix of each row as a search gives them (a row cut afterwards, as the
    error estimate's nearest supports are, may leave holes that its mask marks)."""

    index: np.ndarray  # (N, m) int (32-bit below INDEX32_LIMIT nodes), padded with the node itself
    mask: np.ndarray  # (N, m) bool
    radius: float
    #: On a tensor grid's stencil supports (and the error estimate's cuts of them), each node's
    #: support class ``(N,)``: nodes of one class have the same row of index differences
    #: ``index[i] - i`` (padding apart); two classes may share a row (the local fits find their
    #: patterns from one row per class, telling equal rows apart); None elsewhere.
    classes: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.index.dtype != index_dtype(len(self.index)):
            object.__setattr__(self, "index", self.index.astype(index_dtype(len(self.index))))

    @property
    def count(self) -> np.ndarray:
        return self.mask.sum(axis=1)

    @property
    def width(self) -> int:
        return self.index.shape[1]


#: Below this many nodes the supports' indices are 32-bit: half the memory of the largest array a
#: solve keeps beside its matrix (180 MB of 360 MB at 10^6 nodes in 2D), and every product of an
#: index with a count of fields or free coefficients (global columns) still fits in 64 bits where
#: numpy widens it, in 32 bits where it does not (``index * F`` below 2^31 for F < 64).
INDEX32_LIMIT = 2**31 // 64


def index_dtype(n: int) -> type:
    """The integer type of the supports' indices of ``n`` nodes."""
    return np.int32 if n < INDEX32_LIMIT else np.int64


#: Rows ordered per block: keeps the temporaries of the canonical order cache-sized instead of
#: fresh N x m arrays, whose page faults dominated at 10^6 nodes.
ORDER_BLOCK = 4096
#: From this many nodes the supports come from a k-nearest query (parallel over the cores,
#: ``k`` from a sample and doubled until every support fits) instead of the pair query and its
#: grouping, whose scattered writes grow faster than linearly: 1.7-1.9x faster at 10^5 nodes,
#: 2.5-2.7x at 10^6, 1.1-1.3x slower at 10^4, 3x slower at 629 (benchmarks/perf/neighbour_search.py).
#: Same result.
KNN_FROM = 50_000
KNN_SAMPLE = 2000  # nodes whose support sizes give the first k
#: KD-tree built by sliding midpoints without the balancing median and bounding-box shrink, with
#: 32 points a leaf: the same supports, 10-15 % faster to build and query from 629 to 10^6 nodes on grids
#: (benchmarks/perf/neighbour_search.py).
TREE_OPTIONS = {"leafsize": 32, "balanced_tree": False, "compact_nodes": False}


def find_neighbours(points: np.ndarray, radius: float, lattice: Lattice | None = None) -> Neighbourhood:
    """All nodes within ``radius`` (closed ball, relative tolerance 1e-9), in canonical order.

    Only arrays are built (no per-node Python lists), padded ``(N, m)`` rows with each node
    first; see :data:`KNN_FROM` for the two KD-tree queries that fill them. Points of a tensor
    grid (``lattice``, checked against them) get the same rows from the grid's stencil instead.
    """
    points = np.asarray(points, dtype=float)
    n = len(points)
    r = radius * (1 + 1e-9)
    if lattice is not None:
        positions = lattice.positions()
        if not lattice.describes(points, positions):
            raise ValueError("the points are not the lattice's nodes in its order; search without the lattice")
        index, mask, classes = _supports_on_lattice(lattice, positions, r)
        return Neighbourhood(index, mask, radius, classes)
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
    index = np.repeat(np.arange(n, dtype=index_dtype(n))[:, None], width, axis=1)  # padding: the node itself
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
    index = np.where(mask, index[:, :width], np.arange(n)[:, None]).astype(index_dtype(n), copy=False)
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
    rows = slice(lo, lo + len(index))
    rel = [np.take(column, index) - column[rows, None] for column in columns]  # per axis, (n, m) each
    return np.argsort(_order_keys(rel, mask, r), axis=1, kind="stable")


def _order_keys(rel: list[np.ndarray], mask: np.ndarray, r: float) -> np.ndarray:
    """The canonical order's integer keys for offsets by axis ``rel`` (overwritten): the distance
    over ``r`` quantised to 2^-(bits-2) in the high bits, then each offset in its own bits."""
    bits = 62 // (len(rel) + 1)
    scale = float(2 ** (bits - 2))
    square = np.zeros(mask.shape)
    for part in rel:
        part *= 1.0 / r  # in [-1, 1]
        square += part * part
    itself = mask & (square == 0.0)  # the node: first even where the quantisation ties every neighbour
    key = np.sqrt(square, out=square)
    key[~mask] = 2.0
    key *= scale
    key = np.rint(key, out=key).astype(np.int64)
    for part in rel:
        part += 1.0
        part *= scale  # offsets quantised into [0, 2 scale]
        key <<= bits
        key += np.rint(part).astype(np.int64)
    key[itself] = -1
    return key


def lattice_stencil(steps: tuple[float, ...], r: float, counts: tuple[int, ...]) -> np.ndarray:
    """Integer offsets ``(s, dim)`` of a lattice's points within ``r`` of a point (closed ball,
    ``r`` with the search's relative tolerance of 1e-9 already in), in the canonical order:
    ``(0, ..., 0)`` first; no farther along an axis than the grid's ``counts`` allow (a support
    wider than the grid costs no more than the grid). The KD-tree decides from coordinate
    differences instead; the two agree unless a stencil distance lies within rounding (1e-16
    relative) of ``r`` itself, where the kernels vanish anyway."""
    steps_ = np.asarray(steps, dtype=float)
    reach = np.minimum(np.floor(r / steps_), np.asarray(counts) - 1).astype(np.int64)
    box = np.stack(np.meshgrid(*[np.arange(-k, k + 1) for k in reach], indexing="ij"), axis=-1).reshape(-1, len(steps_))
    physical = box * steps_
    inside = box[np.einsum("sd,sd->s", physical, physical) <= r * r]
    rel = [(inside[:, axis] * step)[None, :] for axis, step in enumerate(steps_)]
    order = np.argsort(_order_keys(rel, np.ones((1, len(inside)), dtype=bool), r)[0], kind="stable")
    return inside[order]


@dataclass(frozen=True)
class LatticeBands:
    """A tensor grid's support stencil and the classes of its nodes near the faces
    (:func:`lattice_bands`)."""

    stencil: np.ndarray  # (s, d) integer offsets, in canonical order
    flat: np.ndarray  # (s,) the offsets as flat index differences
    edge: np.ndarray  # the nodes within the stencil's reach of a face
    which: np.ndarray  # each edge node's class: a row of ``valid``
    valid: np.ndarray  # (classes, s) the stencil's offsets that stay on the grid, per class


def lattice_bands(lattice: Lattice, positions: list[np.ndarray], r: float) -> LatticeBands:
    """The stencil of radius ``r`` of a tensor grid (``positions``: its nodes' integer positions by
    axis) and the classes of the nodes whose stencil leaves the grid: which offsets stay depends
    only on a node's distances to the faces capped at the stencil's reach, per axis ``min(p,
    reach)`` below and ``min(count - 1 - p, reach)`` above, so a class is one such tuple (found
    without a sort, by a table over every possible key) and its valid offsets are formed once."""
    stencil = lattice_stencil(lattice.steps, r, lattice.counts)
    counts = np.asarray(lattice.counts, dtype=np.int64)
    strides = np.cumprod(np.concatenate(([1], counts[:-1])))
    flat = stencil @ strides
    reach = np.abs(stencil).max(axis=0)
    band = np.zeros(lattice.count, dtype=bool)
    for position, k, count in zip(positions, reach, counts, strict=True):
        band |= (position < k) | (position >= count - k)
    edge = np.flatnonzero(band)
    key = np.zeros(len(edge), dtype=np.int64)  # each band node's class: per axis (capped distance below, above)
    for position, k, count in zip(positions, reach, counts, strict=True):
        at = position[edge]
        key *= (k + 1) ** 2
        key += np.minimum(at, k) * (k + 1) + np.minimum(count - 1 - at, k)
    seen = np.zeros(int(np.prod((reach + 1) ** 2)), dtype=np.int64)
    seen[key] = 1
    classes = np.flatnonzero(seen)
    valid = np.ones((len(classes), len(stencil)), dtype=bool)
    code = classes.copy()
    for offsets, k in zip(stencil.T[::-1], reach[::-1], strict=True):  # decoded, last axis first
        code, digits = np.divmod(code, (k + 1) ** 2)
        low, high = np.divmod(digits, k + 1)
        valid &= (offsets[None, :] >= -low[:, None]) & (offsets[None, :] <= high[:, None])
    return LatticeBands(stencil, flat, edge, (np.cumsum(seen) - 1)[key], valid)


def _supports_on_lattice(
    lattice: Lattice, positions: list[np.ndarray], r: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A tensor grid's supports from its stencil, no search (``positions``: the nodes' integer
    positions by axis): node ``i``'s row is ``i`` plus the stencil's flat offsets where the whole
    stencil lies on the grid; the rows of nodes nearer a face than the stencil's reach keep the
    offsets that stay on it (in the same order), padded with the node itself. Returns the index,
    the mask and each node's class (0 where the whole stencil lies on the grid, else one more than
    its band class below: a class's offsets, along each axis at least to the reach both ways, tell
    its capped distances, so different classes have different rows).

    Which offsets stay on the grid depends only on a node's distances to the faces, capped at the
    reach (per axis ``min(p, reach)`` below and ``min(count - 1 - p, reach)`` above): the nodes
    near a face fall into a few dozen such classes however many they are, and each class's offsets
    and mask are formed once and copied to its nodes' rows (at 629 nodes and rho 5, 440 of the
    nodes are that near a face)."""
    band = lattice_bands(lattice, positions, r)
    stencil, flat, edge, which, valid = band.stencil, band.flat, band.edge, band.which, band.valid
    n, s = lattice.count, len(stencil)
    dtype = index_dtype(n)
    # some node has the whole stencil, or (a grid narrower than the support) the widest band row
    width = s if len(edge) < n else int(valid.sum(axis=1).max(initial=1))
    index = np.arange(n, dtype=dtype)[:, None] + flat[None, :width].astype(dtype)
    mask = np.ones((n, width), dtype=bool)
    node_class = np.zeros(n, dtype=np.int32)
    if edge.size:  # per class, the offsets that stay on the grid first, in stencil order; padding (0) after
        order = np.argsort(~valid, axis=1, kind="stable")[:, :width]
        order_flat = order + (np.arange(len(valid)) * s)[:, None]  # a flat gather: take_along_axis's indices, cheaper
        class_mask = np.take(valid, order_flat)
        class_flat = np.where(class_mask, flat[order], 0).astype(dtype)
        rows = class_flat[which]
        rows += edge.astype(dtype)[:, None]
        index[edge] = rows
        mask[edge] = class_mask[which]
        node_class[edge] = which + 1
    return index, mask, node_class
