"""The global sparse system: one row per node and field, imposed by the "direct method".

Unknowns are the nodal values ``T[i, f]`` (global index ``i * F + f``). Rows:

* interior node, full Taylor basis (``ssph`` family): the PDE collocated at the node, i.e.
  the generated ``CONSTRAINTS`` rows at index 0 applied to the fitted coefficients (Eq. 5.33);
* interior node, reduced basis (``dtm`` family, PDE built in): the nodal value equals the
  node's own fitted expansion at the node, ``T_i = u_i(x_i)``;
* boundary node: a Dirichlet condition sets the nodal value directly (Eq. 5.35); a natural
  condition applies the generated ``BOUNDARY_ROWS`` at index 0 to the fitted coefficients
  (Eq. 5.36).

The fitted (physical) coefficients of node ``i`` are ``c_i = U (R~ (H_i T + o_i) + K~ s_i)``
with ``U`` the unscaling ``1 / h^degree``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps

from .fictitious import fictitious_of
from .linear import SolveError
from .local import CHUNK, LocalFits, ScaledBasis
from .local_algebra import pattern_batches
from .negligible import NEGLIGIBLE, drop_negligible, row_largest, scale_rows
from .neighbours import Neighbourhood
from .nodes import NodeSet
from .refine import EXTENDED, consistent_weights, monomials_at_neighbours
from .threads import map_blocks

#: ``entries(lo, hi) -> (columns, values)`` of a block's rows ``lo:hi``, in row order.
Entries = Callable[[int, int], tuple[np.ndarray, np.ndarray]]

#: How a block's rows hold their columns: in any order with repeats, in non-decreasing order
#: with repeats, or distinct and increasing (ordered: a matrix is as ordered as its least ordered block).
UNSORTED, SORTED, CANONICAL = 0, 1, 2

#: The fits' rows are written with their columns in order (each support's indices sorted in its
#: chunk's thread, a shared pattern's order found once), so SciPy only adds the padding's repeats
#: instead of sorting every row in one thread (``csr_sort_indices``): 0.5-0.9x the scattered
#: assembly from 700 to 10^5 nodes, 0.8-1.0x a grid's, the same matrix (the padding's repeated
#: columns carry zero weights). False: SciPy sorts (benchmarks/perf/perf_scattered.py compares both).
ROWS_IN_ORDER = True


@dataclass(frozen=True)
class GlobalSystem:
    matrix: sps.csr_matrix
    rhs: np.ndarray
    direct: np.ndarray  # (N * F,) bool: rows that set a nodal value directly (Dirichlet)
    #: ``assemble(equilibrate=True)``: each row's scale (the matrix is equilibrated and pruned, ``rhs``
    #: not yet scaled); None: the matrix as assembled
    scale: np.ndarray | None = None


class RowBlocks:
    """Entries of a sparse matrix as blocks of whole rows, written once, straight into CSR.

    A block names its rows (distinct within the block) and their lengths up front and gives its
    entries chunk by chunk, from a function of a row range. ``build`` counts the entries per
    row, allocates the CSR arrays once and writes each chunk at its rows' running fill (the
    chunks of one block over a thread pool: their rows, hence their places, are disjoint), then
    sums duplicates once (without a row sort where every block's rows come in column order). No
    COO triplets (24 bytes an entry) and no entries held in blocks beside the matrix: at 10^6
    nodes, fresh memory is much of the assembly's cost."""

    def __init__(self, shape: tuple[int, int], dtype=np.float64):
        self.shape, self.dtype = shape, dtype
        self.blocks: list[tuple[np.ndarray, np.ndarray, Entries, int]] = []
        self.final: list[tuple[np.ndarray, np.ndarray, np.ndarray, PatternTable]] = []

    def add(
        self,
        rows: np.ndarray,
        cols: np.ndarray,
        vals: np.ndarray,
        lengths: np.ndarray | None = None,
        canonical: bool = False,
    ) -> None:
        """Rows with ``lengths`` entries each (all equal to ``cols.size / len(rows)`` if None),
        given in row order; ``canonical``: each row's columns are distinct and in order."""
        cols, vals = cols.ravel(), vals.ravel()
        if lengths is None:
            lengths = np.full(len(rows), cols.size // max(1, len(rows)), dtype=np.int64)
        self.add_chunked(rows, lengths, lambda lo, hi: (cols, vals), chunk=max(1, len(rows)), canonical=canonical)

    def add_chunked(
        self, rows: np.ndarray, lengths: np.ndarray | int, entries: Entries, chunk: int = CHUNK, canonical: bool = False
    ) -> None:
        """Rows with ``lengths`` entries each (an int: all alike); ``entries(lo, hi)`` gives the
        columns and values of ``rows[lo:hi]`` in row order, called for ``lo`` in steps of
        ``chunk`` (possibly from several threads at once). ``canonical``: each row's columns
        are distinct and in order (a matrix of only such rows, each in one block, skips the sort)."""
        rows = np.asarray(rows, dtype=np.int64)
        if len(rows) and np.bincount(rows).max() > 1:  # an internal invariant: placement needs distinct rows
            raise ValueError("a block of global rows names a row twice; split it into blocks of distinct rows")
        lengths = np.broadcast_to(np.asarray(lengths, dtype=np.int64), rows.shape)
        self.blocks.append((rows, lengths, entries, chunk, CANONICAL if canonical else UNSORTED))

    def add_sorted(self, rows: np.ndarray, lengths: np.ndarray | int, entries: Entries, chunk: int = CHUNK) -> None:
        """As :meth:`add_chunked`, for rows whose columns ``entries`` gives in non-decreasing
        order, repeats allowed (a support's padding): a matrix of only such rows and canonical
        ones, each row from one block, adds its repeats without sorting its rows."""
        self.add_chunked(rows, lengths, entries, chunk)
        self.blocks[-1] = (*self.blocks[-1][:4], SORTED)

    def add_final(self, rows: np.ndarray, nodes: np.ndarray, which: np.ndarray, table: PatternTable) -> None:
        """Rows in their final form (equilibrated, pruned, canonical): row ``rows[k]`` is pattern
        ``which[k]``'s row of ``table``, its columns offset by ``nodes[k]`` (one field)."""
        self.final.append((np.asarray(rows, dtype=np.int64), nodes, which, table))

    def _index_dtype(self, indptr: np.ndarray):
        """32-bit column indices where every entry's place and column fit in them, else 64-bit."""
        return np.int32 if max(indptr[-1], self.shape[1]) < 2**31 else np.int64

    def build_equilibrated(self, fields: int = 1) -> tuple[sps.csr_matrix, np.ndarray]:
        """The canonical matrix with its rows equilibrated and their negligible entries dropped,
        and the rows' scales: the rows given as entries built, scaled and pruned as
        :meth:`build`, :func:`~dtmgen.runtime.solver.equilibrate_rows` and
        :func:`~dtmgen.runtime.negligible.drop_negligible` do the whole matrix, then the final
        rows (:meth:`add_final`) written beside them from their tables, chunk by chunk."""
        written = self.build(True)  # the final rows empty here
        n_rows = self.shape[0]
        row_max = row_largest(written)
        final = np.zeros(n_rows, dtype=bool)
        for rows, _, _, _ in self.final:
            final[rows] = True
        scale = equilibrating_scales(row_max, fields, settled=final)
        scale_rows(written, scale, written.data)
        drop_negligible(written)
        if not self.final:
            return written, scale
        counts = np.diff(written.indptr)
        for rows, _, which, table in self.final:
            counts[rows] = table.length[which]
            scale[rows] = table.scale[which]
        indptr = np.zeros(n_rows + 1, dtype=np.int64)
        np.cumsum(counts, out=indptr[1:])
        index_dtype = self._index_dtype(indptr)
        indices = np.empty(indptr[-1], dtype=index_dtype)
        data = np.empty(indptr[-1], dtype=self.dtype)
        if written.nnz:  # the written rows, each moved by its row's shift
            lengths = np.diff(written.indptr)
            at = np.repeat(indptr[:-1] - written.indptr[:-1], lengths)
            at += np.arange(written.nnz)
            indices[at] = written.indices
            data[at] = written.data
        for rows, nodes, which, table in self.final:
            place_final_rows(rows, nodes, which, table, indptr, indices, data)
        matrix = sps.csr_matrix((data, indices, indptr), shape=self.shape)
        matrix.has_canonical_format = True
        return matrix, scale

    def build(self, canonical: bool = True) -> sps.csr_matrix:
        """The CSR matrix; ``canonical=False`` leaves each row's entries as written (no sort, repeats
        kept: a matrix for products only)."""
        n_rows = self.shape[0]
        counts = np.zeros(n_rows, dtype=np.int64)
        blocks_per_row = np.zeros(n_rows, dtype=np.int64)
        for rows, lengths, _, _, _ in self.blocks:
            counts[rows] += lengths  # rows are distinct within a block
            blocks_per_row[rows] += 1
        indptr = np.zeros(n_rows + 1, dtype=np.int64)
        np.cumsum(counts, out=indptr[1:])
        index_dtype = self._index_dtype(indptr)
        indices = np.empty(indptr[-1], dtype=index_dtype)
        data = np.empty(indptr[-1], dtype=self.dtype)
        fill = indptr[:-1].copy()
        for rows, lengths, entries, chunk, _ in self.blocks:
            _place(rows, lengths, entries, chunk, fill, indices, data)
            fill[rows] += lengths
        matrix = sps.csr_matrix((data, indices, indptr), shape=self.shape)
        if not canonical:
            return matrix
        whole = blocks_per_row.max(initial=0) <= 1  # every row whole from one block
        order = min((block[4] for block in self.blocks), default=CANONICAL)
        if whole and order == CANONICAL:
            matrix.has_canonical_format = True  # DTM-II's rows, Dirichlet rows
            return matrix
        if whole and order == SORTED:
            matrix.has_sorted_indices = True  # true of every row: SciPy skips its row sort
        matrix.sum_duplicates()  # sorts each row's columns unless they are, and adds repeats (padding slots)
        return matrix


def equilibrating_scales(row_max: np.ndarray, fields: int, settled: np.ndarray | None = None) -> np.ndarray:
    """Each global row's equilibrating scale, the reciprocal of its largest magnitude ``row_max``;
    an empty row (a degenerate local fit) is a :class:`SolveError` naming its node. Rows
    ``settled`` (scaled elsewhere: the final rows of :meth:`RowBlocks.add_final`) are neither
    checked nor given a scale (left unset)."""
    empty = row_max == 0 if settled is None else (row_max == 0) & ~settled
    if np.any(empty):
        i = int(np.flatnonzero(empty)[0])
        raise SolveError(f"global row {i} (node {i // max(1, fields)}) is empty; its local fit is degenerate")
    if settled is None:
        return 1.0 / row_max
    scale = np.empty(len(row_max))
    np.divide(1.0, row_max, out=scale, where=~settled)
    return scale


#: A chunk's entries are copied run by run where its rows form runs of this many rows on average
#: (0: never, every entry at its own place).
RUN_ROWS = 16


def _place(rows, lengths, entries: Entries, chunk: int, fill, indices, data) -> None:
    """Write one block's chunks at its rows' fill positions, over a thread pool."""

    def write(lo: int) -> None:
        hi = min(lo + chunk, len(rows))
        cols, vals = entries(lo, hi)
        r, n = rows[lo:hi], lengths[lo:hi]
        cols, vals = cols.ravel(), vals.ravel()
        start = fill[r]
        # runs of rows whose places follow each other (a grid's line of interior nodes): copied as
        # slices, without a place per entry (2-3x faster where most rows are in long runs)
        breaks = np.flatnonzero(start[1:] != start[:-1] + n[:-1]) + 1
        if RUN_ROWS and len(breaks) * RUN_ROWS <= len(r):
            bounds = np.concatenate(([0], breaks, [len(r)]))
            offsets = np.concatenate(([0], np.cumsum(n)))
            for a, b in zip(bounds[:-1], bounds[1:], strict=True):
                place = slice(start[a], start[a] + offsets[b] - offsets[a])
                indices[place] = cols[offsets[a] : offsets[b]]
                data[place] = vals[offsets[a] : offsets[b]]
            return
        if n.size and n.min() == n.max():  # equal rows: a 2-D index, no repeats
            at = (start[:, None] + np.arange(n[0])).ravel()
        else:
            at = np.repeat(start - (np.cumsum(n) - n), n) + np.arange(n.sum())
        indices[at] = cols
        data[at] = vals

    map_blocks(write, range(0, len(rows), chunk))


def _small(values: np.ndarray, count: int) -> np.ndarray:
    """Integers below ``count`` in 16 bits where they fit: NumPy's stable sort of them is a radix
    sort (a tenth of a merge sort's time on 10^5 nodes' patterns), the same order."""
    return values.astype(np.uint16) if count <= 2**16 else values


def distinct_values(values: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``np.unique(values, return_index=True, return_inverse=True)`` of integers below ``count``
    (the distinct values, each one's first place, each value's rank), by counting instead of a
    sort of the values."""
    present = np.zeros(count, dtype=bool)
    present[values] = True
    used = np.flatnonzero(present)
    rank = np.cumsum(present) - 1
    which = rank[values]
    order = np.argsort(_small(which, len(used)), kind="stable")
    first = order[np.searchsorted(which[order], np.arange(len(used)))]
    return used, first, which


def place_final_rows(rows, nodes, which, table: PatternTable, indptr, indices, data) -> None:
    """Write final rows pattern by pattern, over a thread pool: the rows of pattern ``p`` (in pieces
    of at most :data:`CHUNK`) take its values and its offsets from their nodes as one 2-D scatter,
    no index per entry beyond the rows' places."""
    order = np.argsort(_small(which, len(table.length)), kind="stable")
    bounds = np.searchsorted(which[order], np.arange(len(table.length) + 1))
    pieces = [
        (p, lo, min(lo + CHUNK, bounds[p + 1]))
        for p in range(len(table.length))
        for lo in range(bounds[p], bounds[p + 1], CHUNK)
    ]

    def write(piece: tuple[int, int, int]) -> None:
        p, lo, hi = piece
        length, start = table.length[p], table.start[p]
        taken = order[lo:hi]
        places = indptr[rows[taken]]
        values = table.values[start : start + length]
        offsets = table.offsets[start : start + length].astype(indices.dtype)
        own = nodes[taken].astype(indices.dtype)
        # runs of rows that follow each other (a grid's line of interior nodes): 2-D slices
        breaks = np.flatnonzero(places[1:] != places[:-1] + length) + 1
        if RUN_ROWS and len(breaks) * RUN_ROWS <= len(taken):
            bounds = np.concatenate(([0], breaks, [len(taken)]))
            for a, b in zip(bounds[:-1], bounds[1:], strict=True):
                block = slice(places[a], places[a] + (b - a) * length)
                data[block].reshape(b - a, length)[:] = values
                np.add(own[a:b, None], offsets, out=indices[block].reshape(b - a, length))
            return
        at = places[:, None] + np.arange(length)
        data[at] = values
        indices[at] = own[:, None] + offsets

    map_blocks(write, pieces)


def ascending_supports(support: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each row of ``support (n, m)`` in non-decreasing order, and ``weights (n, m, ...)``
    permuted with it; a row's repeated indices (its padding) keep their order. One sort of
    integer keys (index, slot) per row, stable by construction."""
    n, m = support.shape
    bits = max(1, (m - 1).bit_length())
    keys = (support.astype(np.int64) << bits) | np.arange(m)
    keys.sort(axis=1)
    slots = keys & ((1 << bits) - 1)
    slots += (np.arange(n) * m)[:, None]
    ordered = (keys >> bits).astype(support.dtype)
    flat = weights.reshape(n * m, -1)
    return ordered, np.take(flat, slots.ravel(), axis=0).reshape(weights.shape)


#: Rows of a chunk on at most one pattern in this many take each pattern's column order from its
#: first node (checked, per-row sorts where it does not hold), rather than a sort per row.
SHARED_ORDER = 4


def _shared_in_order(support, ids, first, which, per_pattern):
    """Rows on shared patterns with their columns in order: each pattern's order is that of its
    first node's index differences (on a lattice numbered as its lattice, the same for all of its
    nodes), applied to its weights once. Returns the columns ``(n, m)``, the weights ``(n, m, F)``,
    each row's slot of the node itself and the rows that this order does not sort (to sort on
    their own)."""
    n, m = support.shape
    lead = support[first].astype(np.int64) - ids[first, None]
    order = np.argsort(lead, axis=1, kind="stable")  # (k, m): the padding (difference 0) keeps its slot order
    arranged = np.take_along_axis(per_pattern, order[:, :, None], axis=1)
    own_slot = np.argmax(order == 0, axis=1)[which]  # where each row's slot 0 (the node itself) went
    flat = order[which]
    flat += (np.arange(n) * m)[:, None]
    columns = np.take(support.ravel(), flat.ravel()).reshape(n, m)
    unsorted = np.flatnonzero((columns[:, 1:] < columns[:, :-1]).any(axis=1))
    return columns, arranged[which], own_slot, unsorted


#: Rows on shared patterns (a grid's) are written equilibrated and pruned from a table per pattern
#: (:func:`final_pattern_rows`) where ``assemble(equilibrate=True)``; False: every row as it comes,
#: then sorted, summed, equilibrated and pruned over the whole matrix (the same matrix, bit for bit).
FUSED_ROWS = True


@dataclass(frozen=True)
class PatternTable:
    """Each pattern's final row: its columns' offsets from the node ``offsets`` and values
    ``values`` (pattern ``p``'s at ``start[p] : start[p] + length[p]``, columns increasing) and the
    row's scale ``scale[p]``."""

    offsets: np.ndarray
    values: np.ndarray
    start: np.ndarray
    length: np.ndarray
    scale: np.ndarray


def final_pattern_rows(weights: np.ndarray, lead: np.ndarray, diagonal: float) -> PatternTable | None:
    """The rows of patterns whose weights ``(k, m)`` sit on the columns ``node + lead (k, m)`` in
    their final form, the operations of the whole matrix's path one pattern at a time: the diagonal
    added to the node's own slot (slot 0), the columns in order (a stable sort, the padding's
    repeats in slot order), repeats summed left to right (SciPy's ``sum_duplicates``), the row
    divided by its largest magnitude (one reciprocal, :func:`~dtmgen.runtime.solver.equilibrate_rows`)
    and the entries at most :data:`~dtmgen.runtime.negligible.NEGLIGIBLE` dropped. None where a
    row is empty (the whole matrix's path then names it)."""
    k, m = lead.shape
    order = np.argsort(lead, axis=1, kind="stable")
    offsets = np.take_along_axis(lead, order, axis=1)
    values = np.take_along_axis(weights, order, axis=1)
    if diagonal:
        values[np.arange(k), np.argmax(order == 0, axis=1)] += diagonal
    repeat = offsets[:, 1:] == offsets[:, :-1]  # [p, j]: column j + 1 repeats column j
    for j in np.flatnonzero(repeat.any(axis=0)):  # running sums, each group's at its last slot
        at = repeat[:, j]
        values[at, j + 1] = values[at, j] + values[at, j + 1]
    last = np.ones((k, m), dtype=bool)
    last[:, :-1] = ~repeat
    largest = np.where(last, np.abs(values), 0.0).max(axis=1, initial=0.0)
    if np.any(largest == 0):
        return None
    scale = 1.0 / largest
    values *= scale[:, None]
    keep = last & ~(np.abs(values) <= NEGLIGIBLE)
    length = keep.sum(axis=1)
    start = np.zeros(k, dtype=np.int64)
    np.cumsum(length[:-1], out=start[1:])
    return PatternTable(offsets[keep], values[keep], start, length, scale)


def supports_at_offsets(
    index: np.ndarray,
    node_ids: np.ndarray,
    which: np.ndarray,
    lead: np.ndarray,
    classes: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Whether each node's row ``node_ids[k]`` is its pattern's row ``which[k]`` on the columns
    ``node + lead[which[k]]``: its support is its node plus the pattern's offsets (a lattice
    numbered as its lattice), checked a chunk at a time over the threads in the supports' own
    index type. ``classes``: ``(class, mask, weights, lead_nodes)``, the supports' classes
    (:class:`~dtmgen.runtime.neighbours.Neighbourhood`: nodes of one class have the same mask and
    index differences on it, which the local fits' patterns rely on), their mask, the patterns'
    weights ``(k, m)`` and each pattern's node of ``lead``: then one node of each class and pattern
    is checked for all of them, on its mask, and off it (its padding) the pattern's weights must
    be exact zeros (entries that the summed repeats and the pruning leave out wherever they point);
    the others node by node."""
    same = np.zeros(len(node_ids), dtype=bool)
    todo = np.arange(len(node_ids))
    if classes is not None:
        of_class, mask, weights, lead_nodes = classes
        pair = of_class[node_ids].astype(np.int64) * len(lead) + which
        _, at, of_pair = np.unique(pair, return_index=True, return_inverse=True)
        one, p = node_ids[at], which[at]
        on = mask[one]
        differences = index[one].astype(np.int64) - one[:, None]
        agree = (on == mask[lead_nodes[p]]).all(axis=1)
        agree &= ((differences == lead[p]) | ~on).all(axis=1)
        agree &= ((weights[p] == 0) | on).all(axis=1)
        same = agree[of_pair.ravel()]
        todo = np.flatnonzero(~same)
    if not todo.size:
        return same
    narrow = lead.astype(index.dtype)

    def check(lo: int) -> None:
        at = todo[lo : lo + CHUNK]
        offsets = index[node_ids[at]]
        offsets -= node_ids[at, None].astype(offsets.dtype)
        same[at] = (offsets == narrow[which[at]]).all(axis=1)

    map_blocks(check, range(0, len(todo), CHUNK))
    return same


def pattern_rows(fits: LocalFits, row: np.ndarray, used: np.ndarray, in_place: slice | None = None) -> np.ndarray:
    """A row ``row (n_free,)`` over the free coefficients applied to the operators of the patterns
    ``used``: their weights ``(len(used), m F)``, gathered a batch at a time (``in_place``: the
    same patterns as a slice, read without a gather). A row on one free coefficient (a DTM node's
    own value) reads that coefficient's operator rows alone: the same values as the whole product,
    whose other terms are exact zeros."""
    nfree, width = fits.patterns.shape[1], int(np.prod(fits.patterns.shape[2:]))
    out = np.empty((len(used), width))
    term = np.flatnonzero(row)
    if len(term) == 1:
        rows_of = fits.patterns[:, term[0]].reshape(-1, width)
        np.multiply(rows_of[used if in_place is None else in_place], row[term[0]], out=out)
        return out
    for batch in pattern_batches(len(used), nfree * width):
        block = fits.patterns[used[batch]] if in_place is None else fits.patterns[in_place][batch]
        out[batch] = row @ block.reshape(-1, nfree, width)
    return out


def _columns(support: np.ndarray, F: int) -> np.ndarray:
    """The global columns ``(n, m, F)`` of supports ``(n, m)``: ``node F + field`` (the supports
    themselves, not a copy, for one field)."""
    return support[:, :, None] if F == 1 else support[:, :, None] * F + np.arange(F)


def _coefficient_operator(basis: ScaledBasis, L: np.ndarray):
    """For rows ``L`` over physical full coefficients: ``L U R~`` (over free) and ``L U K~``
    (a node-independent basis)."""
    F, ne, nfree = basis.reduction.shape
    lu = L * basis.unscale[None, :]
    on_free = lu @ basis.reduction.reshape(F * ne, nfree)
    on_src = None if basis.known is None else lu @ basis.known.reshape(F * ne, -1)
    return on_free, on_src


def _node_coefficient_operator(basis: ScaledBasis, L: np.ndarray, node_ids: np.ndarray):
    """For node-dependent reductions: ``L U R~_i`` per node ``(n, n_free)`` and the rows' known
    values ``L U (K~_i s_i)`` ``(n,)`` (or None)."""
    N, F, ne, nfree = basis.reduction.shape
    if len(L) == 1 and 2 * len(node_ids) > N:  # one row for most nodes: over all of them, no gathered copy
        lu = L[0] * basis.unscale
        on_free = np.einsum("c,nck->nk", lu, basis.reduction.reshape(N, F * ne, nfree))[node_ids]
        known = (
            None if basis.node_known is None else np.einsum("nc,c->n", basis.node_known.reshape(N, -1), lu)[node_ids]
        )
        return on_free, known
    lu = np.broadcast_to(L * basis.unscale[None, :], (len(node_ids), F * ne))
    on_free = np.einsum("nc,nck->nk", lu, basis.reduction[node_ids].reshape(len(node_ids), F * ne, nfree))
    known = (
        None
        if basis.node_known is None
        else np.einsum("nc,nc->n", lu, basis.node_known[node_ids].reshape(len(node_ids), F * ne))
    )
    return on_free, known


def constraint_table(module, points: np.ndarray) -> np.ndarray:
    """The PDE relations' rows at ``points`` ``(n, n_r, n_c)``: the generated ``CONSTRAINTS``, or for
    coordinate-dependent coefficients ``constraint_rows()`` evaluated at each point."""
    if hasattr(module, "constraint_rows"):
        return module.constraint_rows(*points.T)
    return np.broadcast_to(np.asarray(module.CONSTRAINTS, dtype=float), (len(points), *np.shape(module.CONSTRAINTS)))


def boundary_table(module, part: str, points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, bool]:
    """The boundary rows of ``part`` at its nodes ``(n, n_b, n_c)`` and whether they differ from
    node to node (a curved part, or coordinate-dependent boundary coefficients)."""
    rows = module.BOUNDARY_ROWS[part]
    arguments = getattr(module, "BOUNDARY_ARGUMENTS", {}).get(part)
    if arguments is None and module.BOUNDARY_CURVED[part]:
        arguments = ("nx", "ny", "nz")[: normals.shape[1]]
    if arguments is None:
        n_b = len(module.BOUNDARY_INDEX[part])
        return np.broadcast_to(np.asarray(rows, dtype=float), (len(points), n_b, np.shape(rows)[-1])), False
    values = {
        **dict(zip(module.COORDINATES, points.T, strict=True)),
        **dict(zip(("nx", "ny", "nz"), normals.T, strict=False)),
    }
    return rows(*(values[a] for a in arguments)), True


@dataclass(frozen=True)
class FitRows:
    """Global rows ``L c_i + diagonal T_i = data`` of nodes ``node_ids`` (the node's own fit
    ``c_i``, physical coefficients): one ``L`` row ``(n_c,)`` for all of them, or one per node
    ``(n, n_c)``; row ``k`` is the global row ``row_ids[k]`` (a fictitious node's row for a further
    boundary condition of its boundary node)."""

    node_ids: np.ndarray
    row_ids: np.ndarray
    L: np.ndarray
    data: np.ndarray
    diagonal: float = 0.0


@dataclass(frozen=True)
class DirectRows:
    """Global rows ``T[node, field] = data`` (Dirichlet values, Eq. 5.35)."""

    node_ids: np.ndarray
    row_ids: np.ndarray
    data: np.ndarray
    fields: np.ndarray


def global_rows(
    module,
    nodes: NodeSet,
    sources: np.ndarray | None,
    conditions: tuple[int, ...] | None = None,
    collocation: list[tuple[int, np.ndarray, np.ndarray]] | None = None,
    boundary_data: dict[str, np.ndarray] | None = None,
) -> list[FitRows | DirectRows]:
    """Which global row each node and field gets, as functionals of the nodes' fits (module
    docstring): the interior rows, then per boundary part its Dirichlet rows and its natural rows on
    each field's slots (the node's own row, then its fictitious nodes'), in the order
    :func:`assemble` builds them. ``conditions`` and ``collocation`` as for :func:`assemble`;
    ``boundary_data``: each part's ``BOUNDARY_DATA`` at its nodes, where already evaluated (by
    :func:`~dtmgen.runtime.finite.check_boundary_values`)."""
    F = len(module.FIELDS)
    ne = len(module.EXPONENTS)
    conditions = (1,) * F if conditions is None else tuple(conditions)
    slot_node = fictitious_of(nodes)  # [i, s]: node i's s-th fictitious node ([i, 0] = i)
    out: list[FitRows | DirectRows] = []
    interior = nodes.interior
    if collocation is not None:
        for e, L, data in collocation:
            out.append(FitRows(interior, interior * F + e, np.ascontiguousarray(L), data))
    elif module.FAMILY == "ssph":
        index0 = [r for r, idx in enumerate(module.CONSTRAINT_INDEX) if not any(idx)]
        table = constraint_table(module, nodes.points[interior]) if hasattr(module, "constraint_rows") else None
        for r in index0:
            e = module.CONSTRAINT_EQUATION[r]
            L = np.asarray(module.CONSTRAINTS[r], dtype=float) if table is None else np.ascontiguousarray(table[:, r])
            data = np.zeros(len(interior))
            if hasattr(module, "CONSTRAINT_SOURCES"):
                data = sources[interior] @ np.asarray(module.CONSTRAINT_SOURCES[r], dtype=float)
            out.append(FitRows(interior, interior * F + e, L, data))
    else:
        for f in range(F):
            # T_i - u_i(x_i) = 0: the nodal value equals the node's own fit at the node
            L = np.zeros(F * ne)
            L[f * ne] = -1.0
            out.append(FitRows(interior, interior * F + f, L, np.zeros(len(interior)), diagonal=1.0))

    for p_index, part in enumerate(nodes.parts):
        ids = np.flatnonzero(nodes.part == p_index)
        if not ids.size:
            continue
        index = module.BOUNDARY_INDEX[part]
        rows0 = [r for r, idx in enumerate(index) if not any(idx)]
        coords = nodes.points[ids].T
        normal = nodes.normals[ids].T
        tables, per_node = boundary_table(module, part, nodes.points[ids], nodes.normals[ids])
        data_fn = module.BOUNDARY_DATA[part]
        if boundary_data is not None and part in boundary_data:
            data_all = boundary_data[part]
        elif data_fn is None:
            data_all = np.zeros((len(ids), len(index)))
        else:
            data_all = data_fn(*coords, *normal) if module.BOUNDARY_CURVED[part] else data_fn(*coords)
        taken: set[tuple[int, int]] = set()
        natural = []
        for r in rows0:
            kind = module.BOUNDARY_KIND[part][r]
            row = tables[0, r]
            nz = np.flatnonzero(row)
            if kind == "dirichlet" and len(nz) == 1 and nz[0] % ne == 0:
                f = nz[0] // ne
                out.append(DirectRows(ids, ids * F + f, data_all[:, r] / row[nz[0]], np.full(len(ids), f)))
                taken.add((f, 0))
            else:
                natural.append(r)
        # the other rows, in order, on each field's remaining slots: the node's own row, then its
        # fictitious nodes' rows (a fourth-order field's second condition)
        targets = [(f, s) for f in range(F) for s in range(conditions[f]) if (f, s) not in taken]
        for r, (f, s) in zip(natural, targets, strict=True):
            rows = slot_node[ids, s]
            L = np.ascontiguousarray(tables[:, r, :] if per_node else tables[0, r, :])
            out.append(FitRows(ids, rows * F + f, L, data_all[:, r]))
    return out


def assemble(
    module,
    basis: ScaledBasis,
    nodes: NodeSet,
    nb: Neighbourhood,
    fits: LocalFits,
    sources: np.ndarray | None,
    conditions: tuple[int, ...] | None = None,
    collocation: list[tuple[int, np.ndarray, np.ndarray]] | None = None,
    extended_h: float | None = None,
    rows: list[FitRows | DirectRows] | None = None,
    canonical: bool = True,
    boundary_data: dict[str, np.ndarray] | None = None,
    equilibrate: bool = False,
) -> GlobalSystem:
    """The global system. ``conditions[f]`` is how many boundary conditions field ``f`` carries on
    each part (default one): the first is the boundary node's own row, the ``s``-th further one
    the row of its ``s``-th fictitious node (:mod:`~dtmgen.runtime.fictitious`). ``collocation``
    replaces the full basis' interior rows by given ones, ``(equation, L, data)`` with one row of
    ``L (n_interior, F n_e)`` over the physical coefficients per interior node (a Newton step's
    linearised PDE, :mod:`dtmgen.drivers.newton`). ``extended_h`` (the smoothing length) builds
    the matrix in extended precision, each fit row corrected to reproduce its node's basis
    exactly (:mod:`~dtmgen.runtime.refine`). ``rows`` replaces :func:`global_rows` (the eigen
    driver's rows with the eigenvalue's terms eliminated, :mod:`dtmgen.drivers.eigen`);
    ``boundary_data`` as for :func:`global_rows`. ``canonical=False``: each row's entries in its
    support's order, the padding's zeros kept, for products only (a preconditioned GMRES: the
    error estimate's references), not a factorisation. ``equilibrate``: the matrix returned with
    its rows equilibrated and their negligible entries dropped, and their scale (``rhs`` left
    unscaled): bit for bit :func:`~dtmgen.runtime.solver.equilibrate_rows` and
    :func:`~dtmgen.runtime.negligible.drop_negligible` of the assembled matrix, the rows of a
    shared pattern written in their final form once per pattern (:func:`final_pattern_rows`)."""
    N, F = nodes.count, basis.fields
    nfree = basis.n_free
    extended = extended_h is not None
    if extended and fits.extra is not None:
        raise ValueError("extended precision needs plain fits (not DTM-II's coupled ones)")
    entries = RowBlocks((N * F, N * F), EXTENDED if extended else np.float64)
    # rows written in column order where the matrix is to be canonical (not for products only, not
    # in extended precision, whose corrected padding weights need not be zero), for one field: with
    # several, a padded support's repeats give columns s F, s F + 1, s F, ... (not in order), which
    # SciPy's sum_duplicates on rows flagged sorted would not add up
    in_order = canonical and not extended and fits.extra is None and ROWS_IN_ORDER and F == 1
    # the equilibrated and pruned rows of a shared pattern written once per pattern (canonical rows
    # in column order: one field, plain fits; not where any row may be summed from several blocks)
    fuse = equilibrate and in_order and FUSED_ROWS
    coupled: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # DTM-II rows (row, node, L)
    rhs = np.zeros(N * F)
    direct = np.zeros(N * F, dtype=bool)

    def fit_rows(node_ids: np.ndarray, row_ids: np.ndarray, L: np.ndarray, data: np.ndarray, diagonal: float = 0.0):
        """Rows ``L c_i + diagonal T_i = data`` for nodes ``node_ids``: one ``L`` row for all of
        them (1-D) or one per node (2-D, e.g. on a curve, where the rows depend on the normal).
        The diagonal joins the entry of the node's own value (first in its support)."""
        m = fits.index.shape[1]
        if diagonal and not np.array_equal(fits.index[node_ids, 0], node_ids):  # Neighbourhood's contract
            raise ValueError("supports must list each node first; the diagonal would land on another node")
        if basis.per_node:  # node-dependent reductions: a combination of free coefficients per node
            on_free, known = _node_coefficient_operator(basis, np.atleast_2d(L), node_ids)
            on_src = None
        else:
            on_free, on_src = _coefficient_operator(basis, np.atleast_2d(L))  # (1 or n, n_free), (1 or n, n_s)
            known = None
        shared = on_free.shape[0] == 1 and fits.left is None

        def own(coeff: np.ndarray, slot: np.ndarray | int, sel) -> None:
            """The diagonal onto the node's own value, at ``slot`` of each row ``sel`` of the block."""
            if diagonal:
                coeff[np.arange(len(coeff)), slot, row_ids[sel] % F] += diagonal

        def chunk_entries(lo: int, hi: int, at: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
            """The entries of the block's rows ``lo:hi`` (``at``: of its rows ``at[lo:hi]``)."""
            sel = slice(lo, hi) if at is None else at[lo:hi]
            ids = node_ids[sel]
            pattern = fits.pattern[ids]
            if shared:  # the same row on the same pattern gives the same coefficients: once each
                if len(pattern) and np.all(np.diff(pattern) > 0):  # a pattern per node (scattered nodes)
                    used, first, which = pattern, np.arange(len(pattern)), None
                else:
                    used, first, which = np.unique(pattern, return_index=True, return_inverse=True)
                    which = which.ravel()
                # a pattern per node, in node order: their operators read in place
                run = which is None and pattern[-1] - pattern[0] == len(pattern) - 1
                in_place = slice(pattern[0], pattern[-1] + 1) if run else None
                per_pattern = pattern_rows(fits, on_free[0], used, in_place)  # (k, m F)
                if in_order and which is not None and SHARED_ORDER * len(used) <= len(ids):  # each pattern's order once
                    support, coeff, slot, unsorted = _shared_in_order(
                        fits.index[ids], ids, first, which, per_pattern.reshape(-1, m, F)
                    )
                    own(coeff, slot, sel)
                    if unsorted.size:  # rows the pattern's order does not sort (not on a lattice)
                        support[unsorted], coeff[unsorted] = ascending_supports(support[unsorted], coeff[unsorted])
                    return _columns(support, F), coeff
                coeff = (per_pattern if which is None else per_pattern[which]).reshape(len(ids), m, F)
            else:
                coeff = fits.row_weights(ids, on_free[sel])
            if extended:  # reproduce the node's basis at the exact offsets, in extended precision
                mono = monomials_at_neighbours(module, nodes.points, fits.index, ids, fits.pattern, extended_h)
                red = basis.reduction[ids] if basis.per_node else basis.reduction
                coeff = consistent_weights(coeff, on_free[sel], lambda d: fits.row_weights(ids, d), mono, red)
            own(coeff, 0, sel)
            support = fits.index[ids]
            if in_order:
                support, coeff = ascending_supports(support, coeff)
            return _columns(support, F), coeff

        on_free = np.broadcast_to(on_free, (len(node_ids), nfree))
        if fits.extra is None:
            tabled = fuse and shared and len(node_ids) > 0
            rest = final_rows(node_ids, row_ids, on_free[0], diagonal) if tabled else None
            add = entries.add_sorted if in_order else entries.add_chunked
            if rest is None:
                add(row_ids, m * F, chunk_entries)
            elif rest.size:  # rows whose supports are not their pattern's offsets: written as they come
                add(row_ids[rest], m * F, lambda lo, hi: chunk_entries(lo, hi, rest))
        else:  # DTM-II: these one-hop parts join the neighbour-derivative coupling's product below
            coupled.append((row_ids, node_ids, on_free, chunk_entries(0, len(node_ids))[1]))
        const = np.einsum("nk,nk->n", on_free, fits.offset[node_ids])
        if on_src is not None and sources is not None:
            const += np.einsum("ns,ns->n", np.broadcast_to(on_src, (len(node_ids), on_src.shape[1])), sources[node_ids])
        if known is not None:
            const += known
        rhs[row_ids] = data - const

    def final_rows(node_ids: np.ndarray, row_ids: np.ndarray, row: np.ndarray, diagonal: float) -> np.ndarray | None:
        """Rows on shared patterns given to ``entries`` in their final form (a table per pattern);
        returns the block's rows left to write as they come (supports that are not their pattern's
        offsets), or None where the patterns are too few shared for a table."""
        pattern = fits.pattern[node_ids]
        used, first, which = distinct_values(pattern, fits.patterns.shape[0])
        if SHARED_ORDER * len(used) > len(node_ids):
            return None
        lead = fits.index[node_ids[first]].astype(np.int64) - node_ids[first, None]
        weights = pattern_rows(fits, row, used)
        table = final_pattern_rows(weights, lead, diagonal)
        if table is None:
            return None
        by_class = nb.classes is not None and nb.index is fits.index and nb.mask.shape == fits.index.shape
        classes = (nb.classes, nb.mask, weights, node_ids[first]) if by_class else None
        same = supports_at_offsets(fits.index, node_ids, which, lead, classes)
        entries.add_final(row_ids[same], node_ids[same], which[same], table)
        return np.flatnonzero(~same)

    def direct_rows(node_ids: np.ndarray, row_ids: np.ndarray, data: np.ndarray, fields: np.ndarray):
        entries.add(row_ids, node_ids * F + fields, np.ones(len(row_ids)), canonical=True)  # one entry a row
        rhs[row_ids] = data
        direct[row_ids] = True

    if rows is None:
        rows = global_rows(module, nodes, sources, conditions, collocation, boundary_data)
    if fuse:  # a final row is written whole: every global row from one block
        named = np.concatenate([block.row_ids for block in rows] or [np.zeros(0, dtype=np.int64)])
        fuse = not named.size or np.bincount(named).max() <= 1
    for block in rows:
        if isinstance(block, DirectRows):
            direct_rows(block.node_ids, block.row_ids, block.data, block.fields)
        else:
            fit_rows(block.node_ids, block.row_ids, block.L, block.data, block.diagonal)

    if coupled:  # one product for all DTM-II rows, contracted from the left, with their one-hop parts
        row_ids, node_ids, on_free, own = (np.concatenate(part) for part in zip(*coupled, strict=True))
        # CSR, row r is global row row_ids[r], complete and canonical; a grid numbered as its lattice shares its rows
        block = fits.extra.rows(node_ids, on_free, own, on_lattice=nodes.lattice is not None)
        entries.add(row_ids, block.indices, block.data, lengths=np.diff(block.indptr), canonical=True)

    if equilibrate and canonical and not extended:
        matrix, scale = entries.build_equilibrated(F)
        return GlobalSystem(matrix, rhs, direct, scale)
    return GlobalSystem(entries.build(canonical), rhs, direct)
