"""The weighted least-squares fit of distinct neighbour patterns by the normal equations, compiled
(``local_solve="compiled"``, the optional dependency numba: ``pip install 'dtmgen[fast]'``).

The same fit as ``local_solve="normal"``
(:func:`~dtmgen.runtime.local_algebra.least_squares_pseudo_inverse`, the thesis's ``C Q = D F``, Eq.
3.9), compiled loops over groups of :data:`GROUP` patterns side by side instead of batched numpy
passes over every pattern: from the pattern's scaled offsets, its kernel weights ``W`` (evaluated by
the kernel's numpy code first) and the basis ``P = M R`` (the monomials at the offsets times the
module's reduction, Eq. 5.12; SSPH's is the identity), the weighted design ``D = sqrt(W) P``, the
normal matrix ``C = D^T D``, its Cholesky factor ``C = R^T R``, ``R^-1`` by substitution, the 1-norm
condition ``||R||_1 ||R^-1||_1`` and the operator rows ``H = R^-1 R^-T D^T sqrt(W)`` written
directly into the output array, with the known part: on shared patterns their ``G = sum_j H_j M_j``,
where every node is its own pattern (scattered nodes) the node's offset ``o = -H kappa`` from its
known coefficients at its neighbours, ``kappa_j = M_j K s_n``, one product a neighbour instead of
``G``'s ``n_e``. A pattern whose ``C`` the Cholesky does not take, or whose condition reaches
:data:`~dtmgen.runtime.local_algebra.NORMAL_CONDITION`, is solved again by the numpy QR path, as
``normal`` does. numba is imported the first time this fit runs, never by ``import dtmgen``; the
compiled kernel is cached on disk (numba's ``cache=True``, beside this file's ``__pycache__``).
"""

from __future__ import annotations

import importlib.util
import types
from dataclasses import replace

import numpy as np

from ...options import OptionError
from ..local_algebra import NORMAL_CONDITION, pattern_batches
from .base import PatternBlock, kernel_rows, known_offset

#: The kernel's loops over a pattern's neighbours run over a multiple of this many (the padding's
#: weights zero): whole AVX-512 registers. Eight, not 32: a support of 55 neighbours then takes 56
#: slots, not 64, and the kernel 0.88x the time (benchmarks/perf/perf_scattered.py's setting).
LANES = 8

#: Patterns whose small factorisations (Cholesky, ``R^-1``, conditions, ``C^-1``: a few hundred
#: dependent divisions, square roots and short sums each) the kernel interleaves, each loop over
#: the group's patterns side by side.
GROUP = 8

#: What a user runs to get the compiled fit.
INSTALL = "pip install numba (or pip install 'dtmgen[fast]')"

_compiled = None
_variants: dict = {}  # the kernels compiled with another GROUP (compiled_kernel(group))


def available() -> bool:
    """Whether numba can be imported (looked up without importing it)."""
    return importlib.util.find_spec("numba") is not None


def compiled_kernel(group: int = GROUP):
    """The compiled per-pattern kernel (:func:`_fit_patterns` through ``numba.njit``), compiled or
    loaded from numba's disk cache the first time; :class:`~dtmgen.options.OptionError` naming the
    install where numba is missing. ``group``: the patterns it fits side by side; another than
    :data:`GROUP` (1: one pattern at a time, for comparisons) is compiled the first time a process
    asks for it, not cached on disk, and kept for the process."""
    global _compiled
    if group == GROUP and _compiled is not None:
        return _compiled
    if group in _variants:
        return _variants[group]
    try:
        import numba
    except ImportError as error:
        raise OptionError(f"local_solve 'compiled' needs numba, which is not installed: {INSTALL}") from error
    jit = numba.njit(cache=group == GROUP, nogil=True, parallel=False, fastmath={"reassoc", "contract"})
    if group != GROUP:  # the same code with its GROUP global replaced (numba freezes globals when compiling)
        scope = {**_fit_patterns.__globals__, "GROUP": int(group)}
        _variants[group] = jit(types.FunctionType(_fit_patterns.__code__, scope, _fit_patterns.__name__))
        return _variants[group]
    _compiled = jit(_fit_patterns)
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
    unwritten operators (the caller solves both again).

    Patterns go in groups of :data:`GROUP`, side by side: the group's weights, powers, monomials,
    known part and weighted design each by one loop over all its patterns' neighbours (the slots
    ``lane m' + j`` of pattern ``lane``, neighbour ``j``: long vector loops, not a short one per pattern),
    then each pattern's ``C`` over its own slots, the group's small factorisations (Cholesky,
    ``R^-1``, conditions, ``C^-1``: divisions, square roots and short sums that one pattern alone
    runs in sequence) interleaved over its patterns, then each pattern's operator rows."""
    b, m, dim = off.shape
    fields, n_e, k = reduction.shape
    mp = -(-m // LANES) * LANES  # neighbours padded with zero weights: whole vector loops, no scalar remainders
    rows = mp * fields
    slots = GROUP * mp
    order = 0
    for e in range(n_e):
        for a in range(dim):
            order = max(order, exponents[e, a])
    n_s = known_matrix.shape[2]
    powers3 = np.zeros((dim, max(order, 1) + 1, GROUP, mp))  # the first power is written at every order
    powers = powers3.reshape((dim, max(order, 1) + 1, slots))  # the same by slot
    for a in range(dim):
        for s in range(slots):
            powers[a, 0, s] = 1.0
    # the group's arrays by pattern and neighbour (name3[..., lane, j]) and the same by slot (name[..., lane m' + j])
    mono3 = np.empty((n_e, GROUP, mp))
    root3 = np.zeros((GROUP, mp))
    design3 = np.empty((k * fields, GROUP, mp))  # D^T: row (c, f) the basis column c of field f
    kappa3 = np.zeros((fields, GROUP, mp))
    mono = mono3.reshape((n_e, slots))
    root = root3.reshape(slots)
    design = design3.reshape((k * fields, slots))
    coefficient = np.zeros((fields, n_e, GROUP))  # the known part's coefficients K s_n
    scale = np.ones((GROUP, k))
    lower = np.zeros((k, k, GROUP))  # C, then its Cholesky factor L = R^T; the group's patterns last
    inverse = np.zeros((k, k, GROUP))  # L^-1 = R^-T
    normal_inverse = np.empty((k, k, GROUP))  # C^-1 = R^-1 R^-T
    factored = np.ones(GROUP, dtype=np.bool_)
    cond = np.empty(GROUP)
    norm_r = np.empty(GROUP)
    norm_inverse = np.empty(GROUP)
    acc = np.empty(GROUP)
    ni = np.empty((k, k))  # one pattern's C^-1
    own = np.empty((k * fields, mp))  # and its design, weights and known part
    own_root = np.empty(mp)
    own_kappa = np.empty(rows)
    row = np.empty(rows)
    for g in range(0, b, GROUP):
        lanes = min(GROUP, b - g)
        for lane in range(GROUP):  # a short last group repeats its last pattern
            n = g + min(lane, lanes - 1)
            for j in range(m):
                w = weight[n, j]
                root3[lane, j] = np.sqrt(w * (w > 0.0))  # no weight where w <= 0; a NaN weight reaches QR
            for a in range(dim):
                for j in range(m):
                    powers3[a, 1, lane, j] = off[n, j, a]
            for c in range(k):
                scale[lane, c] = columns[n, c] if scaled else 1.0
            if known == 2:
                for f in range(fields):
                    for e in range(n_e):
                        t0 = 0.0
                        for q in range(n_s):
                            t0 += known_matrix[f, e, q] * sources[n, q]
                        coefficient[f, e, lane] = t0
        for a in range(dim):
            for p in range(2, order + 1):
                for s in range(slots):
                    powers[a, p, s] = powers[a, p - 1, s] * powers[a, 1, s]
        for e in range(n_e):
            p0 = exponents[e, 0]
            for s in range(slots):
                mono[e, s] = powers[0, p0, s]
            for a in range(1, dim):
                p = exponents[e, a]
                if p > 0:
                    for s in range(slots):
                        mono[e, s] *= powers[a, p, s]
        if known == 2:  # the known part at the neighbours, kappa_(f, j) = sum_e M_j,e (K s_n)_(f, e)
            for f in range(fields):
                for lane in range(GROUP):
                    for j in range(mp):
                        kappa3[f, lane, j] = 0.0
                for e in range(n_e):
                    for lane in range(GROUP):
                        t0 = coefficient[f, e, lane]
                        if t0 != 0.0:
                            for j in range(mp):
                                kappa3[f, lane, j] += t0 * mono3[e, lane, j]
        # the weighted design D = sqrt(W) M R (columns scaled), transposed
        for c in range(k):
            for f in range(fields):
                d = c * fields + f
                for s in range(slots):
                    design[d, s] = 0.0
                for e in range(n_e):
                    r = reduction[f, e, c]
                    if r != 0.0:
                        for s in range(slots):
                            design[d, s] += r * mono[e, s]
                if scaled:
                    for lane in range(GROUP):
                        t0 = scale[lane, c]
                        for j in range(mp):
                            design3[d, lane, j] *= root3[lane, j] * t0
                else:
                    for s in range(slots):
                        design[d, s] *= root[s]
        # each pattern's C = D^T D (lower half), four entries a pass over row i (its loads shared)
        for lane in range(lanes):
            for i in range(k):
                c = 0
                while c + 4 <= i + 1:
                    t0 = 0.0
                    t1 = 0.0
                    t2 = 0.0
                    t3 = 0.0
                    for f in range(fields):
                        di = i * fields + f
                        d0 = c * fields + f
                        d1 = d0 + fields
                        d2 = d1 + fields
                        d3 = d2 + fields
                        for j in range(mp):
                            v = design3[di, lane, j]
                            t0 += v * design3[d0, lane, j]
                            t1 += v * design3[d1, lane, j]
                            t2 += v * design3[d2, lane, j]
                            t3 += v * design3[d3, lane, j]
                    lower[i, c, lane] = t0
                    lower[i, c + 1, lane] = t1
                    lower[i, c + 2, lane] = t2
                    lower[i, c + 3, lane] = t3
                    c += 4
                while c <= i:
                    t0 = 0.0
                    for f in range(fields):
                        di = i * fields + f
                        d0 = c * fields + f
                        for j in range(mp):
                            t0 += design3[di, lane, j] * design3[d0, lane, j]
                    lower[i, c, lane] = t0
                    c += 1
        # the group's Cholesky factors side by side; a pattern not positive definite is marked
        # (its square roots then taken of 1, its factor unused)
        for lane in range(GROUP):
            factored[lane] = lane < lanes
        for i in range(k):
            for c in range(i + 1):
                for lane in range(GROUP):
                    acc[lane] = lower[i, c, lane]
                for q in range(c):
                    for lane in range(GROUP):
                        acc[lane] -= lower[i, q, lane] * lower[c, q, lane]
                if i == c:
                    for lane in range(GROUP):
                        v = acc[lane]
                        if not v > 0.0:
                            factored[lane] = False
                            v = 1.0
                        lower[i, i, lane] = np.sqrt(v)
                else:
                    for lane in range(GROUP):
                        lower[i, c, lane] = acc[lane] / lower[c, c, lane]
        # L^-1 by forward substitution; ||R||_1 and ||R^-1||_1 are the largest row sums of L and L^-1
        for i in range(k):
            for lane in range(GROUP):
                inverse[i, i, lane] = 1.0 / lower[i, i, lane]
            for c in range(i):
                for lane in range(GROUP):
                    acc[lane] = 0.0
                for q in range(c, i):
                    for lane in range(GROUP):
                        acc[lane] += lower[i, q, lane] * inverse[q, c, lane]
                for lane in range(GROUP):
                    inverse[i, c, lane] = -acc[lane] * inverse[i, i, lane]
        for lane in range(GROUP):
            norm_r[lane] = 0.0
            norm_inverse[lane] = 0.0
        for i in range(k):
            for lane in range(GROUP):
                t0 = 0.0
                t1 = 0.0
                for c in range(i + 1):
                    t0 += abs(lower[i, c, lane])
                    t1 += abs(inverse[i, c, lane])
                norm_r[lane] = max(norm_r[lane], t0)
                norm_inverse[lane] = max(norm_inverse[lane], t1)
        written = False
        for lane in range(GROUP):
            cond[lane] = norm_r[lane] * norm_inverse[lane] if factored[lane] else np.inf
            written = written or cond[lane] < limit
        for lane in range(lanes):
            condition[g + lane] = cond[lane]
        if not written:
            continue
        # C^-1 = L^-T L^-1
        for i in range(k):
            for c in range(i + 1):
                for lane in range(GROUP):
                    acc[lane] = 0.0
                for q in range(i, k):
                    for lane in range(GROUP):
                        acc[lane] += inverse[q, i, lane] * inverse[q, c, lane]
                for lane in range(GROUP):
                    normal_inverse[i, c, lane] = acc[lane]
                    normal_inverse[c, i, lane] = acc[lane]
        for lane in range(lanes):
            if not cond[lane] < limit:
                continue
            n = g + lane
            for i in range(k):
                for c in range(k):
                    ni[i, c] = normal_inverse[i, c, lane]
            for d in range(k * fields):  # this pattern's design, contiguous (read k^2 / 4 times below)
                for j in range(mp):
                    own[d, j] = design3[d, lane, j]
            for j in range(mp):
                own_root[j] = root3[lane, j]
            if known == 2:
                for f in range(fields):
                    for j in range(mp):
                        own_kappa[f * mp + j] = kappa3[f, lane, j]
            # H = C^-1 D^T, its rows scaled back by the columns and by sqrt(W): the operators. A first pass
            # over the row takes the first k mod 4 terms (or four), each further pass four (the row loaded
            # and stored a quarter as often), a last one scales the row and writes it out
            first = k % 4 if k % 4 else 4
            for i in range(k):
                for f in range(fields):
                    if first == 1:
                        t0 = ni[i, 0]
                        for j in range(mp):
                            row[f * mp + j] = t0 * own[f, j]
                    elif first == 2:
                        t0 = ni[i, 0]
                        t1 = ni[i, 1]
                        for j in range(mp):
                            row[f * mp + j] = t0 * own[f, j] + t1 * own[fields + f, j]
                    elif first == 3:
                        t0 = ni[i, 0]
                        t1 = ni[i, 1]
                        t2 = ni[i, 2]
                        for j in range(mp):
                            row[f * mp + j] = t0 * own[f, j] + t1 * own[fields + f, j] + t2 * own[2 * fields + f, j]
                    else:
                        t0 = ni[i, 0]
                        t1 = ni[i, 1]
                        t2 = ni[i, 2]
                        t3 = ni[i, 3]
                        for j in range(mp):
                            row[f * mp + j] = (
                                t0 * own[f, j]
                                + t1 * own[fields + f, j]
                                + t2 * own[2 * fields + f, j]
                                + t3 * own[3 * fields + f, j]
                            )
                    c = first
                    while c < k:
                        t0 = ni[i, c]
                        t1 = ni[i, c + 1]
                        t2 = ni[i, c + 2]
                        t3 = ni[i, c + 3]
                        d0 = c * fields + f
                        d1 = d0 + fields
                        d2 = d1 + fields
                        d3 = d2 + fields
                        for j in range(mp):
                            row[f * mp + j] += t0 * own[d0, j] + t1 * own[d1, j] + t2 * own[d2, j] + t3 * own[d3, j]
                        c += 4
                t0 = scale[lane, i]
                if known == 2:  # the node's offset o_k = -sum_(j, f) H[k, j, f] kappa_(f, j), beside the write
                    t1 = 0.0
                    for f in range(fields):
                        for j in range(m):
                            v = row[f * mp + j] * (t0 * own_root[j])
                            out[n, i, j, f] = v
                            t1 += v * own_kappa[f * mp + j]
                    offset[n, i] = -t1
                    continue
                for f in range(fields):
                    for j in range(mp):
                        row[f * mp + j] *= t0 * own_root[j]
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
                                t0 += v * mono3[e, lane, j]
                                t1 += v * mono3[e + 1, lane, j]
                                t2 += v * mono3[e + 2, lane, j]
                                t3 += v * mono3[e + 3, lane, j]
                            G[n, i, f, e] = t0
                            G[n, i, f, e + 1] = t1
                            G[n, i, f, e + 2] = t2
                            G[n, i, f, e + 3] = t3
                            e += 4
                        while e < n_e:
                            t0 = 0.0
                            for j in range(mp):
                                t0 += row[f * mp + j] * mono3[e, lane, j]
                            G[n, i, f, e] = t0
                            e += 1
