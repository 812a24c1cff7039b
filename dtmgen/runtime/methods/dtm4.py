"""DTM-IV, the "fourth approach" of §4.3.3: SSPH's weighted least squares on the reduced basis.

The thesis notes (end of §4.3.3) that the SSPH formulation serves for the DTM expansion because
its unknowns ``Q`` are the free coefficients ``U_i``: ``min sum_j W_j |T_j - P_j a|^2`` with ``P``
the reduced basis of the generated module (the PDE's recursion relations built in, Eq. 5.12) and
``T_j`` the neighbour's value less the node's known part there (:mod:`.least_squares`).

Where the reduction depends on the node (coordinate-dependent coefficients, Newton's
linearisations) the fit is factored: with the QR factors of the pattern's weighted monomials
``sqrt(W) M = Q S`` the design is ``Q S R_i`` and its pseudo-inverse ``pinv(S R_i) Q^T``, so per
pattern ``Q^T sqrt(W)`` over the neighbours' values (the right factor) and per node the
pseudo-inverse of ``S R_i`` (``F min(m, n_e)`` by ``n_free``, the left factor), whose condition
number is the design's own (:meth:`DTM4.fit_node_dependent`)."""

from __future__ import annotations

import numpy as np

from ..local_algebra import least_squares_pseudo_inverse, pattern_batches
from ..varying import NODE_CHUNK, pattern_times
from .base import BlockFit, BlockNodes, PatternBlock
from .least_squares import LeastSquaresMethod


class DTM4(LeastSquaresMethod):
    """The DTM-IV fit: weighted least squares on the reduced basis (§4.3.3, end)."""

    name = "dtm4"
    thesis = "§4.3.3 (the fourth approach), with Eq. 3.5-3.10"
    node_dependent = True

    def left_width(self, basis, width: int) -> int:
        return basis.fields * min(width, len(basis.exponents))

    def fit_node_dependent(self, patterns: PatternBlock, nodes: BlockNodes, left: np.ndarray | None) -> BlockFit:
        basis, centers = patterns.basis, nodes.centers
        known = None if basis.node_known is None else basis.node_known[centers]
        right, left, offset, condition = least_squares_factored(
            patterns, basis.reduction[centers], known, nodes.pattern, nodes.count, left
        )
        nodes.check(condition, self.name)
        return BlockFit(right, nodes.pattern, offset, condition, left)


def least_squares_factored(patterns: PatternBlock, reduction, known, inverse, n, out=None):
    """DTM-IV on node-dependent reduced bases ``reduction (n, F, n_e, n_free)`` (module docstring).
    Returns the per-pattern right factors ``(u, F k, m, F)``, the per-node left factors ``(n,
    n_free, F k)`` (written into ``out`` where given), the offsets ``(n, n_free)`` and the
    conditions ``(n,)``."""
    off_u, mask_u, kernel = patterns.offsets, patterns.mask, patterns.kernel
    u, width = mask_u.shape
    fields, ne, n_free = reduction.shape[1], reduction.shape[2], reduction.shape[-1]
    k = min(width, ne)  # the reduced QR's width
    right = np.zeros((u, fields, k, width, fields))
    s = np.empty((u, k, ne))
    # in batches of patterns: the monomials, the weighted design and its Q, each as large as the
    # right factors, exist for one batch at a time (local_algebra.pattern_batches)
    for batch in pattern_batches(u, width * max(ne, fields * k)):
        mono = patterns.basis.monomials(patterns.module, off_u[batch], (0,) * off_u.shape[-1])  # (b, m, n_e)
        root = np.sqrt(np.maximum(kernel(off_u[batch]) * mask_u[batch], 0.0))  # (b, m)
        q, s[batch] = np.linalg.qr(root[:, :, None] * mono)  # (b, m, k), (b, k, n_e)
        del mono
        q *= root[:, :, None]
        for f in range(fields):
            right[batch, f, :, :, f] = q.transpose(0, 2, 1)
    right = right.reshape(u, fields * k, width, fields)
    # the designs S R_i, per field: (n, F k, n_free) by one product per pattern
    each = np.repeat(inverse, fields) if fields > 1 else inverse  # (node, field) pairs
    design = pattern_times(s, each, reduction.reshape(n * fields, ne, n_free)).reshape(n, fields * k, n_free)
    left = np.empty((n, n_free, fields * k)) if out is None else out
    condition = np.empty(n)
    for lo in range(0, n, NODE_CHUNK):
        at = slice(lo, min(n, lo + NODE_CHUNK))
        left[at], condition[at] = least_squares_pseudo_inverse(design[at], patterns.local_solve)
    offset = np.zeros((n, n_free))
    if known is not None:  # o_i = -pinv(S R_i) S c_known_i
        moments = pattern_times(s, each, known.reshape(n * fields, ne, 1)).reshape(n, fields * k, 1)
        offset = -(left @ moments)[:, :, 0]
    return right, left, offset, condition
