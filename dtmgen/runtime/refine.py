"""Extended precision for high-order operators: consistent rows and iterative refinement.

A row of the global system applies a PDE (or boundary) operator of order ``q`` to a local fit:
its weights are of size ``h^-q`` while what the row measures, ``L u``, is of size one. Weights
rounded to double precision, ``w (1 + delta)`` with ``|delta| ~ 2^-53`` times the local
condition number, stop reproducing the local basis exactly, and the row picks up an error of
``2^-53 h^-q |u|``: a round-off floor ``2^-53 N^q`` in the solution's relative error, whatever
the global solver does (a fourth-order beam at order 6 stops near 10^-5 % from about 120 nodes;
solving its rounded system exactly changes nothing, docs/methods.md, "Extended precision").

Here each fit row is corrected in extended precision (``numpy.longdouble``: 64-bit mantissa on
x86-64, a quadruple on aarch64) until it reproduces the node's basis at its neighbours' exact
offsets, ``w^T B_i = l`` (``l`` the row's functional on the free coefficients):
``w <- w + (l - w^T B_i) H_i``, with ``H_i`` the node's fit (``H_i B_i = I``), so the correction
itself may be computed in double. The corrected system is kept in extended precision and solved
by iterative refinement: the double LU (or Krylov solve) of its rounding is reused, and only the
residuals ``b - A x`` are formed in extended precision. The floor falls towards the ratio of the
two unit roundoffs (2^11 on x86-64; 400-1800 measured on the beam).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sps

from .varying import pattern_groups

#: The extended type: the widest float numpy has here.
EXTENDED = np.longdouble
#: Refinement steps of the global solve at most (each gains about ``-log10(eps cond)`` digits).
MAX_REFINEMENT = 8
#: The largest difference between a node's scaled offsets and its pattern's for which the first
#: order is exact to the extended roundoff (the second order is its square).
SHIFT_LIMIT = 2.0**-30


def available() -> bool:
    """Whether ``longdouble`` is wider than double on this machine (it is not on Windows or some ARM)."""
    return np.finfo(EXTENDED).eps < np.finfo(np.float64).eps


@dataclass(frozen=True)
class NeighbourMonomials:
    """The scaled monomials ``EXPONENTS`` of some nodes at their neighbours, at the exact offsets:
    in extended precision at one node of each neighbour pattern (``planes``), and to first order in
    each node's own difference from it (``shift``, of the order of the coordinates' rounding: the
    second order is below the extended roundoff), in double. So the monomials are computed once per
    pattern, and a node's moments are one extended product per pattern and a double one."""

    planes: np.ndarray  # (u, n_e, m) extended
    slopes: np.ndarray  # (u, dim, n_e, m) double: the planes' derivatives along each axis
    which: np.ndarray  # (n,) each node's row of planes
    shift: np.ndarray  # (n, m, dim) double: the node's exact offsets minus its pattern's

    def moments(self, w: np.ndarray) -> np.ndarray:
        """``sum_j w[n, j, f] mono_e(x_j - x_n)`` ``(n, F, n_e)`` in extended precision."""
        n, m, F = w.shape
        planes = self.planes
        out = np.empty((n, F, planes.shape[1]), dtype=planes.dtype)
        groups, rest = pattern_groups(self.which)
        for p, nodes in groups:
            out[nodes] = (w[nodes].transpose(0, 2, 1).reshape(-1, m) @ planes[p].T).reshape(len(nodes), F, -1)
        if rest.size:
            out[rest] = np.einsum("nmf,nem->nfe", w[rest], planes[self.which[rest]])
        # the first order in the shift, in double: sum_j w_jf sum_a shift_ja d_a mono_e
        tilted = w.astype(np.float64)[:, :, :, None] * self.shift[:, :, None, :]  # (n, m, F, dim)
        slopes = self.slopes.transpose(0, 3, 1, 2)  # (u, m, dim, n_e)
        first = np.empty(out.shape)
        for p, nodes in groups:
            part = tilted[nodes].transpose(0, 2, 1, 3).reshape(len(nodes) * F, -1)
            first[nodes] = (part @ slopes[p].reshape(-1, slopes.shape[-1])).reshape(len(nodes), F, -1)
        if rest.size:
            first[rest] = np.einsum("nmfa,nmae->nfe", tilted[rest], slopes[self.which[rest]])
        out += first
        return out


def monomials_at_neighbours(
    module, points: np.ndarray, index: np.ndarray, ids: np.ndarray, pattern: np.ndarray, h: float
) -> NeighbourMonomials:
    """:class:`NeighbourMonomials` of nodes ``ids`` (neighbours ``index[ids]``, neighbour
    patterns ``pattern[ids]``; offsets scaled by ``h``)."""
    exps = np.asarray(module.EXPONENTS)
    used, first, which = np.unique(pattern[ids], return_index=True, return_inverse=True)
    offsets = (points[index[ids]].astype(EXTENDED) - points[ids].astype(EXTENDED)[:, None, :]) / EXTENDED(h)
    base = offsets[first]  # (u, m, dim): one node of each pattern
    shift = (offsets - base[which.ravel()]).astype(np.float64)
    if np.abs(shift).max(initial=0.0) > SHIFT_LIMIT:  # nodes of one pattern agree to 2^-40 (local.py)
        raise RuntimeError(f"nodes sharing a neighbour pattern differ by {np.abs(shift).max():.3g} in their offsets")
    order = int(exps.max(initial=0))
    dim = offsets.shape[-1]
    tables = np.empty((dim, order + 1) + base.shape[:2], dtype=EXTENDED)  # offset**k, powers first
    tables[:, 0] = 1
    for k in range(1, order + 1):
        tables[:, k] = tables[:, k - 1] * np.moveaxis(base, -1, 0)
    planes = np.ones((len(exps),) + base.shape[:2], dtype=EXTENDED)
    slopes = np.empty((dim, len(exps)) + base.shape[:2])
    low = tables.astype(np.float64)
    for e, powers in enumerate(exps):
        for axis in range(dim):
            planes[e] *= tables[axis, powers[axis]]
            slope = powers[axis] * low[axis, max(powers[axis] - 1, 0)]
            for other in range(dim):
                if other != axis:
                    slope = slope * low[other, powers[other]]
            slopes[axis, e] = slope
    return NeighbourMonomials(
        np.ascontiguousarray(planes.transpose(1, 0, 2)),
        np.ascontiguousarray(slopes.transpose(2, 0, 1, 3)),
        which.ravel(),
        shift,
    )


def consistent_weights(
    weights: np.ndarray,
    on_free: np.ndarray,
    fit: Callable[[np.ndarray], np.ndarray],
    mono: NeighbourMonomials,
    reduction: np.ndarray,
) -> np.ndarray:
    """Row weights ``(n, m, F)`` corrected in extended precision to reproduce the reduced basis,
    ``w^T B = on_free`` with ``B[j, f, k] = sum_e mono_e(x_j) reduction[f, e, k]`` (``reduction``
    ``(F, n_e, n_free)`` or per node ``(n, F, n_e, n_free)``), by the fits in double: ``fit(d)``
    is ``d H_i`` ``(n, m, F)`` for per-node combinations ``d (n, n_free)`` of the free
    coefficients (:meth:`~dtmgen.runtime.local.LocalFits.row_weights`). The defect is formed
    through the moments ``sum_j w_jf mono_e(x_j)``. One correction suffices: what it leaves is the
    defect times ``I - H_i B``, the fit's own rounding (or a shared pattern's 2^-40), far below the
    extended roundoff."""
    n = len(weights)
    red = reduction.astype(EXTENDED)
    w = weights.astype(EXTENDED)
    moments = mono.moments(w)
    if red.ndim == 3:
        reproduced = moments.reshape(n, -1) @ red.reshape(-1, red.shape[-1])
    else:
        reproduced = np.einsum("nfe,nfek->nk", moments, red)
    w += fit((on_free.astype(EXTENDED) - reproduced).astype(np.float64))
    return w


def refine_solution(matrix: sps.csr_matrix, rhs: np.ndarray, linear):
    """Iterative refinement of ``linear`` (a :class:`~dtmgen.runtime.linear.LinearSolve` of the
    double rounding of ``matrix``, an extended-precision CSR matrix) with residuals in extended
    precision and corrections ``linear.resolve(r)`` by the same factors. Returns the refined solve:
    values in double, the residual and backward error of the extended system, and
    ``refinement_steps``. It stops when a correction no longer shrinks or falls below the
    extended unit roundoff."""
    from .linear import backward_error

    b = rhs.astype(EXTENDED)
    x = linear.values.astype(EXTENDED)
    eps = float(np.finfo(EXTENDED).eps)
    steps, last = 0, np.inf
    for _ in range(MAX_REFINEMENT):
        r = b - matrix @ x
        step = np.asarray(linear.resolve(r.astype(np.float64)), dtype=EXTENDED)
        size = float(np.abs(step).max(initial=0.0))
        if not np.isfinite(size) or size > 0.5 * last:
            break
        x += step
        steps += 1
        last = size
        if size <= 4 * eps * float(np.abs(x).max(initial=0.0)):
            break
    values = x.astype(np.float64)
    r = b - matrix @ x
    norm_b = max(float(np.linalg.norm(b.astype(np.float64))), np.finfo(float).tiny)
    residual = float(np.linalg.norm(r.astype(np.float64))) / norm_b
    return replace(
        linear,
        values=values,
        residual=residual,
        backward_error=backward_error(matrix, x, b, left=r),  # |b - A x|: the residual at hand
        refinement_steps=steps,
    )
