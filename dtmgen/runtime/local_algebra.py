"""Small batched dense algebra shared by the local fits: pseudo-inverses, inverses, condition
numbers and the refusal of a local system that cannot be solved reliably."""

from __future__ import annotations

import numpy as np

#: Local systems conditioned below this are inverted (or QR-solved) directly; the others through
#: the SVD, which drops zero singular values.
INVERSE_CONDITION = 1e10


class LocalSystemError(RuntimeError):
    """A local system that cannot be solved reliably; names the node and what to change.
    ``support_limited`` marks a fit refused for its conditioning, which a wider support may cure
    (the runtime then tries wider ones: :func:`dtmgen.runtime.support.wider_supports`)."""

    def __init__(self, message: str, *, support_limited: bool = False):
        super().__init__(message)
        self.support_limited = support_limited


#: The normal equations ``C = D^T D`` are solved by Cholesky only where the design's condition (the
#: 1-norm condition of its triangular factor, :func:`least_squares_pseudo_inverse`) is below this;
#: their operators carry a relative error of about ``u kappa^2`` (here at most 2e-12) against QR's
#: ``u kappa``, and the other nodes are solved by QR. Measured on the verification scenes
#: (docs/methods.md, "Local solves"): at 1e3 ssph order 6 on lshape moves in its third digit, at 1e2
#: 161 of 166 errors are QR's at their printed digits and the other five sit at the round-off floor.
NORMAL_CONDITION = 1e2


def least_squares_pseudo_inverse(design: np.ndarray, how: str = "normal") -> tuple[np.ndarray, np.ndarray]:
    """Batched least-squares pseudo-inverses of tall weighted designs ``D = sqrt(W) P`` ``(n, rows,
    k)`` and their condition numbers (the thesis's ``C Q = D F``, Eq. 3.9).

    The condition is the 1-norm condition ``||R||_1 ||R^-1||_1`` of the design's triangular factor
    ``R`` (``D = Q R``; ``R^T R = C``), from the inverse of ``R`` the pseudo-inverse needs anyway:
    within a factor ``k`` of the 2-norm condition ``kappa_2(D) = kappa_2(R)`` either way
    (``kappa_2 / k <= kappa_1 <= k kappa_2``). Where it reaches :data:`INVERSE_CONDITION` (or ``R``
    is rank-deficient) the SVD solves the node and the condition is its singular values' ratio.

    ``normal`` (default): ``R`` from the Cholesky factor of ``C``, ``pinv = R^-1 R^-T D^T``; the
    nodes whose condition reaches :data:`NORMAL_CONDITION`, or whose ``C`` Cholesky does not take,
    by ``qr``. ``qr``: Householder QR, ``pinv = R^-1 Q^T``. ``svd``: the SVD throughout (zero
    singular values dropped).
    """
    n, rows, k = design.shape
    if how == "svd" or rows < k or n == 0:
        return _svd_pseudo_inverse(design)
    if how == "qr":
        return _qr_pseudo_inverse(design)
    transposed = design.transpose(0, 2, 1)
    lower, factored = batched_cholesky(transposed @ design)
    upper = np.ascontiguousarray(lower.transpose(0, 2, 1))
    upper[~factored] = np.eye(k)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # the nodes not factored take QR
        upper_inverse = triangular_inverse(upper)  # R^-1
        condition = np.where(factored, norm1(upper) * norm1(upper_inverse), np.inf)
        pinv = (upper_inverse @ upper_inverse.transpose(0, 2, 1)) @ transposed  # C^-1 D^T
    fallback = ~(condition < NORMAL_CONDITION)
    if fallback.any():
        pinv[fallback], condition[fallback] = _qr_pseudo_inverse(design[fallback])
    return pinv, condition


def batched_cholesky(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower Cholesky factors of a stack of symmetric matrices and which of them were factored
    (numerically positive definite): numpy's batched Cholesky refuses the whole stack for one
    matrix, so a refused stack is halved until the refused matrices stand alone (zero factors)."""
    try:
        return np.linalg.cholesky(normal), np.ones(len(normal), dtype=bool)
    except np.linalg.LinAlgError:
        if len(normal) == 1:
            return np.zeros_like(normal), np.zeros(1, dtype=bool)
    half = len(normal) // 2
    (first, ok_first), (second, ok_second) = batched_cholesky(normal[:half]), batched_cholesky(normal[half:])
    return np.concatenate([first, second]), np.concatenate([ok_first, ok_second])


def _qr_pseudo_inverse(design: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``R^-1 Q^T`` by Householder QR with the 1-norm condition of ``R``; rank-deficient ``R`` or
    conditions past :data:`INVERSE_CONDITION` by the SVD (:func:`least_squares_pseudo_inverse`)."""
    q, r = np.linalg.qr(design)
    diagonal = np.abs(np.diagonal(r, axis1=1, axis2=2))
    good = diagonal.min(axis=1) > 1e-14 * np.maximum(diagonal.max(axis=1), 1e-300)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # the nodes not good take the SVD
        inverse = triangular_inverse(r)
        condition = np.where(good, norm1(r) * norm1(inverse), np.inf)
        pinv = inverse @ q.transpose(0, 2, 1)
    fallback = ~(condition < INVERSE_CONDITION)
    if fallback.any():
        pinv[fallback], condition[fallback] = _svd_pseudo_inverse(design[fallback])
    return pinv, condition


def _svd_pseudo_inverse(design: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The SVD pseudo-inverses (zero singular values dropped) and the singular values' ratios."""
    u, s, vt = np.linalg.svd(design, full_matrices=False)
    pinv = (vt.transpose(0, 2, 1) * _inverse_singular(s, 1e-300)[:, None, :]) @ u.transpose(0, 2, 1)
    return pinv, _ratio(s)


def _inverse_singular(s: np.ndarray, rcond: float = 1e-15) -> np.ndarray:
    """Reciprocal singular values for a pseudo-inverse, zero below ``rcond`` times the largest
    (numpy's ``pinv`` cut-off)."""
    keep = s > rcond * s[:, :1]
    return np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)


def _ratio(s: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        cond = s[:, 0] / s[:, -1]
    return np.where(np.isfinite(cond), cond, np.inf)


def _check(condition: np.ndarray, points, counts, limit: float, method: str, required=None, labels=None) -> None:
    if required is not None and not required.any():
        return
    masked = np.where(np.isfinite(condition), condition, np.inf)
    if required is not None:
        masked = np.where(required, masked, -1.0)
    worst = int(np.argmax(masked))
    if not np.isfinite(condition[worst]) or condition[worst] > limit:
        label = worst if labels is None else int(labels[worst])
        # a rank-deficient fit (infinite condition, or past what double precision resolves) is not
        # rescued by another factorisation; a merely ill-conditioned one may be, by the SVD
        # the condition number is the local system's, whichever factorisation solves it (QR or SVD):
        # what lowers it is a support that takes more neighbours in, or fewer unknowns
        singular = not condition[worst] < 1e15
        raise LocalSystemError(
            f"{method}: the local system of node {label} at {points[worst].tolist()} "
            f"({counts[worst]} neighbours) has condition number {condition[worst]:.3g} "
            f"(limit {limit:.0e}{'; it is rank-deficient' if singular else ''}); increase the h factor or rho (or d) "
            "so more neighbours enter, or lower the order or terms",
            support_limited=True,
        )


#: Elements of the largest temporary array a batch of distinct patterns may have (2 MiB of doubles):
#: the fits of the patterns run in batches of that size, each writing its operators into the one
#: output array, so the temporaries (basis values, weighted designs, QR factors, pseudo-inverses)
#: stay a few times 2 MiB instead of several times the operators themselves (poisson3d at 729 nodes,
#: dtm4 order 6: 1.1 GiB of temporaries for 139 MiB of operators). Each pattern's algebra is its
#: own (batched LAPACK and matmul act on each matrix alone), so the results do not depend on it.
#: Against 8 MiB, scattered nodes' fits took 0.83-0.87 of the time warm (lshape's front at 26 851
#: and 106 661 nodes, dtm3, dtm4 by QR and by the normal equations, ssph order 6) and block_cavity's
#: first fits in a process touch half the fresh pages.
PATTERN_BATCH_ELEMENTS = 1 << 18


def pattern_batches(count: int, per_pattern: int) -> list[slice]:
    """Consecutive slices of ``count`` patterns whose temporaries of ``per_pattern`` elements each
    stay within :data:`PATTERN_BATCH_ELEMENTS` (at least one pattern a batch)."""
    size = max(1, PATTERN_BATCH_ELEMENTS // max(1, per_pattern))
    return [slice(lo, min(count, lo + size)) for lo in range(0, count, size)]


def triangular_inverse(r: np.ndarray) -> np.ndarray:
    """Inverses of upper triangular matrices ``(n, m, m)`` by back substitution, one row at a time
    for all of them (the nodes last in the work arrays): a third of the time of their LU inverses."""
    m = r.shape[-1]
    a = np.ascontiguousarray(np.moveaxis(r, 0, -1))  # (m, m, n)
    x = np.zeros_like(a)
    pivot = 1.0 / np.diagonal(a, axis1=0, axis2=1).T  # (m, n)
    for i in range(m - 1, -1, -1):
        x[i, i] = pivot[i]
        if i + 1 < m:
            x[i, i + 1 :] = np.einsum("ln,ljn->jn", a[i, i + 1 :], x[i + 1 :, i + 1 :]) * -pivot[i]
    return np.moveaxis(x, -1, 0)


def inverse_with_condition(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched inverses (LU) with their 1-norm conditions; where the LU fails or the condition
    passes :data:`INVERSE_CONDITION`, the SVD pseudo-inverse (zero singular values dropped) and
    the singular values' ratio, as :func:`~dtmgen.runtime.methods.moments.solve_moments` does."""
    out = np.empty_like(A)
    condition = np.full(len(A), np.inf)
    try:
        out[:] = np.linalg.inv(A)
        condition = norm1(A) * norm1(out)
    except np.linalg.LinAlgError:  # an exactly singular matrix somewhere in the batch
        pass
    bad = ~(condition < INVERSE_CONDITION)
    if bad.any():
        u, sv, vt = np.linalg.svd(A[bad])
        out[bad] = (vt.transpose(0, 2, 1) * _inverse_singular(sv)[:, None, :]) @ u.transpose(0, 2, 1)
        condition[bad] = _ratio(sv)
    return out, condition


def norm1(a: np.ndarray) -> np.ndarray:
    """The 1-norm (largest column sum of magnitudes) of each matrix of a stack ``(n, rows, cols)``."""
    return np.abs(a).sum(axis=1).max(axis=1)
