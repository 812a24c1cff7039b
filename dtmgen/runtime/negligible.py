"""Entries at the rounding level of their row, dropped from operators and the global matrix.

A row here is one linear functional of nodal values: a local operator's free coefficient over
its neighbours' values, a DTM-II test row, a row of the global system. Its entries are computed
with relative errors of at least the unit roundoff ``u = 2^-53`` times its largest magnitude (the
local solves add their condition number on top), so an entry of at most ``u`` times that largest
is not information: setting it to zero perturbs the row by less than its own rounding. On grids
such entries are many (docs/methods.md, "Negligible entries"): SSPH's neighbours at exactly the
support radius get weight ``(rho^2 - q^2) exp(-q^2) = 0`` or ~1e-22 of the node's; DTM-III's
operators carry them for the same neighbours (30 % of the plate's at 793 nodes), and DTM-II's
two-hop rows, products of two such edge weights, carry more (44 % of laplace2d's at 629 nodes).
Dropped before DTM-II's two-hop product they halve the plate's partial products (a quarter off
laplace2d's).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sps

#: The unit roundoff of float64: entries at or below it times their row's largest are dropped.
NEGLIGIBLE = 2.0**-53
_ENTRY_BLOCK = 1 << 20  # entries tested at a time by drop_negligible
_ROW_BLOCK = 4096  # rows pruned at a time by prune_negligible
_SCALE_BLOCK = 1 << 16  # rows scaled at a time by scale_rows


def row_largest(matrix: sps.csr_matrix) -> np.ndarray:
    """Each row's largest magnitude of a CSR ``matrix`` (0 for an empty row), without a copy of
    ``|data|``: the larger of the row's maximum and minus its minimum (exact, in any order)."""
    counts = np.diff(matrix.indptr)
    filled = counts > 0
    row_max = np.zeros(matrix.shape[0])
    if filled.any():
        starts = matrix.indptr[:-1][filled]
        largest, smallest = np.maximum.reduceat(matrix.data, starts), np.minimum.reduceat(matrix.data, starts)
        row_max[filled] = np.maximum(largest, -smallest)
    return row_max


def scale_rows(matrix: sps.csr_matrix, scale: np.ndarray, out: np.ndarray, block: int = _SCALE_BLOCK) -> None:
    """``out`` (the shape of ``matrix.data``, possibly ``matrix.data`` itself) set to each row's
    entries times its ``scale``, ``block`` rows at a time (no temporary as large as the matrix)."""
    counts = np.diff(matrix.indptr)
    for lo in range(0, matrix.shape[0], block):
        hi = lo + block
        at = slice(matrix.indptr[lo], matrix.indptr[min(hi, matrix.shape[0])])
        np.multiply(matrix.data[at], np.repeat(scale[lo:hi], counts[lo:hi]), out=out[at])


def prune_negligible(rows: np.ndarray) -> np.ndarray:
    """Set each row's negligible entries to zero in place and return ``rows`` (2-D, a view
    welcome: e.g. some columns of a larger array). A block of rows at a time, so the temporaries
    stay small however many rows there are."""
    if rows.ndim != 2:
        raise ValueError(f"prune_negligible takes 2-D rows, not an array of shape {rows.shape}")
    for lo in range(0, len(rows), _ROW_BLOCK):
        part = rows[lo : lo + _ROW_BLOCK]
        magnitude = np.abs(part)
        limit = magnitude.max(axis=1, keepdims=True, initial=0.0)
        limit *= NEGLIGIBLE
        np.copyto(part, 0.0, where=magnitude <= limit)
    return rows


def drop_negligible(matrix: sps.csr_matrix) -> int:
    """Remove, in place, the entries of a row-equilibrated CSR ``matrix`` (each row's largest
    magnitude one) of magnitude at most :data:`NEGLIGIBLE` (stored zeros included) and return
    how many went. Tested a block of entries at a time, so no temporary is as large as the
    matrix; the rows stay sorted."""
    data = matrix.data
    small = np.empty(min(_ENTRY_BLOCK, data.size), dtype=bool)
    dropped = 0
    for lo in range(0, data.size, _ENTRY_BLOCK):
        part = data[lo : lo + _ENTRY_BLOCK]
        flags = small[: part.size]
        np.less_equal(np.abs(part), NEGLIGIBLE, out=flags)
        count = int(np.count_nonzero(flags))
        if count:
            np.copyto(part, 0.0, where=flags)
            dropped += count
    if dropped:
        matrix.eliminate_zeros()
    return dropped
