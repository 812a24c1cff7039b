"""The weighted least-squares fit shared by SSPH and DTM-IV, on distinct neighbour patterns.

``min sum_j W_j |T_j - P_j a|^2`` over the free coefficients ``a`` of the basis ``P`` (the full
Taylor basis for SSPH, the reduced one for DTM-IV), solved from the weighted basis ``sqrt(W) P``
itself (``local_solve``, :func:`~dtmgen.runtime.local_algebra.least_squares_pseudo_inverse`): by
the normal equations ``C a = D T`` (Eq. 3.9) through the Cholesky factor of ``C`` (default), QR
where the design is too ill-conditioned for them; by QR throughout; or by the SVD throughout. The
condition number is the 1-norm condition of the design's triangular factor either way."""

from __future__ import annotations

import numpy as np

from ..local_algebra import least_squares_pseudo_inverse, pattern_batches
from ..symmetry import shared_fit
from ..threads import map_blocks
from .base import BlockFit, BlockNodes, LocalMethod, PatternBlock, kernel_rows, known_offset


class LeastSquaresMethod(LocalMethod):
    """A method whose local fit is the weighted least-squares one (module docstring)."""

    least_squares = True

    def fit(self, patterns: PatternBlock, nodes: BlockNodes) -> BlockFit:
        has_known = nodes.sources is not None and patterns.basis.known is not None
        own_patterns = patterns.mirrors is None and isinstance(nodes.gather, slice)  # each node its own, in order
        if has_known and patterns.local_solve == "compiled" and own_patterns:
            # every node its own pattern (scattered nodes): the kernel applies the known part at each
            # node's neighbours itself, without the patterns' G (n_e products a neighbour instead of one)
            from .compiled_fit import compiled_least_squares_patterns

            operators, condition, offset = compiled_least_squares_patterns(
                patterns, True, least_squares_patterns, sources=nodes.sources
            )
            nodes.check(condition, self.name)
            return BlockFit(operators, nodes.pattern, offset, condition)
        operators, condition_u, G_u = shared_fit(least_squares_patterns, patterns, known=has_known)
        condition = condition_u[nodes.gather]
        nodes.check(condition, self.name)
        if not has_known:
            return BlockFit(operators, nodes.pattern, np.zeros((nodes.count, patterns.basis.n_free)), condition)
        offset = known_offset(G_u, patterns.basis.known, nodes.gather, nodes.sources)
        return BlockFit(operators, nodes.pattern, offset, condition)


def least_squares_patterns(patterns: PatternBlock, known: bool = False):
    """``min sum_j W_j |T_j - P_j a|^2`` on each distinct pattern.

    Returns the operators ``(u, n_free, m, F)``, their condition numbers and, with ``known``, the
    patterns' ``G = sum_j H_j mono_j`` ``(u, n_free, F, n_e)`` (the offset of the known part at the
    neighbours, ``o = -H kappa`` with ``kappa_j = mono_j . c_known``, is then ``-G c_known`` per
    node), in batches of patterns (:func:`~dtmgen.runtime.local_algebra.pattern_batches`). The
    patterns' ``columns`` scale the basis for the factorisation (a varying spacing), the operators
    then returned unscaled. ``local_solve="compiled"``: the normal equations by one compiled pass
    per pattern (:mod:`.compiled_fit`)."""
    if patterns.local_solve == "compiled":
        from .compiled_fit import compiled_least_squares_patterns

        return compiled_least_squares_patterns(patterns, known, least_squares_patterns)
    module, basis, kernel, columns = patterns.module, patterns.basis, patterns.kernel, patterns.columns
    off_u, mask_u = patterns.offsets, patterns.mask
    u, width = mask_u.shape
    fields, n_free = basis.fields, basis.n_free
    n_e = len(basis.exponents)
    zero = (0,) * off_u.shape[-1]
    operators = patterns.operators((n_free, width, fields))
    condition = np.empty(u)
    G = np.empty((u, n_free, fields, n_e)) if known else None
    reduction = basis.reduction  # (F, n_e, n_free); SSPH's is the identity, which needs no product
    identity = fields == 1 and n_e == n_free and np.array_equal(reduction[0], np.eye(n_e))
    batches = pattern_batches(u, width * max(fields * n_free, n_e))
    # the kernel on this thread, batch by batch (a kernel may derive on its first call), so the
    # batches' algebra can run over the threads
    roots = None
    if len(batches) > 1:
        roots = np.empty((u, width))
        for batch in batches:
            roots[batch] = np.sqrt(np.maximum(kernel_rows(kernel, batch)(off_u[batch]) * mask_u[batch], 0.0))

    def fit_batch(batch: slice) -> None:
        off, mask = off_u[batch], mask_u[batch]
        b = len(mask)
        if roots is None:
            root = np.sqrt(np.maximum(kernel_rows(kernel, batch)(off) * mask, 0.0))  # (b, m)
        else:
            root = roots[batch]
        # sqrt(W) M, C-contiguous (the monomials come as planes): both products below run on it
        weighted = np.multiply(basis.monomials(module, off, zero), root[:, :, None], out=np.empty((b, width, n_e)))
        if identity:
            design = weighted
        elif fields == 1:
            design = weighted @ reduction[0]
        else:  # rows (j, f)
            design = np.stack([weighted @ r for r in reduction], axis=-2).reshape(b, -1, n_free)
        if columns is not None:
            design = design * columns[batch][:, None, :]
        pinv, condition[batch] = least_squares_pseudo_inverse(design, patterns.local_solve)  # (b, n_free, m*F)
        del design
        pinv = pinv.reshape(b, n_free, width, fields)
        if columns is not None:
            pinv *= columns[batch][:, :, None, None]
        np.multiply(pinv, root[:, None, :, None], out=operators[batch])
        if known:  # G[u, k, f, e] = sum_j operators[u, k, j, f] mono[u, j, e] = (pinv_f @ sqrt(W) M)[u, k, e]
            for f in range(fields):
                G[batch, :, f, :] = pinv[:, :, :, f] @ weighted

    map_blocks(fit_batch, batches)  # each batch writes its own rows; serial inside a thread's block
    return operators, condition, G
