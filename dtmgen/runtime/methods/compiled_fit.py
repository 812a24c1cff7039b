"""The weighted least-squares fit of distinct neighbour patterns by the normal equations, compiled
(``local_solve="compiled"``, the optional dependency numba: ``pip install 'dtmgen[fast]'``).

The same fit as ``local_solve="normal"`` (:func:`~dtmgen.runtime.local_algebra.least_squares_pseudo_inverse`,
the thesis's ``C Q = D F``, Eq. 3.9), one pass per pattern instead of batched numpy passes over
every pattern: from the pattern's scaled offsets, its kernel weights ``W`` (evaluated by the
kernel's numpy code first) and the basis ``P = M R`` (the monomials at the offsets times the
module's reduction, Eq. 5.12; SSPH's is the identity), the weighted design ``D = sqrt(W) P``, the
normal matrix ``C = D^T D``, its Cholesky factor ``C = R^T R``, ``R^-1`` by substitution, the
1-norm condition ``||R||_1 ||R^-1||_1`` and the operator rows ``H = R^-1 R^-T D^T sqrt(W)``
written directly into the output array, with the known part: on shared patterns their
``G = sum_j H_j M_j``, where every node is its own pattern (scattered nodes) the node's offset
``o = -H kappa`` from its known coefficients at its neighbours, ``kappa_j = M_j K s_n``, one
product a neighbour instead of ``G``'s ``n_e``. A pattern
whose ``C`` the Cholesky does not take, or whose condition reaches
:data:`~dtmgen.runtime.local_algebra.NORMAL_CONDITION`, is solved again by the numpy QR path, as
``normal`` does. numba is imported the first time this fit runs, never by ``import dtmgen``; the
compiled kernel is cached on disk (numba's ``cache=True``, beside this file's ``__pycache__``).
"""

from __future__ import annotations

import importlib.util
from dataclasses import replace

import numpy as np

from ...options import OptionError
from ..local_algebra import NORMAL_CONDITION, pattern_batches
from .base import PatternBlock, kernel_rows, known_offset

#: The kernel's loops over a pattern's neighbours run over a multiple of this many (the padding's
#: weights zero): whole AVX-512 registers. Eight, not 32: a support of 55 neighbours then takes 56
#: slots, not 64, and the kernel 0.88x the time (benchmarks/perf/perf_scattered.py's setting).
LANES = 8

#: What a user runs to get the compiled fit.
INSTALL = "pip install numba (or pip install 'dtmgen[fast]')"

_compiled = None


def available() -> bool:
    """Whether numba can be imported (looked up without importing it)."""
    return importlib.util.find_spec("numba") is not None


def compiled_kernel():
    """The compiled per-pattern kernel (:func:`_fit_patterns` through ``numba.njit``), compiled or
    loaded from numba's disk cache the first time; :class:`~dtmgen.options.OptionError` naming the
    install where numba is missing."""
    global _compiled
    if _compiled is None:
        try:
            import numba
        except ImportError as error:
            raise OptionError(f"local_solve 'compiled' needs numba, which is not installed: {INSTALL}") from error
        _compiled = numba.njit(cache=True, nogil=True, parallel=False, fastmath={"reassoc", "contract"})(_fit_patterns)
    return _compiled


def compiled_least_squares_patterns(
    patterns: PatternBlock, known: bool, least_squares_patterns, sources: np.ndarray | None = None
):
    """:func:`~dtmgen.runtime.methods.least_squares.least_squares_patterns` by the compiled normal
    equations (module docstring): the operators ``(u, n_free, m, F)``, their conditions and, with
    ``known``, ``G`` ``(u, n_free, F, n_e)``; the same as ``local_solve="normal"`` to rounding.
    ``sources`` (each pattern one node's, in node order: its source transforms ``(u, n_s)``): with
    ``known``, the nodes' offsets of the known part ``o = -H kappa`` ``(u, n_free)`` (as
    :func:`~dtmgen.runtime.methods.base.known_offset` gives them from ``G``) in place of ``G``,
    applied inside the kernel at each node's neighbours (``kappa_j = M_j K s``), with no ``G``
    formed. ``least_squares_patterns``: the numpy fit, for the patterns the compiled one passes on."""
    fit = compiled_kernel()
    basis, kernel, columns = patterns.basis, patterns.kernel, patterns.columns
    off_u, mask_u = patterns.offsets, patterns.mask
    u, width = mask_u.shape
    fields, n_free = basis.fields, basis.n_free
    n_e = len(basis.exponents)
    per_node = known and sources is not None

    def by_numpy(block: PatternBlock, rows):
        """The numpy fit of ``block`` (the patterns ``rows``), with offsets in place of ``G`` where asked."""
        operators, condition, G = least_squares_patterns(block, known)
        if per_node:
            return operators, condition, known_offset(G, basis.known, slice(None), sources[rows])
        return operators, condition, G

    if u == 0 or width * fields < n_free:  # no patterns, or fewer rows than unknowns: the SVD, as "normal" does
        return by_numpy(replace(patterns, local_solve="normal"), slice(None))
    operators = patterns.operators((n_free, width, fields))
    condition = np.empty(u)
    mode = 0 if not known else (2 if per_node else 1)
    G = np.empty((u, n_free, fields, n_e)) if mode == 1 else np.empty((1, 1, 1, 1))
    offset = np.empty((u, n_free)) if mode == 2 else np.empty((1, 1))
    known_matrix = np.ascontiguousarray(basis.known, dtype=float) if mode == 2 else np.empty((1, 1, 1))
    source_rows = np.ascontiguousarray(sources, dtype=float) if mode == 2 else np.empty((1, 1))
    exponents = np.ascontiguousarray(basis.exponents, dtype=np.int64)
    reduction = np.ascontiguousarray(basis.reduction, dtype=float)
    unit = np.ones((1, n_free))
    # the kernel's values (numpy) per batch of patterns: the only temporary a batch has
    for batch in pattern_batches(u, width):
        off = np.ascontiguousarray(off_u[batch], dtype=float)
        weight = np.ascontiguousarray(kernel_rows(kernel, batch)(off) * mask_u[batch], dtype=float)
        scale = unit if columns is None else np.ascontiguousarray(columns[batch], dtype=float)
        fit(
            off,
            weight,
            exponents,
            reduction,
            scale,
            columns is not None,
            NORMAL_CONDITION,
            operators[batch],
            condition[batch],
            mode,
            G[batch] if mode == 1 else G,
            known_matrix,
            source_rows[batch] if mode == 2 else source_rows,
            offset[batch] if mode == 2 else offset,
        )
    fallback = np.flatnonzero(~(condition < NORMAL_CONDITION))
    if len(fallback):  # the normal equations' refusals, by QR (the SVD past its limit), as "normal" does
        sub = replace(patterns.rows(fallback), local_solve="qr")
        operators[fallback], condition[fallback], known_sub = by_numpy(sub, fallback)
        if mode == 1:
            G[fallback] = known_sub
        elif mode == 2:
            offset[fallback] = known_sub
    return operators, condition, (None, G, offset)[mode]


def _fit_patterns(  # noqa: C901
    off, weight, exponents, reduction, columns, scaled, limit, out, condition, known, G, known_matrix, sources, offset
):
    """The per-pattern fit, compiled by :func:`compiled_kernel` (plain Python as written here).

    ``off (b, m, dim)`` scaled offsets, ``weight (b, m)`` kernel values times the mask, ``exponents
    (n_e, dim)``, ``reduction (F, n_e, k)``, ``columns (b, k)`` where ``scaled`` (else unused),
    ``out (b, k, m, F)`` the operators, ``condition (b,)``; ``known``: 0 no known part, 1 the
    patterns' ``G (b, k, F, n_e)``, 2 each pattern one node's offsets ``offset (b, k)`` from its
    source transforms ``sources (b, n_s)`` and the known part's ``known_matrix (F, n_e, n_s)``
    (an array its mode does not use may be any of its dimension). A pattern whose Cholesky fails
    gets an infinite condition, one whose condition reaches ``limit`` keeps its condition and
    unwritten operators (the caller solves both again)."""
    b, m, dim = off.shape
    fields, n_e, k = reduction.shape
    mp = -(-m // LANES) * LANES  # neighbours padded with zero weights: whole vector loops, no scalar remainders
    rows = mp * fields
    order = 0
    for e in range(n_e):
        for a in range(dim):
            order = max(order, exponents[e, a])
    powers = np.zeros((dim, max(order, 1) + 1, mp))  # the first power is written at every order
    mono = np.empty((n_e, mp))
    root = np.zeros(mp)
    design = np.empty((k, rows))  # D^T: row c the basis column c over the rows (f, j) = f m + j
    lower = np.zeros((k, k))  # the Cholesky factor L = R^T
    inverse = np.zeros((k, k))  # L^-1 = R^-T
    normal_inverse = np.empty((k, k))  # C^-1 = R^-1 R^-T
    row = np.empty(rows)
    kappa = np.zeros(rows)
    n_s = known_matrix.shape[2]
    for n in range(b):
        for j in range(m):
            w = weight[n, j]
            root[j] = np.sqrt(w) if w > 0.0 else (0.0 if w <= 0.0 else np.nan)  # a NaN weight reaches QR
        for a in range(dim):
            for j in range(mp):
                powers[a, 0, j] = 1.0
            for j in range(m):
                powers[a, 1, j] = off[n, j, a]
            for p in range(2, order + 1):
                for j in range(mp):
                    powers[a, p, j] = powers[a, p - 1, j] * powers[a, 1, j]
        for e in range(n_e):
            p0 = exponents[e, 0]
            for j in range(mp):
                mono[e, j] = powers[0, p0, j]
            for a in range(1, dim):
                p = exponents[e, a]
                if p > 0:
                    for j in range(mp):
                        mono[e, j] *= powers[a, p, j]
        if known == 2:  # the known part at the neighbours, kappa_(f, j) = sum_e M_j,e (K s_n)_(f, e)
            for f in range(fields):
                for j in range(mp):
                    kappa[f * mp + j] = 0.0
                for e in range(n_e):
                    c = 0.0
                    for q in range(n_s):
                        c += known_matrix[f, e, q] * sources[n, q]
                    if c != 0.0:
                        for j in range(mp):
                            kappa[f * mp + j] += c * mono[e, j]
        # the weighted design D = sqrt(W) M R (columns scaled), transposed
        for c in range(k):
            s = columns[n, c] if scaled else 1.0
            for f in range(fields):
                for j in range(mp):
                    design[c, f * mp + j] = 0.0
                for e in range(n_e):
                    r = reduction[f, e, c]
                    if r != 0.0:
                        for j in range(mp):
                            design[c, f * mp + j] += r * mono[e, j]
                for j in range(mp):
                    design[c, f * mp + j] *= root[j] * s
        # C = D^T D (lower half), four entries a pass over row i (its loads shared), then its Cholesky factor
        for i in range(k):
            c = 0
            while c + 4 <= i + 1:
                t0 = 0.0
                t1 = 0.0
                t2 = 0.0
                t3 = 0.0
                for q in range(rows):
                    v = design[i, q]
                    t0 += v * design[c, q]
                    t1 += v * design[c + 1, q]
                    t2 += v * design[c + 2, q]
                    t3 += v * design[c + 3, q]
                lower[i, c] = t0
                lower[i, c + 1] = t1
                lower[i, c + 2] = t2
                lower[i, c + 3] = t3
                c += 4
            while c <= i:
                t0 = 0.0
                for q in range(rows):
                    t0 += design[i, q] * design[c, q]
                lower[i, c] = t0
                c += 1
        factored = True
        for i in range(k):
            for c in range(i + 1):
                t = lower[i, c]
                for q in range(c):
                    t -= lower[i, q] * lower[c, q]
                if i == c:
                    if not t > 0.0:
                        factored = False
                        break
                    lower[i, i] = np.sqrt(t)
                else:
                    lower[i, c] = t / lower[c, c]
            if not factored:
                break
        if not factored:
            condition[n] = np.inf
            continue
        # L^-1 by forward substitution; ||R||_1 and ||R^-1||_1 are the largest row sums of L and L^-1
        for i in range(k):
            inverse[i, i] = 1.0 / lower[i, i]
            for c in range(i):
                t = 0.0
                for q in range(c, i):
                    t += lower[i, q] * inverse[q, c]
                inverse[i, c] = -t * inverse[i, i]
        norm_r = 0.0
        norm_inverse = 0.0
        for i in range(k):
            t = 0.0
            v = 0.0
            for c in range(i + 1):
                t += abs(lower[i, c])
                v += abs(inverse[i, c])
            norm_r = max(norm_r, t)
            norm_inverse = max(norm_inverse, v)
        cond = norm_r * norm_inverse
        condition[n] = cond
        if not cond < limit:
            continue
        # C^-1 = L^-T L^-1
        for i in range(k):
            for c in range(i + 1):
                t = 0.0
                for q in range(i, k):
                    t += inverse[q, i] * inverse[q, c]
                normal_inverse[i, c] = t
                normal_inverse[c, i] = t
        # H = C^-1 D^T, its rows scaled back by the columns and by sqrt(W): the operators. A first pass
        # over the row takes the first k mod 4 terms (or four), each further pass four (the row loaded
        # and stored a quarter as often), a last one scales the row and writes it out
        first = k % 4 if k % 4 else 4
        for i in range(k):
            if first == 1:
                t0 = normal_inverse[i, 0]
                for q in range(rows):
                    row[q] = t0 * design[0, q]
            elif first == 2:
                t0 = normal_inverse[i, 0]
                t1 = normal_inverse[i, 1]
                for q in range(rows):
                    row[q] = t0 * design[0, q] + t1 * design[1, q]
            elif first == 3:
                t0 = normal_inverse[i, 0]
                t1 = normal_inverse[i, 1]
                t2 = normal_inverse[i, 2]
                for q in range(rows):
                    row[q] = t0 * design[0, q] + t1 * design[1, q] + t2 * design[2, q]
            else:
                t0 = normal_inverse[i, 0]
                t1 = normal_inverse[i, 1]
                t2 = normal_inverse[i, 2]
                t3 = normal_inverse[i, 3]
                for q in range(rows):
                    row[q] = t0 * design[0, q] + t1 * design[1, q] + t2 * design[2, q] + t3 * design[3, q]
            c = first
            while c < k:
                t0 = normal_inverse[i, c]
                t1 = normal_inverse[i, c + 1]
                t2 = normal_inverse[i, c + 2]
                t3 = normal_inverse[i, c + 3]
                for q in range(rows):
                    row[q] += t0 * design[c, q] + t1 * design[c + 1, q] + t2 * design[c + 2, q] + t3 * design[c + 3, q]
                c += 4
            s = columns[n, i] if scaled else 1.0
            if known == 2:  # the node's offset o_k = -sum_(j, f) H[k, j, f] kappa_(f, j), beside the write
                t0 = 0.0
                for f in range(fields):
                    for j in range(m):
                        v = row[f * mp + j] * (s * root[j])
                        out[n, i, j, f] = v
                        t0 += v * kappa[f * mp + j]
                offset[n, i] = -t0
                continue
            for f in range(fields):
                for j in range(mp):
                    row[f * mp + j] *= s * root[j]
            if fields == 1:  # contiguous on both sides
                for j in range(m):
                    out[n, i, j, 0] = row[j]
            else:
                for j in range(m):
                    for f in range(fields):
                        out[n, i, j, f] = row[f * mp + j]
            if known == 1:  # G[k, f, e] = sum_j H[k, j, f] M_j,e, four monomials a pass over the row
                for f in range(fields):
                    e = 0
                    while e + 4 <= n_e:
                        t0 = 0.0
                        t1 = 0.0
                        t2 = 0.0
                        t3 = 0.0
                        for j in range(mp):
                            v = row[f * mp + j]
                            t0 += v * mono[e, j]
                            t1 += v * mono[e + 1, j]
                            t2 += v * mono[e + 2, j]
                            t3 += v * mono[e + 3, j]
                        G[n, i, f, e] = t0
                        G[n, i, f, e + 1] = t1
                        G[n, i, f, e + 2] = t2
                        G[n, i, f, e + 3] = t3
                        e += 4
                    while e < n_e:
                        t0 = 0.0
                        for j in range(mp):
                            t0 += row[f * mp + j] * mono[e, j]
                        G[n, i, f, e] = t0
                        e += 1
