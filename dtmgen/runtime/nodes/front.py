"""A vectorised advancing front (after Slak & Kosec's node placing, arXiv:1812.03160): each
generation, every node of the front proposes candidates at its own spacing ``h(p)`` around it;
a candidate is kept where it lies in the domain and no node is closer than ``zeta min(h(c),
h(p))`` (its own spacing, or its parent's where the spacing grows: with ``h(c)`` alone a front
could not climb a growing spacing, its parent lying only ``h(p)`` away, and left holes below
every interior maximum of the spacing); the kept ones are the next front. The candidates of one
generation are checked against each other in their order (parent by parent), as the sequential
algorithm would, by rounds over the conflict graph. Existing nodes are found through
:class:`NodeGrid`, a grid per spacing level (no tree rebuilt as nodes arrive): a candidate looks
only at the cells within ``zeta h(c)``.

Deterministic for a seed: the rotations of the candidates come from ``numpy.random.Generator``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.spatial import cKDTree

#: Distance factor: a candidate closer than ``ZETA h(c)`` to a node is dropped (Medusa's 1 - 1e-10).
ZETA = 1 - 1e-10
#: Most cells a level of :class:`NodeGrid` may hold before the grid gives way to a KD-tree.
MAX_CELLS = 40_000_000
#: Candidates checked against the grid at a time (bounds the gathered stencil arrays).
QUERY_BLOCK = 8192
#: The type of the node ids the cell grids hold.
SLOT_DTYPE = np.int32
#: The spacing may change by at most this times the distance (|grad h| <= 0.5): it bounds how far
#: down the levels a candidate looks for finer nodes.
LIPSCHITZ = 0.5


class NodeGrid:
    """Nodes in grids of cells, one grid per level of spacing (a level spans a factor ``beta``
    of ``h``: sqrt(2) in 2D, 2^(1/5) in 3D, so a candidate scans a 5 x 5 (2D) or 7^3 (3D) block of
    its own level). A cell of level ``l`` is ``zeta h_l / sqrt(d)`` wide, so nodes placed by the
    front share no cell; fixed nodes (boundary, lattice) that do take further slots."""

    def __init__(self, lows, highs, h_min: float, h_max: float, dim: int, zeta: float = ZETA):
        self.dim, self.zeta = dim, zeta
        self.beta = 2**0.5 if dim <= 2 else 2**0.2
        self.h0 = h_min * (1 - 1e-9)
        self.levels = int(math.floor(math.log(max(h_max, h_min) / self.h0) / math.log(self.beta))) + 1
        self.down = int(math.ceil(math.log(1 / (1 - zeta * LIPSCHITZ)) / math.log(self.beta)))
        self.pad = int(math.ceil(math.sqrt(dim) * self.beta ** (self.down + 1))) + 1
        margin = 2 * h_max
        self.lows = np.asarray(lows, dtype=float) - margin
        self.highs = np.asarray(highs, dtype=float) + margin
        self.grids: list[dict | None] = [None] * self.levels
        self.xyz = np.empty((1024, dim))
        self.columns = np.empty((dim, 1024))  # the same coordinates by axis: gathered one axis at a time
        self.count = 0
        self.tree: cKDTree | None = None  # the fallback where a level's grid would be too large
        self.fallback = False

    def cell_size(self, level: int) -> float:
        return self.zeta * self.h0 * self.beta**level / math.sqrt(self.dim)

    def level_of(self, h: np.ndarray) -> np.ndarray:
        level = np.floor(np.log(np.asarray(h) / self.h0) / math.log(self.beta)).astype(np.int64)
        return np.clip(level, 0, self.levels - 1)

    def _grid(self, level: int, create: bool) -> dict | None:
        grid = self.grids[level]
        if grid is None and create:
            size = self.cell_size(level)
            shape = np.ceil((self.highs - self.lows) / size).astype(np.int64) + 1 + 2 * self.pad
            total = int(np.prod(shape))
            if total > MAX_CELLS:
                self.fallback = True
                return None
            strides = np.cumprod(np.concatenate([[1], shape[:-1]]))
            slots = np.full((total, 1), -1, SLOT_DTYPE)  # node ids (32-bit: half the bytes each query gathers)
            grid = {"size": size, "shape": shape, "strides": strides, "slots": slots}
            self.grids[level] = grid
        return grid

    def _cells(self, grid: dict, points: np.ndarray) -> np.ndarray:
        index = np.floor((points - self.lows) / grid["size"]).astype(np.int64) + self.pad
        index = np.clip(index, 0, grid["shape"] - 1)
        return index @ grid["strides"]

    def insert(self, points: np.ndarray, h: np.ndarray) -> None:
        points = np.asarray(points, dtype=float)
        m = len(points)
        if not m:
            return
        while self.count + m > len(self.xyz):
            self.xyz = np.vstack([self.xyz, np.empty_like(self.xyz)])
            self.columns = np.hstack([self.columns, np.empty_like(self.columns)])
        ids = np.arange(self.count, self.count + m)
        self.xyz[self.count : self.count + m] = points
        self.columns[:, self.count : self.count + m] = points.T
        self.count += m
        if self.fallback:
            self.tree = None
            return
        level = self.level_of(h)
        for lv in np.unique(level):
            grid = self._grid(int(lv), create=True)
            if grid is None:  # too many cells: every later query goes through a KD-tree
                self.tree = None
                return
            sel = level == lv
            cells = self._cells(grid, points[sel])
            slots = grid["slots"]
            occupied = (slots[cells] >= 0).sum(axis=1)
            order = np.argsort(cells, kind="stable")
            sorted_cells = cells[order]
            first = np.searchsorted(sorted_cells, sorted_cells, side="left")
            rank = np.empty(len(cells), dtype=np.int64)
            rank[order] = np.arange(len(cells)) - first
            slot = occupied + rank
            if slot.max() >= slots.shape[1]:
                grown = np.full((slots.shape[0], int(slot.max()) + 1), -1, SLOT_DTYPE)
                grown[:, : slots.shape[1]] = slots
                grid["slots"] = slots = grown
            slots[cells, slot] = ids[sel]

    def conflicts(self, points: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Whether some stored node lies closer than ``zeta h`` to each point."""
        points = np.asarray(points, dtype=float)
        out = np.zeros(len(points), dtype=bool)
        if not self.count or not len(points):
            return out
        if self.fallback:
            if self.tree is None:
                self.tree = cKDTree(self.xyz[: self.count])
            distance, _ = self.tree.query(points)
            return distance < self.zeta * h
        level = self.level_of(h)
        for lo in range(0, len(points), QUERY_BLOCK):
            sl = slice(lo, lo + QUERY_BLOCK)
            out[sl] = self._conflicts(points[sl], np.asarray(h)[sl], level[sl])
        return out

    def _conflicts(self, points, h, level) -> np.ndarray:
        """Each point's test against the nodes of every level it reaches, in two passes over the
        cells: first the block of 3^d cells around its own (where a conflicting node mostly lies:
        a candidate in a filled region conflicts there), then the rest of the stencil for the points
        not yet in conflict. A point conflicts where any node is closer, so the passes' split does
        not change the answer, only how many slots are gathered."""
        out = np.zeros(len(points), dtype=bool)
        limit = (self.zeta * h) ** 2
        for lc in np.unique(level):
            sel = np.flatnonzero(level == lc)
            reach = self.zeta * float(h[sel].max())
            at = points[sel]
            found = np.zeros(len(sel), dtype=bool)
            levels = [lv for lv in range(max(0, int(lc) - self.down), self.levels) if self.grids[lv] is not None]
            cells = {lv: self._cells(self.grids[lv], at) for lv in levels}
            rows = np.arange(len(sel))
            for near in (True, False):
                if not near:
                    rows = np.flatnonzero(~found)
                    if not len(rows):
                        break
                for lv in levels:
                    grid = self.grids[lv]
                    flat = self._stencil(grid, reach, near)
                    if not len(flat):
                        continue
                    ids = grid["slots"][cells[lv][rows][:, None] + flat[None, :]].reshape(len(rows), -1)
                    filled = np.flatnonzero(ids >= 0)  # most slots are empty: only the filled ones are gathered
                    if not len(filled):
                        continue
                    row = rows.take(filled // ids.shape[1])
                    node = ids.ravel()[filled]
                    d2 = np.zeros(len(filled))
                    for axis in range(self.dim):  # one axis at a time: gathers of single coordinates
                        gap = self.columns[axis].take(node)
                        gap -= at[:, axis].take(row)
                        gap *= gap
                        d2 += gap
                    found[row[d2 < limit.take(sel.take(row))]] = True
            out[sel[found]] = True
        return out

    def _stencil(self, grid: dict, reach: float, near: bool) -> np.ndarray:
        """Flat offsets of the cells within ``reach`` of a point's cell: the block of
        ``ceil(reach / size)`` cells each way, less those no point of which lies within ``reach``
        of any point of the centre cell (a block's corners: a fifth of the 2D block, half the
        3D one), whose nodes could not conflict; ``near``: only the 3^d cells that touch the centre
        cell (none of whose points is farther from it than nothing), else only the others."""
        w = int(math.ceil(reach / grid["size"] - 1e-9))
        if w > self.pad:
            w = self.pad
        block = grid.get(("block", w))
        if block is None:  # the block's flat offsets and each cell's least squared distance, kept per width
            offsets = np.stack(
                [m.ravel() for m in np.meshgrid(*([np.arange(-w, w + 1)] * self.dim), indexing="ij")], axis=1
            )
            gaps = np.maximum(np.abs(offsets) - 1, 0) * grid["size"]  # the least distance per axis between the cells
            block = grid[("block", w)] = (offsets @ grid["strides"], np.einsum("sd,sd->s", gaps, gaps))
        flat, gap2 = block
        within = gap2 < (reach * (1 + 1e-9)) ** 2
        return flat[within & (gap2 == 0) if near else within & (gap2 > 0)]


def resolve(candidates: np.ndarray, h: np.ndarray, zeta: float = ZETA) -> np.ndarray:
    """Which candidates stay, taken in their order: a candidate is dropped when an earlier one
    that stays lies closer than ``zeta h`` of the later one. Rounds over the conflict graph: a
    candidate whose earlier rivals are all dropped stays, one with an earlier rival that stays
    is dropped."""
    n = len(candidates)
    if n < 2:
        return np.ones(n, dtype=bool)
    pairs = _pairs(candidates, h, zeta)
    if not len(pairs):
        return np.ones(n, dtype=bool)
    a, b = pairs[:, 0], pairs[:, 1]  # a < b: a comes first
    gap = candidates[a] - candidates[b]
    d2 = np.einsum("nd,nd->n", gap, gap)
    hit = d2 < (zeta * h[b]) ** 2
    a, b = a[hit], b[hit]
    state = np.zeros(n, dtype=np.int8)  # 0 open, 1 stays, -1 dropped
    state[np.bincount(b, minlength=n) == 0] = 1  # no earlier rival: stays
    while len(a):  # each round decides at least the first open candidate
        state[b[state[a] == 1]] = -1  # an earlier rival stays: dropped (every b here is open)
        keep = (state[b] == 0) & (state[a] == 0)  # the pairs that still decide something
        a, b = a[keep], b[keep]
        state[(state == 0) & (np.bincount(b, minlength=n) == 0)] = 1  # every earlier rival dropped: stays
    return state == 1


def _pairs(points: np.ndarray, h: np.ndarray, zeta: float) -> np.ndarray:
    """Index pairs ``(i < j)`` closer than ``zeta max(h)`` (per octave of ``h`` where it varies)."""
    h_min, h_max = float(h.min()), float(h.max())
    if h_max <= 2 * h_min:
        return cKDTree(points).query_pairs(zeta * h_max, output_type="ndarray")
    octave = np.floor(np.log2(h / h_min)).astype(np.int64)
    out = []
    for k in np.unique(octave):
        near = np.flatnonzero((octave >= k - 2) & (octave <= k))
        here = np.flatnonzero(octave == k)
        r = zeta * float(h[here].max())
        tree_here, tree_near = cKDTree(points[here]), cKDTree(points[near])
        found = tree_here.sparse_distance_matrix(tree_near, r, output_type="ndarray")
        if len(found):
            i, j = here[found["i"]], near[found["j"]]
            keep = i != j
            out.append(np.stack([np.minimum(i, j)[keep], np.maximum(i, j)[keep]], axis=1))
    if not out:
        return np.empty((0, 2), dtype=np.int64)
    pairs = np.vstack(out)
    keys = np.unique(
        pairs[:, 0] * len(points) + pairs[:, 1]
    )  # the pairs once each, in (i, j) order, sorted as integers
    return np.stack([keys // len(points), keys % len(points)], axis=1)


def sphere_directions(count: int, dim: int) -> np.ndarray:
    """``count`` unit directions spread evenly: a circle's (2D), a Fibonacci sphere's (3D)."""
    if dim == 1:
        return np.array([[1.0], [-1.0]])
    if dim == 2:
        t = 2 * np.pi * np.arange(count) / count
        return np.stack([np.cos(t), np.sin(t)], axis=1)
    k = np.arange(count) + 0.5
    z = 1 - 2 * k / count
    r = np.sqrt(1 - z**2)
    phi = np.pi * (1 + 5**0.5) * k
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def random_rotations(count: int, dim: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` random rotation matrices ``(count, dim, dim)``."""
    if dim == 2:
        t = rng.uniform(0, 2 * np.pi, count)
        c, s = np.cos(t), np.sin(t)
        return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    q = rng.normal(size=(count, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def advance(
    grid: NodeGrid,
    front: np.ndarray,
    front_h: np.ndarray,
    spacing: Callable[[np.ndarray], np.ndarray],
    propose: Callable[[np.ndarray, np.ndarray, np.random.Generator], np.ndarray],
    admit: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    rng: np.random.Generator,
    max_generations: int = 1_000_000,
) -> np.ndarray:
    """Grow nodes from ``front`` until no candidate is kept; returns the new nodes, in the order
    they were placed (the grid holds them too). ``propose(points, h, rng)`` gives candidates
    ``(n, k, d)``, ``admit(candidates)`` their (possibly projected) positions and which lie in
    the domain (or on the surface being filled)."""
    placed = []
    dim = grid.dim
    for _ in range(max_generations):
        if not len(front):
            break
        proposed = propose(front, front_h, rng)
        parent_h = np.repeat(front_h, proposed.shape[1])
        candidates, ok = admit(proposed.reshape(-1, dim))
        candidates, parent_h = candidates[ok], parent_h[ok]
        if not len(candidates):
            break
        h = spacing(candidates)
        # the distance a candidate keeps from other nodes: its own spacing, or its parent's where
        # that is less (uphill, where its own would reject it for its parent's distance h(p))
        near = np.minimum(h, parent_h)
        keep = ~grid.conflicts(candidates, near)
        candidates, h, near = candidates[keep], h[keep], near[keep]
        keep = resolve(candidates, near, grid.zeta)
        candidates, h, near = candidates[keep], h[keep], near[keep]
        grid.insert(candidates, near)
        placed.append(candidates)
        front, front_h = candidates, h
    return np.vstack(placed) if placed else np.empty((0, dim))


def volume_proposals(count: int):
    """Candidates on the sphere of radius ``h(p)`` around each front node ``p``, turned at random."""

    def propose(points: np.ndarray, h: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        dim = points.shape[1]
        directions = sphere_directions(count, dim)
        rotations = random_rotations(len(points), dim, rng)
        if dim == 2:  # the two rows of each rotation written out: the einsum's values, a third of its time
            turned = np.empty((len(points), count, 2))
            for i in range(2):
                turned[..., i] = rotations[:, None, i, 0] * directions[None, :, 0]
                turned[..., i] += rotations[:, None, i, 1] * directions[None, :, 1]
        else:
            turned = np.einsum("nij,kj->nki", rotations, directions)
        return points[:, None, :] + h[:, None, None] * turned

    return propose
