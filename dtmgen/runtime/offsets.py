"""The offsets a node's own known part gives its fit, for any known part.

A fit of node ``i`` maps its neighbours' values to free coefficients, ``a_i = H_i T_nbr + o_i``.
When the node's expansion carries a known part ``c_known_i`` (``c = R_i a + c_known_i``), the fit is
of the data minus that part at the neighbours, so ``o_i = -H_i kappa_i`` with ``kappa_ij =
P(x_j - x_i) . c_known_i`` (the known part sampled at the neighbours). The offset is linear in the
known part: a Newton step fits once and takes the offsets of several known parts (its residual's,
and in continuation the parameter's) from the same operators.
"""

from __future__ import annotations

import numpy as np

from .local import LocalFits
from .neighbours import Neighbourhood, support_offsets
from .threads import CHUNK
from .varying import per_pattern_product

#: Bytes of neighbour monomials kept between calls (a Newton iteration's nodes do not move).
KEEP_MONOMIALS = 256 * 2**20


class SupportMonomials:
    """The monomials of every node's scaled neighbour offsets ``(N, m, n_e)``, in chunks,
    computed once and kept when they fit :data:`KEEP_MONOMIALS` (else made again on each use)."""

    def __init__(self, module, points: np.ndarray, nb: Neighbourhood, h: float):
        self.module, self.nb, self.h = module, nb, h
        self.columns = np.ascontiguousarray(points.T)
        self.count = len(points)
        size = self.count * nb.index.shape[1] * len(module.EXPONENTS) * 8
        self.kept: dict[int, np.ndarray] | None = {} if size <= KEEP_MONOMIALS else None

    def chunk(self, lo: int, ids: np.ndarray) -> np.ndarray:
        if self.kept is not None and lo in self.kept:
            return self.kept[lo]
        offsets = support_offsets(self.columns, self.nb.index[ids], ids) / self.h  # (n, m, dim)
        mono = self.module.monomials(*np.moveaxis(offsets, -1, 0))  # (n, m, n_e)
        if self.kept is not None:
            self.kept[lo] = mono
        return mono


def known_offsets(
    module,
    fits: LocalFits,
    points: np.ndarray,
    nb: Neighbourhood,
    h: float,
    known: np.ndarray,
    monomials: SupportMonomials | None = None,
) -> np.ndarray:
    """``o_i = -H_i kappa_i`` ``(N, n_free)`` for scaled known parts ``known (N, F, n_e)``
    (fits of a single-hop method: ssph, dtm1, dtm3, dtm4); ``monomials`` may carry the support
    monomials from an earlier call on the same nodes."""
    if fits.extra is not None:
        raise ValueError("DTM-II's fits couple neighbouring nodes; their offsets are not of this form")
    N = len(points)
    n_free = fits.offset.shape[1]
    out = np.empty((N, n_free))
    monomials = SupportMonomials(module, points, nb, h) if monomials is None else monomials
    u, n_t = fits.patterns.shape[:2]
    right_t = np.ascontiguousarray(fits.patterns.reshape(u, n_t, -1).transpose(0, 2, 1))  # (u, m F, n_t)
    for lo in range(0, N, CHUNK):
        ids = np.arange(lo, min(N, lo + CHUNK))
        mono = monomials.chunk(lo, ids)
        kappa = np.einsum("nme,nfe->nmf", mono, known[ids]) * nb.mask[ids][:, :, None]
        # z_i = right_p(i) . kappa_i, one product per pattern (no per-node copy of the right factors)
        z = per_pattern_product(kappa.reshape(len(ids), 1, -1), fits.pattern[ids], right_t)[:, 0]
        if fits.left is not None:
            z = np.einsum("nkt,nt->nk", fits.left[ids], z)
        out[ids] = -z
    return out
