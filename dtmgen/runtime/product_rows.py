"""A global system for products only, written straight from the fits: one row of the supports' width
per global row, scaled and pruned as it is written.

The error estimate's references only multiply their matrices (a GMRES correction preconditioned by
the solve's own factors or AMG cycle: :func:`~dtmgen.runtime.linear.solve_correction`), so their
rows need no sort, no summed repeats and no compacted storage. Here each global row holds exactly
``m F`` entries, the columns of its node's support in the support's order (the padding's zeros
kept: a node's own index, zero weight), so the CSR arrays are one ``(N F, m F)`` block of weights
and the supports' own index array: no placement of entries row by row. Rows that share a fit
pattern (every node of a grid's interior) share their weights, their largest magnitude and so their
scale: each is computed once per pattern and gathered once to its rows. The scale and the pruning
are those of the solve's system (Eq. 5.33-5.36 rows, each divided by its largest magnitude,
entries at the rounding level of their row set to zero: :func:`~dtmgen.runtime.solver.equilibrate_rows`,
:mod:`~dtmgen.runtime.negligible`), so every product with the matrix is the one with the assembled,
equilibrated and pruned matrix, bit for bit: the same nonzero terms in the same order, the
pruned and padding ones zeros, or left out where most are (:data:`COMPACT_BELOW`)
(``tests/drivers/test_estimate_rows.py``).

:func:`product_system` returns None where its rows do not apply (DTM-II's coupled rows, rows in
extended precision); :func:`~dtmgen.runtime.assembly.assemble` then builds the rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps

from .assembly import (
    DirectRows,
    FitRows,
    _coefficient_operator,
    _node_coefficient_operator,
    global_rows,
    pattern_rows,
)
from .linear import SolveError
from .local import LocalFits, ScaledBasis
from .local_algebra import pattern_batches
from .negligible import NEGLIGIBLE
from .nodes import NodeSet

#: Rows whose entries are fewer than this share nonzero are compacted to their nonzeros (the
#: assembled matrix's entries, in its order): on poisson3d's 9^3 grid at order 6, 42 % of the
#: written entries are nonzero (a Dirichlet node's row is one entry of the support's width, and the
#: nearest supports' rows vary in length), at 10^5 nodes in 2D 92 %, where the rows stay as written.
COMPACT_BELOW = 0.75
#: The rows' pointers and columns are 64-bit from this many written entries: the supports' 32-bit
#: indices count nodes (below ``INDEX32_LIMIT``), the pointers entries, which pass 2^31 first (rows
#: of 123-509 entries in 3D, F^2 times as many for F fields), as in assembly.py.
ENTRIES32_LIMIT = 2**31


@dataclass(frozen=True)
class ProductSystem:
    """``matrix @ values.ravel() = rhs``, the rows equilibrated (each row's largest magnitude one),
    the matrix for products only (repeats and zeros kept: rows of the supports' width, or, where
    they are mostly zeros, :data:`COMPACT_BELOW`, their nonzeros); ``direct``: the rows that set a
    nodal value directly (Dirichlet)."""

    matrix: sps.csr_matrix
    rhs: np.ndarray
    direct: np.ndarray


def product_system(
    module,
    basis: ScaledBasis,
    nodes: NodeSet,
    fits: LocalFits,
    sources: np.ndarray | None,
    conditions: tuple[int, ...] | None = None,
    boundary_data: dict[str, np.ndarray] | None = None,
    neighbourhood: tuple[np.ndarray, float] | None = None,
) -> ProductSystem | None:
    """The equilibrated global system of ``fits`` for products only (module docstring), the rows
    of :func:`~dtmgen.runtime.assembly.global_rows`; None where DTM-II couples the fits or a row is
    not written exactly once (then assemble). ``neighbourhood``: ``(points, h)`` where the fits were
    made without the known functions' transforms (their offsets zero: :func:`known_by_pattern`), whose
    share of each right-hand side is then taken per pattern."""
    if fits.extra is not None:
        return None
    if neighbourhood is not None and (basis.per_node or fits.left is not None or basis.known is None):
        return None
    N, F = nodes.count, basis.fields
    n_rows = N * F
    width = fits.index.shape[1] * F
    # each global row is a row of ``table`` (a pattern's scaled weights, a unit row, a row of its own),
    # gathered once into the matrix's data in row order
    tables, scales = [_unit_rows(F, width)], [np.ones(F)]
    take = np.empty(n_rows, dtype=np.int64)
    node_of_row = np.empty(n_rows, dtype=np.int64)
    rhs = np.zeros(n_rows)
    direct = np.zeros(n_rows, dtype=bool)
    written = np.zeros(n_rows, dtype=np.int64)
    filled = F
    for block in global_rows(module, nodes, sources, conditions, None, boundary_data):
        written[block.row_ids] += 1
        node_of_row[block.row_ids] = block.node_ids
        if isinstance(block, DirectRows):
            take[block.row_ids] = block.fields  # the unit row of its field
            rhs[block.row_ids] = block.data
            direct[block.row_ids] = True
            continue
        rows, factor, which = _fit_rows(block, basis, fits, sources, rhs, F, module, neighbourhood)
        take[block.row_ids] = which + filled
        tables.append(rows)
        scales.append(factor)
        filled += len(rows)
    if not np.all(written == 1):
        return None
    table = np.concatenate(tables) if len(tables) > 1 else tables[0]
    data = np.take(table, take, axis=0)
    scale = np.take(np.concatenate(scales), take)
    columns = fits.index  # row r holds its node's support: with one field, most often row r is node r's
    if F > 1 or not np.array_equal(node_of_row, np.arange(n_rows)):
        columns = fits.index[node_of_row]
        if F > 1:  # node j's values T[j, f] are global columns j F + f, fields inner (assembly.py)
            columns = (columns[:, :, None] * F + np.arange(F, dtype=columns.dtype)).reshape(n_rows, width)
    entries = entry_dtype(n_rows, width, columns.dtype)
    if np.count_nonzero(data) < COMPACT_BELOW * data.size:  # mostly zeros (3D supports, Dirichlet faces): dropped
        kept = data != 0
        indptr = np.zeros(n_rows + 1, dtype=entries)
        np.cumsum(np.count_nonzero(kept, axis=1), out=indptr[1:])
        indices = columns[kept].astype(entries, copy=False)
        matrix = sps.csr_matrix((data[kept], indices, indptr), shape=(n_rows, n_rows), copy=False)
        return ProductSystem(matrix, rhs * scale, direct)
    indices = np.ascontiguousarray(columns, dtype=entries).ravel()  # may be a view of the supports' index
    indptr = np.arange(0, n_rows * width + 1, width, dtype=entries)
    matrix = sps.csr_matrix((data.ravel(), indices, indptr), shape=(n_rows, n_rows), copy=False)
    return ProductSystem(matrix, rhs * scale, direct)


def entry_dtype(n_rows: int, width: int, index: np.dtype) -> np.dtype:
    """The integer type of the pointers and columns of ``n_rows`` rows of ``width`` entries whose
    columns are supports' indices of type ``index``: 64-bit from :data:`ENTRIES32_LIMIT` entries."""
    return np.dtype(np.int64) if n_rows * width >= ENTRIES32_LIMIT else np.dtype(index)


def _unit_rows(F: int, width: int) -> np.ndarray:
    """The Dirichlet rows ``T[node, f] = data`` of each field ``f``: one at the node's own slot
    (first in its support) and field, column ``node F + f``."""
    rows = np.zeros((F, width))
    rows[np.arange(F), np.arange(F)] = 1.0
    return rows


def _fit_rows(block: FitRows, basis: ScaledBasis, fits: LocalFits, sources, rhs, F: int, module, neighbourhood):
    """``L c_i + diagonal T_i = data`` (assembly.py's fit rows), scaled by their largest magnitude
    and pruned of entries at the rounding level: the distinct rows, their scale factors and each
    row's one of them (one per pattern where the rows share ``L``, else one per row). Writes the
    rows' right-hand sides (unscaled) into ``rhs``; with ``neighbourhood`` (fits without the known
    part) their known part at the neighbours from each pattern's rows (:func:`known_by_pattern`)."""
    node_ids, row_ids, L, diagonal = block.node_ids, block.row_ids, block.L, block.diagonal
    nfree, m = basis.n_free, fits.index.shape[1]
    if diagonal and not np.array_equal(fits.index[node_ids, 0], node_ids):  # Neighbourhood's contract
        raise ValueError("supports must list each node first; the diagonal would land on another node")
    if basis.per_node:
        on_free, known = _node_coefficient_operator(basis, np.atleast_2d(L), node_ids)
        on_src = None
    else:
        on_free, on_src = _coefficient_operator(basis, np.atleast_2d(L))
        known = None
    field = row_ids % F
    shared = on_free.shape[0] == 1 and fits.left is None and (F == 1 or np.all(field == field[0]))
    if shared:
        used, first, which = _labels(fits.pattern[node_ids], len(fits.patterns))
        rows = pattern_rows(fits, on_free[0], used)
        if neighbourhood is not None:  # before the diagonal and the scale: the rows' weights on the fits
            per_source = known_by_pattern(module, basis, fits, node_ids[first], rows, *neighbourhood)
        if diagonal:
            rows[:, int(field[0]) if len(field) else 0] += diagonal  # slot 0 (the node itself), the row's field
        factor = _equilibrated(rows, row_ids[first])
    else:
        on_rows = np.broadcast_to(on_free, (len(node_ids), nfree))
        rows = fits.row_weights(node_ids, on_rows).reshape(len(node_ids), m * F)
        if neighbourhood is not None:
            per_source = known_by_pattern(module, basis, fits, node_ids, rows, *neighbourhood)
        if diagonal:
            rows[np.arange(len(node_ids)), field] += diagonal
        factor = _equilibrated(rows, row_ids)
        which = np.arange(len(node_ids))
    on_free = np.broadcast_to(on_free, (len(node_ids), nfree))
    if neighbourhood is None:
        const = np.einsum("nk,nk->n", on_free, fits.offset[node_ids])
    else:  # o_i = -G_p(i) K~ s_i on the fit's side: -(w_p M_p) K~ s_i on the row's
        const = -np.einsum("ns,ns->n", per_source[which], sources[node_ids])
    if on_src is not None and sources is not None:
        const += np.einsum("ns,ns->n", np.broadcast_to(on_src, (len(node_ids), on_src.shape[1])), sources[node_ids])
    if known is not None:
        const += known
    rhs[row_ids] = block.data - const
    return rows, factor, which


def _labels(pattern: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``np.unique(pattern, return_index=True, return_inverse=True)`` of labels in ``[0, count)``
    without a sort: the labels used (increasing), each one's first place and each entry's label's
    rank among them."""
    seen = np.zeros(count, dtype=bool)
    seen[pattern] = True
    used = np.flatnonzero(seen)
    rank = np.cumsum(seen) - 1
    first = np.full(count, len(pattern), dtype=np.int64)
    np.minimum.at(first, pattern, np.arange(len(pattern)))
    return used, first[used], rank[pattern]


def known_by_pattern(module, basis: ScaledBasis, fits: LocalFits, nodes, rows, points, h: float) -> np.ndarray:
    """Each row's weights on the known functions' transforms at its node ``(len(rows), n_s)``:
    the rows' weights ``rows (n, m F)`` on the fits of ``nodes`` (one node of each row's pattern),
    times the monomials at that node's neighbours, times ``K~``. The fits' offsets are
    ``o_i = -G_p K~ s_i`` with ``G_p = sum_j H_pj mono_pj`` (a pattern's operators on the monomials
    at its scaled offsets, :func:`~dtmgen.runtime.methods.base.known_offset`), so a row ``w_p =
    L U R~ H_p`` takes ``-(w_p mono_p) K~ s_i`` from them: per pattern, not per node and free
    coefficient, the same sum in another order (equal to the rounding). Batches of rows keep the
    monomials' temporaries small."""
    from .neighbours import support_offsets

    F, n_e, n_s = basis.fields, len(basis.exponents), basis.known.shape[-1]
    m = fits.index.shape[1]
    known = basis.known.reshape(F * n_e, n_s)
    columns = np.ascontiguousarray(points.T)
    zero = (0,) * points.shape[1]
    out = np.empty((len(nodes), n_s))
    for batch in pattern_batches(len(nodes), m * (n_e + F)):
        ids = np.asarray(nodes[batch])
        offsets = support_offsets(columns, fits.index[ids], ids)
        offsets /= h
        mono = basis.monomials(module, offsets, zero)  # (b, m, n_e)
        weights = rows[batch].reshape(len(ids), m, F)
        on_known = np.einsum("bjf,bje->bfe", weights, mono).reshape(len(ids), F * n_e)
        out[batch] = on_known @ known
    return out


def _equilibrated(rows: np.ndarray, row_ids: np.ndarray) -> np.ndarray:
    """Scale ``rows`` in place to a largest magnitude of one (the same products as
    :func:`~dtmgen.runtime.solver.equilibrate_rows`: the largest of max and -min, one reciprocal,
    one product an entry), zero the entries at or below :data:`NEGLIGIBLE`, and return the scale
    factors; an empty row is an error naming a global row (``row_ids``: one per row of ``rows``)."""
    largest = np.maximum(rows.max(axis=1, initial=0.0), -rows.min(axis=1, initial=0.0))
    if np.any(largest == 0):
        i = int(row_ids[int(np.flatnonzero(largest == 0)[0])])
        raise SolveError(f"global row {i} is empty; its local fit is degenerate")  # as equilibrate_rows says
    factor = 1.0 / largest
    rows *= factor[:, None]
    np.copyto(rows, 0.0, where=np.abs(rows) <= NEGLIGIBLE)
    return factor
