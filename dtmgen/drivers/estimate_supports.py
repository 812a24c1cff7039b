"""The error estimate's reference supports: each node's nearest neighbours within the default
support of the reference's order (:func:`nearest_supports`, found without the default support's
rows on a tensor grid: :func:`nearest_on_lattice`), and the supports of the nodes no global row
fits reduced to the node itself (:func:`supports_rows_use`). dtmgen/drivers/estimate.py says why a
reference takes them; docs/estimates.md, "What the references compute", measures them."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..runtime.neighbours import Neighbourhood, index_dtype, lattice_bands, lattice_stencil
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
    The radius is that of the farthest kept neighbour (every kept one lies within it; the rows were
    cut from the supports within ``radius``), so a stencil reaching across half the grid that the
    cut rows do not reach still lets the local fits find their patterns from index differences.

    On a lattice a node's row is the stencil's offsets that stay on the grid, in the stencil's
    canonical order (:func:`~dtmgen.runtime.neighbours._supports_on_lattice`), and which of them
    stay depends only on the node's distances to the faces capped at the stencil's reach: the
    interior and a few dozen (2D) to a few hundred (3D) classes near the faces. Each class's row is
    cut once, on the offsets' squared lengths (equal distances on the lattice are equal to the
    rounding, far within :data:`RING_EQUAL`; distinct ones differ by far more than
    :data:`RING_QUANTUM`), and its kept offsets written to its nodes: ``N x`` the kept width
    instead of ``N x`` the stencil's (3D at order 6: 123 of 509 columns), and no cut per node.
    Where the stencil's distances fall in separate rings in its order, a class's cut is the set of
    its offsets up to the ring of its ``keep``-th, which a mirror image of the grid maps to the
    mirror image's cut: the classes are cut once per mirror class (:func:`_mirror_rows`: on a 9^3
    grid at order 6, 35 cuts of the stencil's 509 offsets for its 729 classes, whose rows are then
    written for the 343 classes of nodes with a fit only), else each class on its own
    (:func:`_class_rows`)."""
    lattice = nodes.lattice
    if lattice is None or lattice.count != nodes.count:
        return None
    positions = lattice.positions()
    if not lattice.describes(nodes.points, positions):
        return None
    r = radius * (1 + 1e-9)  # find_neighbours' closed ball
    stencil = lattice_stencil(lattice.steps, r, lattice.counts)
    physical = stencil * np.asarray(lattice.steps)
    lengths = np.einsum("sd,sd->s", physical, physical)  # squared distances, in the stencil's order
    n = lattice.count
    need = None if alone is None or not np.any(alone) else ~np.asarray(alone, dtype=bool)
    rows = _mirror_rows(lattice, positions, stencil, lengths, keep, need)
    if rows is None:
        rows = _class_rows(lattice, positions, r, lengths, keep, need)
    if rows is None:
        return None
    row_flat, kept, node_class, interior, farthest = rows
    dtype = index_dtype(n)
    index = np.empty((n, kept.shape[1]), dtype=dtype)
    mask = np.empty((n, kept.shape[1]), dtype=bool)
    edge = np.arange(n) if interior is None else np.flatnonzero(node_class != interior)
    if interior is not None:
        index[:] = row_flat[interior].astype(dtype)
        index += np.arange(n, dtype=dtype)[:, None]
        mask[:] = kept[interior]
    if edge.size:
        which = node_class[edge]
        rows = row_flat[which].astype(dtype)
        rows += edge.astype(dtype)[:, None]
        index[edge] = rows
        mask[edge] = kept[which]
    if need is not None:
        ids = np.flatnonzero(~need)
        index[ids] = ids.astype(dtype)[:, None]
        mask[ids, 0] = True
        mask[ids, 1:] = False
        node_class = node_class.copy()
        node_class[ids] = len(row_flat)  # one more class: the node itself
    return Neighbourhood(index, mask, float(np.sqrt(farthest)), node_class)


def _mirror_rows(lattice, positions, stencil: np.ndarray, lengths: np.ndarray, keep: int, need: np.ndarray | None):
    """The class rows of :func:`nearest_on_lattice` from one cut per mirror class, ``(row_flat,
    row_mask, node_class, interior, farthest)`` as :func:`_class_rows`' (the rows of classes
    without a fit left empty); None where the stencil's order does not keep its rings apart (then
    each class is cut on its own) or the nearest supports are the whole ones.

    A node's class is its pair ``(low, high)`` of capped distances to the faces on each axis, the
    grid a box, so the classes are every combination of each axis's pairs. A mirror image ``S``
    (flip an axis, swap two axes of the same step and reach) maps a class's stencil offsets that
    stay on the grid to another class's and keeps every squared length. Where the stencil lists its
    rings (lengths equal within :data:`RING_EQUAL`) one after another, each ring beyond the one
    before by more than :data:`RING_QUANTUM`, :func:`_class_rows`' cut of a class is the set of its
    offsets up to the ring of its ``keep``-th (all of them where it has fewer), a prefix of its row:
    ``S`` of one class's cut is its image's, listed in the stencil's order. Each canonical class
    (axes with ``low <= high``, axes of one step and reach in increasing pairs) is cut once; every
    other class with a fit (``need``; None: all) takes its canonical class's kept offsets mapped by
    its ``S``, sorted into the stencil's order. The same rows, width and classes as
    :func:`_class_rows`' (``tests/drivers/test_estimate_support.py``)."""
    s, dim = stencil.shape
    ring = np.concatenate([[0], np.cumsum(lengths[1:] > lengths[:-1] * (1 + RING_EQUAL))])
    if np.any(lengths[1:] < lengths[:-1] * (1 - RING_EQUAL)):  # a ring listed after a longer one
        return None
    starts = np.flatnonzero(np.diff(ring)) + 1
    if np.any(lengths[starts] <= lengths[starts - 1] * (1 + RING_QUANTUM)):  # rings too close to tell apart
        return None
    counts = np.asarray(lattice.counts, dtype=np.int64)
    steps = np.asarray(lattice.steps, dtype=float)
    reach = np.abs(stencil).max(axis=0)
    # each axis's (low, high) pairs and each position's pair
    pairs, of_position = [], []
    for count, k in zip(counts, reach, strict=True):
        p = np.arange(count)
        code = np.minimum(p, k) * (k + 1) + np.minimum(count - 1 - p, k)
        _, first, inverse = np.unique(code, return_index=True, return_inverse=True)
        pairs.append(np.stack([np.minimum(first, k), np.minimum(count - 1 - first, k)], axis=1))
        of_position.append(inverse.ravel())
    sizes = np.array([len(p) for p in pairs])
    radix = np.cumprod(np.concatenate(([1], sizes[:-1])))
    node_class = np.zeros(lattice.count, dtype=np.int64)
    for position, pos_class, base in zip(positions, of_position, radix, strict=True):
        node_class += pos_class[position] * base
    u = int(np.prod(sizes))
    digits = np.stack(np.unravel_index(np.arange(u), sizes[::-1])[::-1], axis=1)  # (u, dim), axis 0 fastest
    low = np.stack([pairs[a][digits[:, a], 0] for a in range(dim)], axis=1)
    high = np.stack([pairs[a][digits[:, a], 1] for a in range(dim)], axis=1)
    flip = low > high
    small, large = np.minimum(low, high), np.maximum(low, high)
    top = int(reach.max()) + 1
    key = small * top + large  # (u, dim)
    # axes of one step and reach may swap: within each such group, the axes in increasing pairs
    source = np.broadcast_to(np.arange(dim), (u, dim)).copy()  # canonical axis i is the class's axis source[:, i]
    table = np.full(int(np.prod(2 * reach + 1)), -1, dtype=np.int64)
    box = np.cumprod(np.concatenate(([1], (2 * reach + 1)[:-1])))
    table[(stencil + reach) @ box] = np.arange(s)
    for group in _swappable_axes(steps, reach):
        for a, b in zip(group[:-1], group[1:], strict=True):  # the stencil is the same under each swap
            swapped = stencil.copy()
            swapped[:, [a, b]] = stencil[:, [b, a]]
            if np.any(table[(swapped + reach) @ box] < 0):
                return None
        order = np.argsort(key[:, group], axis=1, kind="stable")
        source[:, group] = np.asarray(group)[order]
    canonical_key = np.take_along_axis(key, source, axis=1)
    code = canonical_key @ (top * top) ** np.arange(dim)
    codes, canonical_of, inverse = np.unique(code, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    # each canonical class's cut: its offsets up to the ring of its keep-th
    c_low = np.take_along_axis(small, source, axis=1)[canonical_of]
    c_high = np.take_along_axis(large, source, axis=1)[canonical_of]
    valid = np.ones((len(codes), s), dtype=bool)
    for a in range(dim):
        valid &= (stencil[None, :, a] >= -c_low[:, a, None]) & (stencil[None, :, a] <= c_high[:, a, None])
    staying = valid.sum(axis=1)
    width = int(staying.max())
    if keep >= width:
        return None
    kept = _ring_cut_classes(valid, lengths, keep)
    sizes_kept = kept.sum(axis=1)
    kept_width = max(keep, int(sizes_kept.max()))
    if kept_width >= width:
        return None
    # the classes with a fit: their canonical class's kept offsets mapped by their S, in stencil order
    wanted = np.zeros(u, dtype=bool)
    wanted[node_class if need is None else node_class[need]] = True
    members = np.flatnonzero(wanted)
    farthest = float(np.max(np.where(kept[np.unique(inverse[members])], lengths[None, :], 0.0), initial=0.0))
    order = np.argsort(~kept, axis=1, kind="stable")[:, :kept_width]  # each canonical class's kept first
    # S's image of a canonical offset o, as its place in the box table: sum_i o_i sign_a box_a (a = source_i)
    sign = np.where(np.take_along_axis(flip[members], source[members], axis=1), -1, 1)
    weight = sign * box[source[members]]  # (members, dim)
    at = np.full((len(members), kept_width), int(reach @ box), dtype=np.int64)
    offsets = stencil[order]  # (c, kept_width, dim)
    taken = inverse[members]
    for i in range(dim):
        at += offsets[taken, :, i] * weight[:, i, None]
    at = table[at]  # stencil positions
    at[~np.take_along_axis(kept, order, axis=1)[taken]] = s  # padding last
    at.sort(axis=1)
    flat = np.concatenate([stencil @ np.cumprod(np.concatenate(([1], counts[:-1]))), [0]])
    row_flat = np.zeros((u, kept_width), dtype=np.int64)
    row_mask = np.zeros((u, kept_width), dtype=bool)
    row_flat[members] = flat[at]
    row_mask[members] = at < s
    inner = []  # the interior class (the whole stencil on the grid), where some node has it
    for p, k in zip(pairs, reach, strict=True):
        hit = np.flatnonzero((p[:, 0] == k) & (p[:, 1] == k))
        inner.append(int(hit[0]) if hit.size else -1)
    inner = int(np.dot(inner, radix)) if min(inner) >= 0 else None
    interior = inner if inner is not None and wanted[inner] else None
    return row_flat, row_mask, node_class, interior, farthest


def _ring_cut_classes(valid: np.ndarray, lengths: np.ndarray, keep: int) -> np.ndarray:
    """The kept offsets ``(classes, s)`` of classes whose offsets on the grid are ``valid``, on a
    stencil whose rings stand apart in its order (:func:`_mirror_rows`): every offset up to the ring
    of the ``keep``-th (of squared length within :data:`RING_EQUAL` of its), all of them in a class
    with fewer."""
    full = valid.sum(axis=1) >= keep
    at_keep = np.argmax(np.cumsum(valid, axis=1) >= keep, axis=1)
    last = np.where(full, lengths[at_keep], np.inf)
    return valid & (lengths[None, :] <= last[:, None] * (1 + RING_EQUAL))


def _swappable_axes(steps: np.ndarray, reach: np.ndarray) -> list[list[int]]:
    """Groups (two axes or more) of axes with the same step and stencil reach."""
    groups: dict = {}
    for a, (step, k) in enumerate(zip(steps.tolist(), reach.tolist(), strict=True)):
        groups.setdefault((step, k), []).append(a)
    return [g for g in groups.values() if len(g) > 1]


def _class_rows(lattice, positions, r: float, lengths: np.ndarray, keep: int, need: np.ndarray | None = None):
    """The class rows of :func:`nearest_on_lattice`, each class cut on its own (the interior's
    first, where there is one): ``(row_flat, row_mask, node_class, interior, farthest)``, or None
    where the nearest supports are the whole ones. ``farthest``: the squared distance of the
    farthest kept neighbour of the classes of nodes that ``need`` a fit (all, where None), as
    :func:`_mirror_rows`' is."""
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
    rows, at = np.nonzero(kept)
    columns = rank[rows, at] - 1
    row_mask = np.zeros((len(valid), kept_width), dtype=bool)
    row_mask[rows, columns] = True
    row_flat = np.zeros((len(valid), kept_width), dtype=np.int64)
    row_flat[rows, columns] = flat[at]
    node_class = np.zeros(n, dtype=np.int64)  # each node's row of the class rows (Neighbourhood.classes)
    if edge.size:
        node_class[edge] = which.ravel() + (1 if interior else 0)
    fitted = np.unique(node_class if need is None else node_class[need])
    farthest = float(np.max(np.where(kept[fitted], lengths[None, :], 0.0), initial=0.0))
    return row_flat, row_mask, node_class, 0 if interior else None, farthest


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
