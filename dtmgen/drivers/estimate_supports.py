"""The error estimate's reference supports: each node's nearest neighbours within the default
support of the reference's order (:func:`nearest_supports`, found without the default support's
rows on a tensor grid: :func:`nearest_on_lattice`), and the supports of the nodes no global row
fits reduced to the node itself (:func:`supports_rows_use`). dtmgen/drivers/estimate.py says why a
reference takes them; docs/estimates.md, "What the references compute", measures them."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..runtime.neighbours import Neighbourhood, index_dtype, lattice_bands
from ..runtime.nodes import NodeSet
from ..runtime.support import module_unknowns

#: Relative difference of squared distances within which the canonical order's quantised distance
#: (2^-18 of the radius and finer, runtime/neighbours.py) may order neighbours by their offsets
#: instead: a ring of equal distances is looked for until a row's distances leave it.
RING_QUANTUM = 1e-3
#: A neighbour at a squared distance within this relative tolerance of the last kept one is of its
#: ring and kept (:func:`nearest_supports`): equal distances on a lattice, up to rounding.
RING_EQUAL = 1e-9


def nearest_count(module, per_unknown: float) -> int:
    """The neighbours a nearest support keeps before its last ring: ``ceil(per_unknown x unknowns /
    fields)`` of a node under ``module``."""
    return int(np.ceil(per_unknown * module_unknowns(module) / len(module.FIELDS)))


def nearest_supports(setup, per_unknown: float) -> Neighbourhood:
    """The setup's supports cut to each node's nearest neighbours: the closest ``ceil(per_unknown x
    unknowns / fields)`` of them (the node itself among them), and every other at the same distance
    as the last one kept, so that a ring of equal distances is kept whole (rows of one neighbour
    pattern stay one pattern, symmetric as before). A node with fewer neighbours keeps them all.
    The rows are in canonical order (by distance, :func:`~dtmgen.runtime.neighbours.find_neighbours`),
    so the kept ones are the first of each row and those after them within :data:`RING_EQUAL` of the
    last kept distance; the mask marks them, and is not always a prefix (a neighbour within the
    canonical order's quantisation of that distance but beyond :data:`RING_EQUAL` is left out, and
    the ring's rest after it kept). The radius stays the search's, from which the rows were cut."""
    nb = setup.neighbours
    keep = nearest_count(setup.module, per_unknown)
    if keep >= nb.width:
        return nb
    n = len(nb.index)
    columns = np.ascontiguousarray(setup.nodes.points.T)

    def square(rows, column):  # squared distances to the neighbour in ``column`` of ``rows`` (None: all)
        total = np.zeros(n if rows is None else len(rows))
        neighbour = nb.index[:, column] if rows is None else nb.index[rows, column]
        for axis in columns:
            part = np.take(axis, neighbour) - (axis if rows is None else np.take(axis, rows))
            total += part * part
        return total

    cut = _ring_cut(square, nb.mask, keep)
    if cut is None:
        return nb
    mask = cut
    width = mask.shape[1]
    index = np.where(mask, nb.index[:, :width], np.arange(len(mask), dtype=nb.index.dtype)[:, None])  # padding: itself
    return Neighbourhood(index, mask, nb.radius)


def _ring_cut(square: Callable, mask: np.ndarray, keep: int) -> np.ndarray | None:
    """The kept neighbours' mask ``(n, width)`` of rows in canonical order whose first ``keep`` are
    kept and then the rest of the last kept one's ring (:func:`nearest_supports`), or None where
    that is every row whole. ``square(rows, column)``: the squared distances to the neighbours in
    ``column`` of ``rows`` (None: every row)."""
    whole = mask.shape[1]
    # the farthest kept distance, and the rest of its ring: the columns after it, one at a time, for
    # the rows whose distances there still lie within the canonical order's quantisation of it
    last = square(None, keep - 1)
    going = mask[:, keep - 1].copy()  # a node with fewer than keep neighbours keeps them all
    kept_rows = []  # per column from keep: the rows that keep it
    for column in range(keep, whole):
        rows = np.flatnonzero(going)
        if not rows.size:
            break
        distance, inside = square(rows, column), mask[rows, column]
        kept_rows.append(rows[inside & (distance <= last[rows] * (1 + RING_EQUAL))])
        going[rows[~(inside & (distance <= last[rows] * (1 + RING_QUANTUM)))]] = False
    used = [j for j, rows in enumerate(kept_rows) if rows.size]
    width = keep + (used[-1] + 1 if used else 0)
    if width >= whole:
        return None
    kept = mask[:, :width].copy()
    kept[:, keep:] = False
    for j in used:
        kept[kept_rows[j], keep + j] = True
    return kept


def nearest_on_lattice(
    nodes: NodeSet, radius: float, keep: int, alone: np.ndarray | None = None
) -> Neighbourhood | None:
    """:func:`nearest_supports` of the supports within ``radius`` of a tensor grid's nodes, without
    those supports: the same index and mask, or None where the nodes are not all of a lattice's (or
    the nearest supports are the whole ones, for which the search is the way). ``alone``: the nodes
    whose supports are the node itself, as :func:`supports_rows_use` leaves them (written so at once).

    On a lattice a node's row is the stencil's offsets that stay on the grid, in the stencil's
    canonical order (:func:`~dtmgen.runtime.neighbours._supports_on_lattice`), and which of them
    stay depends only on the node's distances to the faces capped at the stencil's reach: the
    interior and a few dozen (2D) to a few hundred (3D) classes near the faces. Each class's row is
    cut once, on the offsets' squared lengths (equal distances on the lattice are equal to the
    rounding, far within :data:`RING_EQUAL`; distinct ones differ by far more than
    :data:`RING_QUANTUM`), and its kept offsets written to its nodes: ``N x`` the kept width
    instead of ``N x`` the stencil's (3D at order 6: 123 of 509 columns), and no cut per node."""
    lattice = nodes.lattice
    if lattice is None or lattice.count != nodes.count:
        return None
    positions = lattice.positions()
    if not lattice.describes(nodes.points, positions):
        return None
    r = radius * (1 + 1e-9)  # find_neighbours' closed ball
    bands = lattice_bands(lattice, positions, r)
    stencil, flat, edge, which, valid = bands.stencil, bands.flat, bands.edge, bands.which, bands.valid
    n, s = lattice.count, len(stencil)
    interior = len(edge) < n
    width = s if interior else int(valid.sum(axis=1).max(initial=1))
    if keep >= width:
        return None
    # the class rows (the interior's first, where there is one): the offsets that stay, in stencil order,
    # each at the column of its rank among them; the cut of :func:`_ring_cut` on them, by rank
    valid = np.concatenate([np.ones((1, s), dtype=bool), valid]) if interior else valid
    rank = np.cumsum(valid, axis=1, dtype=np.int32)  # 1-based column of each staying offset in its class's row
    physical = stencil * np.asarray(lattice.steps)
    lengths = np.einsum("sd,sd->s", physical, physical)  # squared distances, in the stencil's order
    at_keep = np.argmax(rank >= keep, axis=1)  # the stencil position of each class's keep-th offset
    full = rank[:, -1] >= keep  # classes with fewer keep all theirs
    last = np.where(full, lengths[at_keep], np.inf)
    # past the keep-th: the rest of its ring, while the distances stay within the ring's
    # quantisation (the stencil is in canonical order, so a row leaves it once and for all)
    after = rank > keep
    ring = after & (lengths[None, :] <= last[:, None] * (1 + RING_EQUAL))
    beyond = after & valid & (lengths[None, :] > last[:, None] * (1 + RING_QUANTUM))
    leaves = np.where(beyond.any(axis=1), np.argmax(beyond, axis=1), s)  # where each row leaves the ring
    ring &= np.arange(s)[None, :] < leaves[:, None]
    kept = valid & (~after | ring)
    kept_width = max(keep, int(np.max(np.where(kept, rank, 0))))
    if kept_width >= width:
        return None
    rows, positions = np.nonzero(kept)
    columns = rank[rows, positions] - 1
    row_mask = np.zeros((len(valid), kept_width), dtype=bool)
    row_mask[rows, columns] = True
    row_flat = np.zeros((len(valid), kept_width), dtype=np.int64)
    row_flat[rows, columns] = flat[positions]
    kept = row_mask
    dtype = index_dtype(n)
    index = np.empty((n, kept_width), dtype=dtype)
    mask = np.empty((n, kept_width), dtype=bool)
    node_class = np.zeros(n, dtype=np.int32)  # each node's row of the class rows (Neighbourhood.classes)
    if interior:
        index[:] = row_flat[0].astype(dtype)
        index += np.arange(n, dtype=dtype)[:, None]
        mask[:] = kept[0]
    if edge.size:
        which = which.ravel() + (1 if interior else 0)
        rows = row_flat[which].astype(dtype)
        rows += edge.astype(dtype)[:, None]
        index[edge] = rows
        mask[edge] = kept[which]
        node_class[edge] = which
    if alone is not None and np.any(alone):
        ids = np.flatnonzero(alone)
        index[ids] = ids.astype(dtype)[:, None]
        mask[ids, 1:] = False
        node_class[ids] = len(valid)  # one more class: the node itself
    return Neighbourhood(index, mask, radius, node_class)


def supports_rows_use(neighbours: Neighbourhood, required: np.ndarray) -> Neighbourhood:
    """The supports with each node whose fit no global row uses (``required`` false: every field
    set by a Dirichlet row, a fictitious node) reduced to the node itself. A reference needs its
    nodal values only, not the fitted coefficients of such nodes (a solve keeps them for its
    result), so their fits are left out: the reduced nodes share one pattern of one neighbour,
    fitted once (reported in the fits' conditions, refused nowhere: no row uses it). The fits and
    rows of the other nodes are those of the whole supports, their neighbours the same. On a
    3D grid with Dirichlet faces this is more than half the nodes (386 of 729 at 9^3)."""
    off = ~np.asarray(required, dtype=bool)
    if not off.any():
        return neighbours
    index, mask = neighbours.index.copy(), neighbours.mask.copy()
    index[off] = np.flatnonzero(off).astype(index.dtype)[:, None]  # padding is the node itself
    mask[off, 1:] = False
    classes = neighbours.classes
    if classes is not None:  # the reduced nodes: one more class, their rows all the node itself
        classes = classes.copy()
        classes[off] = int(classes.max(initial=0)) + 1
    return Neighbourhood(index, mask, neighbours.radius, classes)
