"""A consistency self-check of the local fits: applied to data that a node's expansion carries
exactly (its own basis functions, sampled at its neighbours), a fit must return those functions'
coefficients to rounding (``H Phi = I``, the polynomial reproduction of least-squares and moment
methods). A fit that does not is inconsistent: its error does not vanish under refinement (DTM-I's
reading of Eq. 4.14-4.21 moves the data's derivatives onto the kernel by parts, which the discrete
sums do not commute with). Checked per neighbour pattern (a few hundred on a grid) or, where there
are more distinct fits (node-dependent bases, scattered nodes), on a sample of them and the
worst-conditioned; DTM-II's fits couple neighbouring nodes and are not checked here.
"""

from __future__ import annotations

import numpy as np

from .local import LocalFits, ScaledBasis
from .local_algebra import pattern_batches
from .monomials import monomials
from .neighbours import Neighbourhood, support_offsets

#: Fits checked, evenly spread, when there are more distinct ones (every node its own operator:
#: node-dependent bases, scattered nodes); with them the :data:`WORST` worst-conditioned, where
#: rounding is largest.
SAMPLE = 2000
WORST = 100


def reproduction_error(
    module, basis: ScaledBasis, fits: LocalFits, points: np.ndarray, nb: Neighbourhood, h: float, required: np.ndarray
) -> float | None:
    """The largest ``|H Phi - I|`` entry over the checked fits whose fit enters the global system,
    relative to one (the coefficients are scaled by h), or None where it is not checked (DTM-II)."""
    if fits.extra is not None:
        return None
    candidates = np.flatnonzero(required)
    if not candidates.size:
        return 0.0
    if fits.left is None:  # one operator per pattern: check a node of each pattern in use, in pattern order
        _, first = np.unique(fits.pattern[candidates], return_index=True)
        candidates = candidates[first]
    nodes = candidates
    if len(candidates) > SAMPLE:  # every node its own operator: an even sample and the worst-conditioned
        even = candidates[np.linspace(0, len(candidates) - 1, SAMPLE).astype(int)]
        worst = candidates[np.argsort(fits.condition[candidates], kind="stable")[-WORST:]]
        nodes = np.union1d(even, worst)
    columns = np.ascontiguousarray(points.T)
    u, n_t, m, F = fits.patterns.shape
    n_free, n_e = basis.n_free, len(basis.exponents)
    largest = 0.0
    # in batches of nodes, so that no temporary outgrows a batch of pattern fits (local_algebra.pattern_batches)
    for batch in pattern_batches(len(nodes), m * max(n_e, F * n_free, n_t * F)):
        ids = nodes[batch]
        offsets = support_offsets(columns, nb.index[ids], ids) / h  # (n, m, dim)
        mono = monomials(module.EXPONENTS, offsets)  # (n, m, n_e)
        padded = ~nb.mask[ids]  # padding slots carry no data
        if basis.per_node:  # (n, m, F, n_free), batched BLAS
            phi = (mono[:, None] @ basis.reduction[ids]).transpose(0, 2, 1, 3)
            phi[padded] = 0.0
        elif F == 1:  # one product over every node and neighbour on the monomials' planes, no copy of them
            planes = np.moveaxis(mono, -1, 0).reshape(n_e, -1)  # (n_e, n m), contiguous: monomials' own layout
            phi_t = (basis.reduction[0].T @ planes).reshape(n_free, len(ids), m)
            phi_t *= ~padded  # zero at the padding (signed zeros: the largest magnitude below is the same)
            phi = phi_t.transpose(1, 2, 0)[:, :, None, :]  # (n, m, 1, n_free), a view
        else:  # one product per field over every node and neighbour
            flat = mono.reshape(-1, n_e)
            phi = np.stack([flat @ r for r in basis.reduction], axis=-2).reshape(len(ids), m, F, n_free)
            phi[padded] = 0.0
        used = fits.pattern[ids]
        if len(used) and used[-1] - used[0] == len(used) - 1 and np.all(np.diff(used) == 1):
            operators = fits.patterns[used[0] : used[-1] + 1]  # every pattern once, in order: a view, no gathered copy
        else:
            operators = fits.patterns[used]
        if fits.left is not None:  # node-dependent: left factor per node times the pattern's right factor
            operators = (fits.left[ids] @ operators.reshape(len(ids), n_t, m * F)).reshape(len(ids), -1, m, F)
        product = operators.reshape(len(ids), -1, m * F) @ phi.reshape(len(ids), m * F, -1)
        product.reshape(len(ids), -1)[:, :: n_free + 1] -= 1.0  # the identity's diagonal only
        largest = max(largest, float(np.abs(product, out=product).max(initial=0.0)))
    return largest
