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


def known_offsets(
    module, fits: LocalFits, points: np.ndarray, nb: Neighbourhood, h: float, known: np.ndarray
) -> np.ndarray:
    """``o_i = -H_i kappa_i`` ``(N, n_free)`` for scaled known parts ``known (N, F, n_e)``
    (fits of a single-hop method: ssph, dtm1, dtm3, dtm4)."""
    if fits.extra is not None:
        raise ValueError("DTM-II's fits couple neighbouring nodes; their offsets are not of this form")
    N = len(points)
    n_free = fits.offset.shape[1]
    out = np.empty((N, n_free))
    columns = np.ascontiguousarray(points.T)
    for lo in range(0, N, CHUNK):
        ids = np.arange(lo, min(N, lo + CHUNK))
        offsets = support_offsets(columns, nb.index[ids], ids) / h  # (n, m, dim)
        mono = module.monomials(*np.moveaxis(offsets, -1, 0))  # (n, m, n_e)
        kappa = np.einsum("nme,nfe->nmf", mono, known[ids]) * nb.mask[ids][:, :, None]
        right = fits.patterns[fits.pattern[ids]]  # (n, n_t, m, F)
        z = np.einsum("ntmf,nmf->nt", right, kappa)
        if fits.left is not None:
            z = np.einsum("nkt,nt->nk", fits.left[ids], z)
        out[ids] = -z
    return out
