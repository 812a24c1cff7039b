"""DTM-III (§4.3.3): the reduced basis tested with the kernel's derivatives.

Each free coefficient ``b`` is paired with the test function ``D^b W``:
``sum_j D^b W_j P_j a = sum_j D^b W_j T_j`` (Eq. 4.39 in 1D, Eq. 4.44 in 2D; the six tests
``W, W_x, W_y, W_xx, W_yy, W_xy`` of Eq. 4.44 match the six coefficients of Eq. 4.45), solved as
the square moment system of :mod:`.moments`.

Where the reduction depends on the node (``c = R_i a + K_i s_i``) the tests' moments of the
monomials ``sum_j D^b W_j M_j`` and their weights on the neighbours' values depend on the pattern
only, and each node inverts its moment matrix ``(sum_j D^b W_j M_j) R_i``
(:meth:`DTM3.fit_node_dependent`)."""

from __future__ import annotations

import numpy as np

from ..local_algebra import inverse_with_condition, pattern_batches
from ..varying import NODE_CHUNK, per_pattern_product
from .base import BlockFit, BlockNodes, PatternBlock
from .moments import MomentMethod, TestFunctions, kernel_derivative_tests


class DTM3(MomentMethod):
    """The DTM-III fit: tests ``D^b W`` on the reduced basis (Eq. 4.39, 4.44)."""

    name = "dtm3"
    thesis = "§4.3.3, Eq. 4.39, 4.44"
    node_dependent = True

    def stacked_tests(self, tests: TestFunctions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The test ``D^b W`` of every free coefficient ``b`` at once: its row ``sum_j D^b W_j P_j``,
        its moments of the monomials and its weights (:func:`.moments.kernel_derivative_tests`)."""
        return kernel_derivative_tests(tests)

    def fit_node_dependent(self, patterns: PatternBlock, nodes: BlockNodes, left: np.ndarray | None) -> BlockFit:
        basis, centers = patterns.basis, nodes.centers
        known = None if basis.node_known is None else basis.node_known[centers]
        right, left, offset, condition = moments_factored(
            patterns, basis.reduction[centers], known, nodes.pattern, nodes.count, left
        )
        nodes.check(condition, self.name)
        return BlockFit(right, nodes.pattern, offset, condition, left)


def moments_factored(patterns: PatternBlock, reduction, known, inverse, n, out=None):
    """DTM-III on node-dependent reduced bases ``reduction (n, F, n_e, n_free)`` (module
    docstring): test ``D^b W`` for each free coefficient ``b``. Returns right factors ``(u, n_free,
    m, F)``, left factors ``(n, n_free, n_free)`` (written into ``out`` where given), offsets and
    conditions. The patterns' kernel derivatives and monomials are evaluated a batch of patterns
    at a time (local_algebra.pattern_batches)."""
    off_u, mask_u, kernel, basis = patterns.offsets, patterns.mask, patterns.kernel, patterns.basis
    fields, ne, n_free = reduction.shape[1], reduction.shape[2], reduction.shape[-1]
    u, width = mask_u.shape
    tests = [(field, tuple(beta)) for field, beta in basis.free]
    right = np.zeros((u, n_free, width, fields))
    moments = np.empty((u, n_free, ne))
    zero = (0,) * off_u.shape[-1]
    for batch in pattern_batches(u, width * max(ne, n_free)):
        off, mask = off_u[batch], mask_u[batch]
        mono0 = basis.monomials(patterns.module, off, zero)  # (b, m, n_e)
        for t, (field, beta) in enumerate(tests):
            wb = kernel(off, beta) * mask  # D^b W at the neighbours (b, m)
            right[batch, t, :, field] = wb
            moments[batch, t] = (wb[:, None, :] @ mono0)[:, 0]
    test_field = np.array([field for field, _ in tests])
    # A_i[t, :] = moments[p(i), t, :] @ R_i[f_t]: per field, one product per pattern
    A = np.empty((n, n_free, n_free))
    C = np.zeros((n, n_free))
    mt = np.ascontiguousarray(moments.transpose(0, 2, 1))  # (u, n_e, tests)
    for f in range(fields):
        rows = np.flatnonzero(test_field == f)
        if not rows.size:
            continue
        own = np.ascontiguousarray(reduction[:, f].transpose(0, 2, 1))  # (n, n_free, n_e)
        A[:, rows, :] = per_pattern_product(own, inverse, mt[:, :, rows]).transpose(0, 2, 1)
        if known is not None:
            C[:, rows] = -per_pattern_product(known[:, f][:, None, :], inverse, mt[:, :, rows])[:, 0]
    left = np.empty((n, n_free, n_free)) if out is None else out
    condition = np.empty(n)
    for lo in range(0, n, NODE_CHUNK):
        at = slice(lo, min(n, lo + NODE_CHUNK))
        left[at], condition[at] = inverse_with_condition(A[at])
    offset = np.einsum("nkt,nt->nk", left, C) if known is not None else np.zeros((n, n_free))
    return right, left, offset, condition
