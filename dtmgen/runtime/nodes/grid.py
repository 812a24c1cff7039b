"""Node sets on box domains: uniform grids, jittered grids, quasi-random interiors.

Every node knows its boundary part (``-1`` for interior) and, on the boundary, its outward
normal. A node on several faces (an edge or a corner) takes the face whose condition comes
from the latest ``[[boundary]]`` entry, following the scene's override order.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from itertools import permutations
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

if TYPE_CHECKING:
    from ...scene.model import Scene


class NodeError(ValueError):
    """A node set the runtime refuses (duplicates, outside points, NaN, too few nodes)."""


@dataclass(frozen=True)
class Lattice:
    """A tensor grid: node ``i`` sits at the integer position ``p`` with
    ``i = p_0 + counts_0 (p_1 + counts_1 p_2)`` (first axis fastest) and coordinates
    ``origin + p * steps`` (to the rounding of ``np.linspace``)."""

    origin: tuple[float, ...]
    steps: tuple[float, ...]
    counts: tuple[int, ...]

    @property
    def count(self) -> int:
        return int(np.prod(self.counts))

    def positions(self) -> list[np.ndarray]:
        """Every node's integer position, one ``(N,)`` array per axis."""
        ids = np.arange(self.count)
        strides = np.cumprod((1, *self.counts[:-1]))
        return [(ids // stride) % count for stride, count in zip(strides, self.counts, strict=True)]

    def band_order(self, radius: float) -> np.ndarray:
        """A node order for a banded solve of couplings within ``radius``: the grid renumbered
        with its axes in the order (fastest first) that makes the largest index offset of the
        stencil, ``sum_a reach_a stride_a``, least, usually the axis of fewest nodes fastest.
        Returns ``order`` with ``order[k]`` the node placed k-th. On these grids it gives a
        narrower band than reverse Cuthill-McKee (benchmarks/perf/direct_solvers.py, study band-order)."""
        counts = np.asarray(self.counts, dtype=np.int64)
        reach = np.minimum(np.floor(radius * (1 + 1e-9) / np.asarray(self.steps)), counts - 1)

        def widest_offset(axes: tuple[int, ...]) -> float:
            strides = np.cumprod(np.concatenate(([1], counts[list(axes[:-1])])))
            return float(np.dot(reach[list(axes)], strides))

        fastest_first = min(permutations(range(len(counts))), key=widest_offset)  # the identity on ties
        ids = np.arange(self.count).reshape(tuple(reversed(self.counts)))  # ids[p_(d-1), ..., p_0]
        slowest_first = [len(counts) - 1 - a for a in reversed(fastest_first)]
        return ids.transpose(slowest_first).ravel()

    def describes(self, points: np.ndarray, positions: list[np.ndarray] | None = None) -> bool:
        """Whether ``points (N, dim)`` are this lattice's nodes, in its order: to 1e-9 of a step
        plus the rounding of coordinates of the box's magnitude (a box far from the origin, say at
        x = 3.6e7, has its grid points a few 1e-9 off ``origin + p * steps``); ``positions`` if
        already at hand."""
        if points.shape != (self.count, len(self.counts)):
            return False
        positions = self.positions() if positions is None else positions
        eps = np.finfo(float).eps
        for axis, (origin, step, count, position) in enumerate(
            zip(self.origin, self.steps, self.counts, positions, strict=True)
        ):
            magnitude = max(abs(origin), abs(origin + (count - 1) * step))
            expected = position * step
            expected += origin
            expected -= points[:, axis]
            if np.abs(expected, out=expected).max(initial=0.0) > 1e-9 * step + 64 * eps * magnitude:
                return False
        return True


#: ``NodeSet.part`` of an interior node, and of a fictitious node outside the domain.
INTERIOR, FICTITIOUS = -1, -2


@dataclass(frozen=True)
class NodeSet:
    """Node coordinates with their boundary parts and outward normals.

    A node set for a fourth-order (or higher) equation may end in *fictitious* nodes outside
    the domain (:mod:`~dtmgen.runtime.fictitious`): ``parent[k]`` is the boundary node the
    fictitious node ``real_count + k`` serves and ``slot[k]`` which of that node's further
    boundary conditions its row carries (1 for the second, ...)."""

    points: np.ndarray  # (N, dim)
    part: np.ndarray  # (N,) index into parts, INTERIOR (-1) or FICTITIOUS (-2)
    parts: tuple[str, ...]
    normals: np.ndarray  # (N, dim), zero for interior nodes
    spacing: float  # the smallest grid spacing (h = h_factor * spacing)
    lattice: Lattice | None = None  # set for an uncarved tensor grid: its supports need no search
    parent: np.ndarray | None = None  # (G,) fictitious nodes: the boundary node each serves
    slot: np.ndarray | None = None  # (G,) fictitious nodes: 1, 2, ...
    #: (N,) each node's own spacing, where the density varies (``spacing`` is then their median and
    #: every node's support and smoothing length scale with its own); None for one spacing
    local_spacing: np.ndarray | None = None

    @property
    def count(self) -> int:
        return len(self.points)

    @property
    def fictitious_count(self) -> int:
        return 0 if self.parent is None else len(self.parent)

    @property
    def real_count(self) -> int:
        """Nodes in the domain (the fictitious ones, if any, come after them)."""
        return self.count - self.fictitious_count

    @property
    def dimension(self) -> int:
        return self.points.shape[1]

    def on(self, part: str) -> np.ndarray:
        return np.flatnonzero(self.part == self.parts.index(part))

    @property
    def interior(self) -> np.ndarray:
        return np.flatnonzero(self.part == INTERIOR)

    def real(self) -> NodeSet:
        """The nodes in the domain, without fictitious nodes."""
        if self.parent is None:
            return self
        n = self.real_count
        local = None if self.local_spacing is None else self.local_spacing[:n]
        return NodeSet(self.points[:n], self.part[:n], self.parts, self.normals[:n], self.spacing, local_spacing=local)


@dataclass(frozen=True)
class _FloatBounds:
    """A domain's bounds as floats, converted once per call from the exact numbers: the lows,
    the highs and the lengths (each ``float(b - a)`` of the exact difference, not the floats')."""

    lows: tuple[float, ...]
    highs: tuple[float, ...]
    lengths: tuple[float, ...]

    @classmethod
    def of(cls, domain) -> _FloatBounds:
        bounds = domain.bounds
        lows, highs = tuple(float(a) for a, _ in bounds), tuple(float(b) for _, b in bounds)
        return cls(lows, highs, tuple(float(b - a) for a, b in bounds))


def grid_counts(
    scene: Scene,
    spacing: float | None = None,
    nodes: int | None = None,
    counts: tuple[int, ...] | None = None,
    *,
    bounds: _FloatBounds | None = None,
) -> tuple[int, ...]:
    """Nodes per axis: from a spacing (rounded to whole intervals), a total count, or given per axis
    (``bounds``: the domain's as floats, where the caller has them)."""
    bounds = _FloatBounds.of(scene.domain) if bounds is None else bounds
    lengths = np.array(bounds.lengths)
    if sum(v is not None for v in (spacing, nodes, counts)) != 1:
        raise NodeError("give exactly one of spacing, nodes or counts per axis")
    if counts is not None:
        counts = tuple(int(c) for c in counts)
        if len(counts) != len(lengths) or min(counts) < 2:
            raise NodeError(f"counts per axis must be {len(lengths)} integers of at least 2, got {counts}")
        return counts
    if spacing is not None:
        if not np.isfinite(spacing) or spacing <= 0:
            raise NodeError(f"spacing must be positive, got {spacing!r}")
        return tuple(int(max(1, round(length / spacing))) + 1 for length in lengths)
    if nodes is None or nodes < 2 ** len(lengths):
        raise NodeError(f"a grid needs at least {2 ** len(lengths)} nodes, got {nodes!r}")
    # search 400 spacings around the estimate for the grid whose total count is closest to N
    # (the first of equals; rounding half to even, as Python's round)
    guess = (np.prod(lengths) / nodes) ** (1 / len(lengths))
    spacings = guess * np.geomspace(0.5, 2.0, 400)
    per_axis = np.maximum(1, np.round(lengths[None, :] / spacings[:, None])).astype(np.int64) + 1
    best = int(np.argmin(np.abs(np.prod(per_axis, axis=1) - nodes)))
    return tuple(int(c) for c in per_axis[best])


def uniform_grid(
    scene: Scene, spacing: float | None = None, nodes: int | None = None, counts: tuple[int, ...] | None = None
) -> NodeSet:
    """The scene's uniform grid (``--spacing D``, ``--nodes N`` or nodes per axis).

    On a domain with a curved part the grid covers the bounding box; grid points outside the
    domain, or closer than half a spacing to a curved part, are dropped and the curved parts
    get nodes about one spacing apart along them.
    """
    bounds = _FloatBounds.of(scene.domain)
    counts = grid_counts(scene, spacing, nodes, counts, bounds=bounds)
    axes = [np.linspace(a, b, n) for a, b, n in zip(bounds.lows, bounds.highs, counts, strict=True)]
    mesh = np.meshgrid(*axes, indexing="ij")
    points = np.stack([m.ravel(order="F") for m in mesh], axis=-1)
    steps = [length / (n - 1) for length, n in zip(bounds.lengths, counts, strict=True)]
    step = min(steps)
    curved = [p for p in scene.domain.parts if not scene.domain.is_planar(p)]
    if curved:
        points = _carve(scene, points, step, curved)
    # a tensor grid of strictly increasing axis values has no coincident nodes: the KD-tree check
    # that classify makes for arbitrary points (0.5 s at 10^6 nodes) is needed only after carving
    distinct = not curved and all(np.all(np.diff(axis) > 0) for axis in axes)
    nodes = classify(scene, points, step, distinct=distinct, bounds=bounds)
    if not distinct:
        return nodes
    lattice = Lattice(bounds.lows, tuple(steps), tuple(counts))
    # checked here, so a rounding this check did not foresee costs the stencil, never the solve
    return replace(nodes, lattice=lattice) if lattice.describes(nodes.points) else nodes


def _carve(scene: Scene, points: np.ndarray, step: float, curved: list[str]) -> np.ndarray:
    """Grid points inside the domain and away from its curves, plus nodes on the curves."""
    domain = scene.domain
    tol = 1e-9 * step
    keep = domain.contains(points, tol)
    on_curve = np.zeros(len(points), dtype=bool)
    for part in curved:
        on_curve |= domain.on_part(part, points, tol)
    curve_points = np.vstack([domain.boundary_points(part, step) for part in curved])
    near = cKDTree(curve_points).query(points)[0] < 0.5 * step
    points = points[keep & (~near | on_curve)]
    # curve nodes that do not duplicate a kept grid point (where a curve meets a box face)
    dist = cKDTree(points).query(curve_points)[0]
    return np.vstack([points, curve_points[dist > 0.5 * step]])


def jittered_grid(scene: Scene, spacing: float, jitter: float, seed: int = 0) -> NodeSet:
    """A uniform grid whose interior nodes move by up to ``jitter * spacing`` per axis.

    A move that would leave the domain or come within a quarter spacing of its boundary is
    not made (that node keeps its grid position).
    """
    if not 0 <= jitter < 0.5:
        raise NodeError(f"jitter must be in [0, 0.5) of the spacing, got {jitter!r}")
    base = uniform_grid(scene, spacing=spacing)
    rng = np.random.default_rng(seed)
    points = base.points.copy()
    inner = np.flatnonzero(base.part < 0)
    moved = points[inner] + rng.uniform(-jitter, jitter, size=(len(inner), base.dimension)) * base.spacing
    ok = _well_inside(scene, moved, base.points[base.part >= 0], 0.25 * base.spacing)
    points[inner[ok]] = moved[ok]
    return classify(scene, points, base.spacing)


def quasi_random(scene: Scene, spacing: float, seed: int = 0) -> NodeSet:
    """Boundary nodes of the uniform grid plus a scrambled Halton interior of similar density.

    Interior points are drawn over the bounding box and kept when they lie inside the domain at
    least a quarter spacing from its boundary, until there are as many as the grid's interior.
    """
    base = uniform_grid(scene, spacing=spacing)
    boundary = base.points[base.part >= 0]
    count = int((base.part < 0).sum())
    lows = np.array([float(a) for a, _ in scene.domain.bounds])
    highs = np.array([float(b) for _, b in scene.domain.bounds])
    from scipy.stats import qmc  # imported here: scipy.stats costs 0.4 s of start-up

    sampler = qmc.Halton(d=base.dimension, scramble=True, seed=seed)
    kept = np.empty((0, base.dimension))
    while len(kept) < count:
        sample = lows + sampler.random(2 * count) * (highs - lows)
        kept = np.vstack([kept, sample[_well_inside(scene, sample, boundary, 0.25 * base.spacing)]])
    return classify(scene, np.vstack([boundary, kept[:count]]), base.spacing)


def _well_inside(scene: Scene, points: np.ndarray, boundary: np.ndarray, margin: float) -> np.ndarray:
    """Inside the domain and at least ``margin`` from every boundary node and box face."""
    lows = np.array([float(a) for a, _ in scene.domain.bounds])
    highs = np.array([float(b) for _, b in scene.domain.bounds])
    inside = scene.domain.contains(points, 0.0) & np.all((points > lows + margin) & (points < highs - margin), axis=1)
    if len(boundary):
        inside &= cKDTree(boundary).query(points)[0] > margin
    for part in scene.domain.parts:
        if not scene.domain.is_planar(part):
            inside &= ~scene.domain.on_part(part, points, margin)
    return inside


def classify(
    scene: Scene, points: np.ndarray, spacing: float, distinct: bool = False, *, bounds: _FloatBounds | None = None
) -> NodeSet:
    """Validate points and give each its boundary part and normal.

    ``distinct=True`` skips the search for coincident nodes, for point sets distinct by
    construction (an uncarved tensor grid); ``bounds``: the domain's as floats, where the caller
    has them."""
    points = np.asarray(points, dtype=float)
    dim = scene.dimension
    if points.ndim != 2 or points.shape[1] != dim:
        raise NodeError(f"points must have shape (N, {dim})")
    bad = np.flatnonzero(~np.logical_and.reduce([np.isfinite(column) for column in points.T]))  # per axis: fast
    if bad.size:
        raise NodeError(f"node {bad[0]} has a non-finite coordinate {points[bad[0]].tolist()}")
    bounds = _FloatBounds.of(scene.domain) if bounds is None else bounds
    lows, highs = np.array(bounds.lows), np.array(bounds.highs)
    tol = 1e-9 * max(1.0, float(np.max(highs - lows)))
    outside = np.flatnonzero(~scene.domain.contains(points, tol))
    if outside.size:
        i = outside[0]
        raise NodeError(f"node {i} at {points[i].tolist()} lies outside the domain {scene.domain.describe()}")
    pairs = set() if distinct else cKDTree(points).query_pairs(r=1e-9 * spacing)
    if pairs:
        i, j = sorted(next(iter(pairs)))
        raise NodeError(f"nodes {i} and {j} coincide at {points[i].tolist()}; remove duplicates")
    parts = scene.domain.parts
    # which [[boundary]] entry governs each part: the latest one that names it
    rank = {}
    for p in parts:
        active = scene.conditions_on(p)
        rank[p] = max(scene.boundary.index(bc) for bc in active)
    part = np.full(len(points), -1)
    best = np.full(len(points), -1)
    normals = np.zeros_like(points)
    curve_tol = 1e-6 * spacing  # curve nodes are computed with trigonometry
    for index, p in enumerate(parts):
        on = scene.domain.on_part(p, points, tol if scene.domain.is_planar(p) else curve_tol)
        take = on & (rank[p] > best)
        part[take] = index
        best[take] = rank[p]
        if take.any():
            normals[take] = scene.domain.normals(p, points[take])
    return NodeSet(points, part, parts, normals, float(spacing))
