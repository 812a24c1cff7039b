"""The global linear solve: sparse LU for moderate sizes, preconditioned Krylov beyond.

``auto`` picks the direct solver up to :data:`DIRECT_LIMIT` unknowns and GMRES preconditioned
by algebraic multigrid (pyamg's smoothed aggregation, built for these non-symmetric but
M-matrix-like systems) above; ``gmres`` and ``bicgstab`` use an incomplete LU instead. A Krylov
solve that does not reach its tolerance raises :class:`SolveError`; it never returns an iterate
silently.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla

SOLVERS = ("auto", "direct", "gmres", "bicgstab", "amg")
DIRECT_LIMIT = 50_000


class SolveError(RuntimeError):
    """The global system could not be solved to a trustworthy answer."""


@dataclass(frozen=True)
class LinearSolve:
    values: np.ndarray
    solver: str
    iterations: int | None
    residual: float  # relative, ||A x - b|| / ||b||
    condition: float | None  # 1-norm estimate (direct solver only)


def solve_linear(
    matrix: sps.csr_matrix,
    rhs: np.ndarray,
    solver: str = "auto",
    tol: float = 1e-10,
    maxiter: int = 2000,
    condition_limit: float = 1e14,
) -> LinearSolve:
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; choose one of {list(SOLVERS)}")
    n = matrix.shape[0]
    if solver == "auto":
        solver = "direct" if n <= DIRECT_LIMIT else "amg"
    if solver == "direct":
        values, condition = _direct(matrix, rhs, condition_limit)
        return LinearSolve(values, "direct", None, _residual(matrix, values, rhs), condition)
    if solver == "amg":
        import pyamg

        ml = pyamg.smoothed_aggregation_solver(matrix.tocsr(), symmetry="nonsymmetric", max_coarse=500)
        preconditioner = ml.aspreconditioner(cycle="V")
        method = spla.gmres
    else:
        ilu = spla.spilu(matrix.tocsc(), drop_tol=1e-6, fill_factor=15)
        preconditioner = spla.LinearOperator(matrix.shape, ilu.solve)
        method = spla.gmres if solver == "gmres" else spla.bicgstab
    count = [0]

    def callback(_):
        count[0] += 1

    kwargs = {"restart": 60, "callback_type": "pr_norm"} if method is spla.gmres else {}
    values, info = method(
        matrix, rhs, M=preconditioner, rtol=tol, atol=0.0, maxiter=maxiter, callback=callback, **kwargs
    )
    residual = _residual(matrix, values, rhs)
    if info != 0 or not np.all(np.isfinite(values)) or residual > 100 * tol:
        raise SolveError(
            f"{solver} did not converge: relative residual {residual:.3g} after {count[0]} iterations "
            f"(tolerance {tol:g}); use --solver direct (if it fits in memory) or a better-conditioned "
            "configuration (a smaller h factor, a larger rho)"
        )
    return LinearSolve(values, solver, count[0], residual, None)


def _residual(matrix, values, rhs) -> float:
    scale = max(np.linalg.norm(rhs), np.finfo(float).tiny)
    return float(np.linalg.norm(matrix @ values - rhs) / scale)


def _direct(matrix, rhs, limit: float) -> tuple[np.ndarray, float]:
    """Sparse LU solve with a 1-norm condition estimate (Hager/Higham, a few extra solves).

    The column ordering is minimum degree on ``A^T + A``: the stencils are structurally near
    symmetric, and this ordering factors 2-4x faster than SuperLU's default COLAMD here (629 to
    5 x 10^4 unknowns, benchmarks/lu_ordering.py) with lower residuals."""
    try:
        lu = spla.splu(matrix.tocsc(), permc_spec="MMD_AT_PLUS_A")
    except RuntimeError as exc:  # exactly singular
        raise SolveError(
            f"the global system is singular ({exc}); the boundary conditions do not determine the "
            "solution (a Neumann condition on every part leaves a constant free)"
        ) from None
    values = lu.solve(rhs)
    n = matrix.shape[0]
    inverse = spla.LinearOperator((n, n), matvec=lu.solve, rmatvec=lambda v: lu.solve(v, trans="T"))
    condition = float(spla.norm(matrix, 1) * spla.onenormest(inverse))
    if not np.all(np.isfinite(values)) or not np.isfinite(condition) or condition > limit:
        raise SolveError(
            f"the global system is singular to working precision (condition estimate {condition:.3g}); "
            "the boundary conditions do not determine the solution (a Neumann condition on every part "
            "leaves a constant free) or the local fits are degenerate"
        )
    return values, condition
