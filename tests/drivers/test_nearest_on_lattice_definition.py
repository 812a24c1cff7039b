"""nearest_on_lattice (the mirror classes' cut, or each class's own) against its definition: the
ring cut of nearest_supports applied to find_neighbours' rows of the same grid, node by node, on
random 1D-3D tensor grids (equal, unequal, nearly equal, one-ulp-apart and integer-ratio steps;
2-12 nodes an axis; radii on and off a ring; nodes without a fit)."""

import numpy as np
import pytest

from dtmgen.drivers import estimate_supports
from dtmgen.runtime.neighbours import find_neighbours
from dtmgen.runtime.nodes.grid import Lattice, NodeSet


def _nodes(lattice: Lattice) -> NodeSet:
    axes = [
        np.linspace(o, o + s * (c - 1), c)
        for o, s, c in zip(lattice.origin, lattice.steps, lattice.counts, strict=True)
    ]
    points = np.stack([m.ravel(order="F") for m in np.meshgrid(*axes, indexing="ij")], axis=-1)
    return NodeSet(points, np.full(len(points), -1), (), np.zeros_like(points), min(lattice.steps), lattice)


def _definition(nodes: NodeSet, radius: float, keep: int, alone):
    """nearest_supports' cut of the searched supports (None: the whole supports), the nodes
    without a fit reduced to themselves as supports_rows_use leaves them."""
    nb = find_neighbours(nodes.points, radius, nodes.lattice)
    columns, n = np.ascontiguousarray(nodes.points.T), nodes.count

    def square(rows, column):
        neighbour = nb.index[:, column] if rows is None else nb.index[rows, column]
        centre = slice(None) if rows is None else rows
        return sum((np.take(axis, neighbour) - axis[centre]) ** 2 for axis in columns)

    cut = None if keep >= nb.width else estimate_supports._ring_cut(square, nb.mask, keep)
    if cut is None:
        return None
    index = np.where(cut, nb.index[:, : cut.shape[1]], np.arange(n)[:, None])
    if alone is not None and alone.any():
        ids = np.flatnonzero(alone)
        index[ids] = ids[:, None]
        cut[ids, 1:] = False
    return index, cut


def _random_lattice(rng) -> tuple[Lattice, float]:
    dim = int(rng.integers(1, 4))
    counts = tuple(int(c) for c in rng.integers(2, 13, dim))
    base = float(rng.choice([0.1, 0.125, 1 / 7, 2 / 9]))
    kind = rng.integers(5)
    if kind == 0:
        steps = (base,) * dim
    elif kind == 1:
        steps = tuple(float(s) for s in rng.uniform(0.05, 0.2, dim))
    elif kind == 2:  # a box whose extents round to slightly different steps
        steps = tuple(base * (1 + float(e)) for e in rng.uniform(-0.03, 0.03, dim))
    elif kind == 3:
        steps = tuple(float(np.nextafter(base, 1.0)) if rng.random() < 0.5 else base for _ in range(dim))
    else:
        steps = tuple(base * float(rng.choice([1, 2, 3])) for _ in range(dim))
    origin = tuple(float(o) for o in rng.choice([0.0, -1.0, 0.37], dim))
    radius = float(rng.uniform(1.0, 6.0)) * min(steps)
    if rng.random() < 0.2:  # a radius on a ring
        radius = float(rng.integers(1, 6)) * min(steps)
    return Lattice(origin, steps, counts), radius


def test_nearest_on_lattice_is_the_cut_of_the_searched_supports_on_random_grids(monkeypatch):
    rng = np.random.default_rng(11)
    mirrored = compared = 0
    real, used = estimate_supports._mirror_rows, []
    monkeypatch.setattr(estimate_supports, "_mirror_rows", lambda *a: used.append(real(*a)) or used[-1])
    for _ in range(400):
        lattice, radius = _random_lattice(rng)
        nodes = _nodes(lattice)
        stencil = estimate_supports.lattice_stencil(lattice.steps, radius * (1 + 1e-9), lattice.counts)
        keep = int(rng.integers(1, len(stencil) + 2))
        alone = rng.random(nodes.count) < rng.choice([0.0, 0.3, 0.9, 1.0]) if rng.random() < 0.5 else None
        used.clear()
        built = estimate_supports.nearest_on_lattice(nodes, radius, keep, alone)
        expected = _definition(nodes, radius, keep, alone)
        assert (built is None) == (expected is None)
        if built is None:
            continue
        compared += 1
        mirrored += used[0] is not None
        np.testing.assert_array_equal(built.index, expected[0])
        np.testing.assert_array_equal(built.mask, expected[1])
        # every kept neighbour within the radius; nodes of one class share their row of index differences
        offsets = nodes.points[built.index] - nodes.points[:, None, :]
        assert np.where(built.mask, np.linalg.norm(offsets, axis=2), 0.0).max() <= built.radius * (1 + 1e-12)
        rows = np.where(built.mask, built.index.astype(np.int64) - np.arange(nodes.count)[:, None], -(2**40))
        for c in np.unique(built.classes):
            members = rows[built.classes == c]
            assert (members == members[0]).all()
    assert compared > 150 and 50 < mirrored < compared  # both the mirror classes' cut and each class's own


def test_the_radius_is_the_farthest_kept_neighbours_where_each_class_is_cut_on_its_own():
    lattice = Lattice((0.0, 0.0), (0.1, 0.10001), (9, 9))  # (1, 0) and (0, 1) within RING_QUANTUM: no mirror classes
    nodes = _nodes(lattice)
    p = lattice.positions()
    boundary = (p[0] == 0) | (p[0] == 8) | (p[1] == 0) | (p[1] == 8)  # Dirichlet faces: no fit
    built = estimate_supports.nearest_on_lattice(nodes, 0.35, 9, boundary)
    offsets = nodes.points[built.index] - nodes.points[:, None, :]
    farthest = np.where(built.mask, np.linalg.norm(offsets, axis=2), 0.0).max()
    assert built.radius == pytest.approx(farthest, rel=1e-12)
