"""DTM-II (§4.3.2): the weighted fit equation differentiated, with the data's derivatives taken
from the neighbours' own fits (the two-hop coupling).

The fit equation ``W T = W P a`` (Eq. 4.22) is differentiated with respect to the evaluation
point, nodal values held fixed, and summed over the support (Eq. 4.23-4.28 in 1D, 4.30-4.35 in
2D): for each free coefficient ``b``, by the Leibniz rule,
``sum_j sum_{g <= b} C(b, g) D^{b-g} W_j D^g T_j = sum_j D^b (W P)_j a``. The term ``g = 0`` is
DTM-III's test row (:mod:`.dtm3`); the data derivatives ``D^g T_j`` at the neighbours (``g != 0``)
come from each neighbour's own DTM-III fit of the same expansion, so the rows are exact whenever
the expansion is. A node's coefficients then reach its neighbours' neighbours: every node is
fitted in one block, and the DTM-III operators of the same patterns are kept factored beside the
one-hop operators (:class:`~dtmgen.runtime.coupling.Coupling`, built by :meth:`DTM2.coupling`)."""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from math import comb, factorial

import numpy as np

from ..coupling import Coupling, apply_patterns
from ..negligible import prune_negligible
from .base import BlockFit, BlockNodes, PatternBlock
from .moments import MomentMethod, TestFunctions, TestRow


@dataclass(frozen=True)
class TwoHopTerms:
    """What the coupling needs of DTM-II's block: its derivative terms per pattern ``(row, field,
    gamma, weights (u, m))``, the moment systems' inverses ``A^-1 (u, n_free, n_free)``, the DTM-III
    operators of the same patterns ``(u, n_free, m, F)`` and their offsets ``(n, n_free)``."""

    terms: list
    inverse: np.ndarray
    estimates: np.ndarray
    estimate_offset: np.ndarray


class DTM2(MomentMethod):
    """The DTM-II fit: the Leibniz rows of Eq. 4.23-4.35 with DTM-III derivative estimates."""

    name = "dtm2"
    thesis = "§4.3.2, Eq. 4.22-4.35"
    varying_spacing = False
    couples_neighbours = True

    def test(self, tests: TestFunctions, field: int, beta: tuple[int, ...]) -> TestRow:
        phi0, mono0 = tests.values(tests.zero)
        wb = tests.weight(beta)
        row, moment = (wb[:, None, :] @ phi0[:, :, field, :])[:, 0], (wb[:, None, :] @ mono0)[:, 0]  # gamma = 0
        terms = []
        for gamma in _below(beta):
            if not any(gamma):
                continue
            weight = _binomial(beta, gamma) * tests.weight(_minus(beta, gamma))
            phig, monog = tests.values(gamma)
            row += (weight[:, None, :] @ phig[:, :, field, :])[:, 0]
            moment += (weight[:, None, :] @ monog)[:, 0]
            terms.append((gamma, weight))
        return TestRow(row, moment, wb, tuple(terms))

    def fit(self, patterns: PatternBlock, nodes: BlockNodes) -> BlockFit:
        system, estimates = self.systems(patterns)
        offset, condition = self.offsets(system, patterns, nodes, self.name)
        # the DTM-III fits of the same patterns (the neighbours' derivative estimates), with their offsets
        offset3, _ = self.offsets(estimates, patterns, nodes, "dtm2 (the DTM-III fits behind its derivative estimates)")
        two_hop = TwoHopTerms(system.terms, system.inverse, estimates.local, offset3)
        return BlockFit(system.local, nodes.pattern, offset, condition, coupling=two_hop)

    def coupling(self, basis, neighbours, sources, offset, pattern, last: BlockFit):
        """D^g T at the neighbours (Eq. 4.24-4.28) from each neighbour's own DTM-III fit of the same
        expansion, so the DTM-II test rows are exact whenever the expansion is.

        Term ``t`` (test row ``r``, field ``f``, derivative ``g``, weights ``w_ij``) adds
        ``A_i^-1[:, r] sum_j w_ij D^g T_f(x_j)`` to node ``i``'s free coefficients, where
        ``h^|g| D^g T_f(x_j) = v_t . (H3_j T + o3_j) + k_t(x_j)`` from the DTM-III fit of ``j``
        (``v_t`` picks and scales the coefficient of ``g``, ``k_t`` its known part). All terms
        share one left factor ``M[i, k, j, :] = sum_t A_i^-1[k, r_t] w_t,ij v_t``, which depends on
        node ``i``'s neighbour pattern only: it is formed and kept per pattern (each node's is
        ``M[pattern[i]]``). The DTM-III fits are those of the same patterns, from the same block."""
        two_hop: TwoHopTerms = last.coupling
        terms_u, Ainv_u, local3_u, offset3 = two_hop.terms, two_hop.inverse, two_hop.estimates, two_hop.estimate_offset
        if not terms_u:
            return None, offset
        exps = [tuple(e) for e in basis.exponents]
        N, m = neighbours.index.shape
        n_free = basis.reduction.shape[-1]
        T, u = len(terms_u), len(Ainv_u)
        picks = np.empty((T, n_free))  # v_t
        weights = np.empty((u, T, m))  # w_t,ij per pattern
        columns = np.empty((u, n_free, T))  # A_i^-1[:, r_t] per pattern
        known = None if basis.known is None or sources is None else np.empty((basis.known.shape[-1], T))
        for t, (r, field, gamma, weight) in enumerate(terms_u):
            k = exps.index(tuple(gamma))
            picks[t] = _factorial(gamma) * basis.reduction[field, k, :]
            weights[:, t, :] = weight
            columns[:, :, t] = Ainv_u[:, :, r]
            if known is not None:
                known[:, t] = _factorial(gamma) * basis.known[field, k, :]
        if known is not None and known.any():  # the k_t at the neighbours (structurally zero in most 2D scenes)
            offset = offset + known_at_neighbours(columns, weights, pattern, neighbours.index, sources @ known)
        # M[u, k, j, l] = sum_t columns[u, k, t] picks[t, l] weights[u, t, j], contracted over t in one
        # batched product after the small (u, k l, T) factor (not through a (u, T, m, n_free) spread)
        factor = (columns[:, :, None, :] * picks.T[None, None, :, :]).reshape(u, n_free * n_free, T)
        M = np.ascontiguousarray((factor @ weights).reshape(u, n_free, n_free, m).transpose(0, 1, 3, 2))
        # the DTM-III operators without their negligible entries (runtime/negligible.py): 30 % of the
        # plate's at 793 nodes, and each would cost a partial product in every two-hop row through it
        local3_u = np.ascontiguousarray(local3_u)
        u3, k3, m3, F3 = local3_u.shape
        prune_negligible(local3_u.reshape(u3 * k3, m3 * F3))  # a view: local3_u is this block's own
        coupling = Coupling(M, pattern, neighbours.index, local3_u, pattern)
        if offset3.any():  # the neighbours' DTM-III offsets o3_j (zero without sources)
            offset += coupling.apply_left(offset3)
        return coupling, offset


def known_at_neighbours(columns, weights, pattern, index, known) -> np.ndarray:
    """``sum_t A_i^-1[:, r_t] sum_j w_t,ij k_t(x_j)`` for every node ``i`` ``(N, n_free)``, from
    ``columns (u, n_free, T)`` (``A^-1[:, r_t]``) and ``weights (u, T, m)`` per pattern and the
    known parts ``known (N, T)`` at the nodes: one per-pattern operator over the neighbours.
    (Zero wherever a free coefficient's lower derivatives are all free, as in 1D and 2D scenes
    at orders 2-4; poisson3d at order 3 has such terms.)"""
    per_pattern = columns[:, :, None, :] * weights.transpose(0, 2, 1)[:, None, :, :]  # (u, n_free, m, T)
    return apply_patterns(per_pattern, pattern, index, known)


def _below(beta: tuple[int, ...]):
    return itertools.product(*(range(b + 1) for b in beta))


def _minus(beta, gamma) -> tuple[int, ...]:
    return tuple(b - g for b, g in zip(beta, gamma, strict=True))


def _binomial(beta, gamma) -> float:
    out = 1
    for b, g in zip(beta, gamma, strict=True):
        out *= comb(b, g)
    return float(out)


def _factorial(gamma) -> float:
    out = 1
    for g in gamma:
        out *= factorial(g)
    return float(out)
