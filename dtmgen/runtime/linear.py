"""The global linear solve: sparse LU for moderate sizes, preconditioned Krylov beyond.

``auto`` picks the direct solver up to :data:`DIRECT_LIMIT` unknowns; above, for one field,
GMRES preconditioned by algebraic multigrid (``amg``), and for systems of fields (the plate)
GMRES with an incomplete LU (``gmres``), on which both AMG flavours stall (measured in
benchmarks/perf/krylov_solvers.py). ``amg`` takes pyamg's classical Ruge-Stueben AMG for one field of
the ``dtm`` family (a node's value against its own fit: M-matrix-like rows) and smoothed
aggregation otherwise: SSPH's collocated PDE rows on scattered nodes defeat classical AMG
(:data:`RUGE_STUBEN_OPTIONS`), and systems of fields are not scalar problems. A Krylov solve
that does not reach its tolerance within ``maxiter`` iterations raises :class:`SolveError`; it
never returns an iterate silently.

``direct`` is LAPACK's banded LU (``gbtrf``, partial pivoting) in reverse Cuthill-McKee order (or
a tensor grid's own band order, ``band_order``) while the band is small and dense enough
(:data:`BAND_LIMIT_BYTES`, :data:`BAND_MIN_DENSITY`), and SuperLU otherwise; ``banded`` and
``superlu`` force one of them. Both report LAPACK-style 1-norm condition estimates.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla
from scipy.linalg import lapack
from scipy.sparse.csgraph import reverse_cuthill_mckee

from ..options import SOLVERS  # noqa: F401  (re-exported: one list of the solvers for every front door)
from .condition import inverse_norm_1
from .threads import all_blas_threads

DIRECT_LIMIT = 50_000
#: Below :data:`DIRECT_LIMIT`, ``auto`` solves one field by AMG-GMRES instead of a direct LU where
#: that is the cheaper, by a cost model of both measured on the runtime's own matrices
#: (``benchmarks/run.py direct_solvers --set study=auto``: 2D and 3D grids, jittered nodes, DTM
#: and SSPH rows, orders 2-8, 10^3 to 4.5 x 10^4 unknowns). The banded LU costs its multiply-adds
#: (``n kl (kl + ku)``, :attr:`BandWidths.work`, about 5e-11 s each on this machine), which grow
#: as the band squared: in 2D the band is a row of nodes, on a 3D grid a plane of them (27 000 nodes
#: at order 4: 11.6 s banded, 0.15 s AMG). AMG-GMRES costs a fixed part (about 8 ms) and its
#: entries times its iterations (about 55 ns an entry for the ``dtm`` family's rows, 150 ns for
#: SSPH's, whose smoothed aggregation takes more iterations). ``auto`` takes AMG where the LU's work
#: exceeds ``KRYLOV_WORK_PER_ENTRY[family]`` per stored entry plus :data:`KRYLOV_FIXED_WORK`: that
#: model's break-even times 1.5 per entry and 2 for the fixed part (variable coefficients' rows,
#: diffusion2d at 5 929 unknowns, take AMG 0.87-0.93 times the LU's speed at 1.5), so that near it
#: the LU, which also gives a condition estimate, stays. Measured on 2 cores; where more cores
#: speed the banded LU's BLAS the break-even moves up.
KRYLOV_WORK_PER_ENTRY = {"dtm": 1500.0, "ssph": 4500.0}
KRYLOV_FIXED_WORK = 3.5e8
#: The equations' highest derivative for which ``auto`` weighs AMG against the LU: AMG's hierarchy
#: does not serve fourth-order rows (biharmonic2d at 4 481 nodes: a residual of 6e-10 after 230
#: iterations), which keep the LU below :data:`DIRECT_LIMIT`; unknown orders keep it as well.
KRYLOV_ORDERS = (1, 2)
#: ... and solves to this relative residual, not the Krylov default's 1e-10: values within rounding
#: of the direct solve's (relative differences 5e-15 to 4e-14 at 3 x 10^3 to 2 x 10^4 unknowns,
#: orders 2-8; at 1e-10 they differed by up to 9e-11, an L2 error of 8.8e-9 % where the LU gives
#: 9.8e-13 % at order 8), for four or five more iterations than 1e-10 takes.
AUTO_KRYLOV_TOLERANCE = 1e-13
#: Up to this many unknowns ``auto`` falls back to SuperLU where its Krylov solve does not converge
#: (DTM-III at order 4 on 10^5 scattered nodes: AMG-GMRES leaves a residual of 0.06 after 600
#: iterations; SuperLU solves it in 14 s, in memory: ``dtmgen solve diffusion2d --method dtm3
#: --order 4 --spacing 0.0031746 --jitter 0.2 --no-estimate``).
FALLBACK_LIMIT = 200_000
#: The direct solver factors with LAPACK's banded LU while the band (``(2 kl + ku + 1) n``
#: doubles, in the grid's band order or RCM's) fits in this many bytes and the matrix fills at
#: least :data:`BAND_MIN_DENSITY` of it; otherwise with SuperLU (symmetric mode). With its condition
#: estimate on plain solves (:mod:`~dtmgen.runtime.condition`; LAPACK's `dgbcon` costs up to 1.9
#: times the factorisation), the banded LU is faster on every system measured up to 2 GiB
#: (``benchmarks/perf/direct_solvers.py, study pick``, both on the same matrices in one process, two runs):
#: one-hop stencils 1.6-7.7x (2D grids at 4-4.9 x 10^4 unknowns, 335-500 MiB, 1.95-3.2x;
#: jittered 2D at 4 x 10^4, 729 MiB, 1.6x; 3D at 1.6-2.7 x 10^4, 456-1132 MiB, 4.2-7.7x) and
#: wide ones 4.4-113x (SSPH at rho 6; DTM-II's two-hop rows: on jittered nodes at 2.3 x 10^4
#: unknowns, 604 MiB, 1.4-2.4 s against 159-160 s). So the limit is a memory bound, the forced
#: one. A random sparse matrix has a band of its whole size and under 0.1 % of it filled: SuperLU.
BAND_LIMIT_BYTES = 2 * 2**30
BAND_MIN_DENSITY = 0.015
#: Classical AMG for the ``dtm`` family: direct interpolation (a cheaper setup) and one
#: Gauss-Seidel sweep before (forward) and one after (backward) each coarse correction instead of
#: pyamg's symmetric sweeps (half the smoothing per cycle), for a few more GMRES iterations:
#: 1.2-1.6x faster global solves at 10^6 nodes in 2D, 2.2-2.6x in 3D, equal on jittered nodes.
#: SSPH's matrices go to smoothed aggregation: on quasi-random nodes classical AMG (either
#: options) does not converge for them, smoothed aggregation does in 43-51 iterations; on regular
#: grids it is 1.2-1.8x slower there. benchmarks/perf/krylov_solvers.py.
RUGE_STUBEN_OPTIONS = {
    "interpolation": "direct",
    "presmoother": ("gauss_seidel", {"sweep": "forward"}),
    "postsmoother": ("gauss_seidel", {"sweep": "backward"}),
}
FAMILIES = ("dtm", "ssph")
#: SuperLU's symmetric mode, the companion of its ``MMD_AT_PLUS_A`` ordering: the elimination tree
#: comes from ``A + A^T`` too, not ``A^T A`` (partial pivoting unchanged: the default threshold).
#: Same fill and residuals; on jittered nodes 1.9-2.0x faster at 1.5 x 10^4 unknowns and 11x at
#: 4 x 10^4 (1.9 s against 22 s), 0.82-1.17x on regular grids (benchmarks/perf/direct_solvers.py, study superlu-mode).
SUPERLU_OPTIONS = {"SymmetricMode": True}
#: ``--solver banded`` skips the density rule but not this memory bound.
FORCED_BAND_LIMIT_BYTES = BAND_LIMIT_BYTES
#: The banded form's index type: every flat place of a band within the bound fits it.
_PLACE_DTYPE = np.int32 if FORCED_BAND_LIMIT_BYTES // 8 < 2**31 else np.int64
#: A banded LU of more multiply-adds (``n kl (kl + ku)``) than this runs on all BLAS threads the
#: machine has idle (:func:`~dtmgen.runtime.threads.idle_threads`: on a loaded machine one);
#: smaller ones stay on the one thread a solve gives BLAS (:func:`~dtmgen.runtime.threads.serial_blas`),
#: which is faster there in whole solves (benchmarks/perf/runtime_switches.py, study blas-threads). On one
#: thread the band rule holds on generated nodes too: the banded LU takes 0.32-1.08 times
#: SuperLU's time (NAFEMS LE1, the L-shape, 2D jittered, block_cavity and poisson3d;
#: benchmarks/perf/perf_band_threads.py).
BLAS_THREADED_WORK = 2e9


class SolveError(RuntimeError):
    """The global system could not be solved to a trustworthy answer."""


@dataclass(frozen=True)
class LinearSolve:
    values: np.ndarray
    solver: str
    iterations: int | None
    residual: float  # relative, ||A x - b|| / ||b||
    condition: float | None  # 1-norm estimate (direct solver only)
    backward_error: float = 0.0  # normwise, ||A x - b|| / (||A|| ||x|| + ||b||) in the infinity norm
    fallback: str | None = None  # why ``auto`` left its Krylov solve for a direct one
    refinement_steps: int | None = None  # iterative refinement in extended precision (runtime/refine.py)
    #: ``resolve(r)`` solves ``A d = r`` with the same factors or preconditioner (iterative refinement)
    resolve: Callable[[np.ndarray], np.ndarray] | None = field(default=None, repr=False, compare=False)
    #: ``precondition(r)``: the direct factors' solve, or one cycle of the Krylov solve's
    #: preconditioner; it holds no reference to the matrix (:func:`solve_correction` takes it for
    #: a nearby matrix: the error estimate's higher orders on the same nodes)
    precondition: Callable[[np.ndarray], np.ndarray] | None = field(default=None, repr=False, compare=False)


#: What a singular global system means and what to change. Boundary conditions that leave a
#: polynomial free (a Neumann condition on every part) are refused before anything is generated
#: (expansion/determined.py), so here the rows themselves are degenerate or data leave a mode free.
SINGULAR_ADVICE = (
    "the rows do not determine the solution: the discretisation is degenerate here (try a finer --spacing, "
    "another --order, a larger --rho or another --method) or the boundary conditions leave a mode free (a Neumann or "
    "traction condition on every part: set a value somewhere)"
)


def solve_linear(
    matrix: sps.csr_matrix,
    rhs: np.ndarray,
    solver: str = "auto",
    tol: float = 1e-10,
    maxiter: int = 600,
    condition_limit: float = 1e14,
    fields: int = 1,
    family: str = "dtm",
    band_order: np.ndarray | None = None,
    derivative_order: int | None = None,
) -> LinearSolve:
    """Solve ``matrix @ x = rhs``; ``fields`` (unknowns per node) steers ``auto`` and ``amg``,
    ``family`` (the local basis that made the matrix) the AMG flavour, ``derivative_order`` (the
    equations' highest, where known) whether ``auto`` may weigh AMG against a direct LU below
    :data:`DIRECT_LIMIT` (:data:`KRYLOV_ORDERS`),
    ``maxiter`` counts Krylov iterations (GMRES restarts every 60). ``band_order`` (a node order,
    e.g. a tensor grid's :meth:`~dtmgen.runtime.nodes.Lattice.band_order`) replaces the reverse
    Cuthill-McKee order of a banded LU."""
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; choose one of {list(SOLVERS)}")
    if family not in FAMILIES:
        raise ValueError(f"unknown basis family {family!r}; choose one of {list(FAMILIES)}")
    n = matrix.shape[0]
    automatic = solver == "auto"
    widths = None  # the band, where auto measured it for its choice
    if solver == "auto":
        if n > DIRECT_LIMIT:
            solver = "amg" if fields == 1 else "gmres"
        else:
            widths = band_widths(matrix, unknown_order(band_order, fields))
            if auto_takes_krylov(widths, fields, family, derivative_order):
                solver, tol = "amg", min(tol, AUTO_KRYLOV_TOLERANCE)
            else:
                return _direct_solve(matrix, rhs, banded_form(matrix, BAND_LIMIT_BYTES, widths=widths), condition_limit)
    if solver in ("direct", "banded", "superlu"):
        limit = None if solver == "banded" else BAND_LIMIT_BYTES
        banded = None if solver == "superlu" else banded_form(matrix, limit, unknown_order(band_order, fields))
        if solver == "banded" and banded is None:
            raise SolveError(
                f"the band of this matrix exceeds {FORCED_BAND_LIMIT_BYTES / 2**30:.0f} GiB; "
                "use --solver superlu (or auto)"
            )
        return _direct_solve(matrix, rhs, banded, condition_limit)
    method = spla.gmres if solver in ("amg", "gmres") else spla.bicgstab
    restart = 60
    kwargs = {"restart": restart, "callback_type": "pr_norm"} if method is spla.gmres else {}
    cycles = -(-maxiter // restart) if method is spla.gmres else maxiter  # scipy's gmres counts restart cycles
    watch = StagnationWatch(tol, maxiter, rate_check=method is spla.gmres)
    broke = None  # why the preconditioner failed, where it did
    try:
        if solver == "amg":
            preconditioner = amg_preconditioner(matrix, fields, family)
        else:
            ilu = spla.spilu(matrix.tocsc(), drop_tol=1e-6, fill_factor=15)
            preconditioner = spla.LinearOperator(matrix.shape, ilu.solve)
        values, info = method(
            matrix, rhs, M=preconditioner, rtol=tol, atol=0.0, maxiter=cycles, callback=watch, **kwargs
        )
    except Stagnation:  # no iterate: GMRES forms it only at the end of a restart cycle
        values, info = None, 1
    except (ValueError, ArithmeticError, RuntimeError) as exc:  # a singular ILU, an AMG level gone non-finite
        values, info, broke = None, 1, f"{type(exc).__name__}: {exc}"
    count = [watch.iterations]
    left = None
    if broke is not None:
        residual, what = float("nan"), f"its preconditioner broke down ({broke}); residual"
    elif values is None:
        residual, what = watch.history[-1], "preconditioned residual"
    else:
        left = matrix @ values - rhs  # one product for the residual and the backward error
        residual, what = _residual(matrix, values, rhs, left), "relative residual"
    if info != 0 or not np.all(np.isfinite(values)) or residual > 100 * tol:
        stalled = f" ({watch.stopped})" if watch.stopped else ""
        if automatic and n <= FALLBACK_LIMIT:  # auto's choice failed: a direct solve where it fits
            why = f"{solver} did not converge ({what} {residual:.3g} after {count[0]} iterations{stalled})"
            banded = None if widths is None else banded_form(matrix, BAND_LIMIT_BYTES, widths=widths)
            direct = _direct_solve(matrix, rhs, banded, condition_limit)
            return replace(direct, fallback=f"{why}; solved by the {direct.solver} LU instead")
        raise SolveError(
            f"{solver} did not converge: {what} {residual:.3g} after {count[0]} iterations{stalled} "
            f"(tolerance {tol:g}); use --solver direct (if it fits in memory) or a better-conditioned "
            "configuration (a smaller h factor, a larger rho)"
        )

    def resolve(r: np.ndarray) -> np.ndarray:
        return method(matrix, r, M=preconditioner, rtol=tol, atol=0.0, maxiter=cycles, **kwargs)[0]

    return LinearSolve(
        values,
        solver,
        count[0],
        residual,
        None,
        backward_error(matrix, values, rhs, left),
        resolve=resolve,
        precondition=preconditioner.matvec,
    )


#: :func:`solve_correction` solves its correction to this relative residual: the correction (the
#: error estimate's difference between two orders) to five or more digits also on the plate's
#: system (1e-6 left 3e-5 there), far more than the two or three of an estimate.
CORRECTION_TOLERANCE = 1e-8
#: Iterations :func:`solve_correction` allows before it gives up on the preconditioner it was given.
CORRECTION_ITERATIONS = 120
#: Iterations :func:`_right_gmres` makes before it restarts: it keeps two vectors a step (the basis
#: and its preconditioned images), so 20 hold what SciPy's GMRES holds at a restart of 40.
CORRECTION_KEPT = 20


def auto_takes_krylov(widths: BandWidths, fields: int, family: str, derivative_order: int | None) -> bool:
    """Whether ``auto`` solves a system below :data:`DIRECT_LIMIT` by AMG-GMRES rather than a direct
    LU: one field, equations of an order in :data:`KRYLOV_ORDERS`, and :func:`krylov_pays`."""
    return fields == 1 and derivative_order in KRYLOV_ORDERS and krylov_pays(widths, family)


def krylov_pays(widths: BandWidths, family: str) -> bool:
    """Whether ``auto`` takes AMG-GMRES instead of the direct LU for one field whose matrix has this
    band, its rows made by the basis ``family`` (:data:`KRYLOV_WORK_PER_ENTRY`)."""
    return widths.work > KRYLOV_WORK_PER_ENTRY[family] * widths.csr.nnz + KRYLOV_FIXED_WORK


def solve_correction(
    matrix: sps.spmatrix,
    rhs: np.ndarray,
    start: np.ndarray,
    precondition: Callable[[np.ndarray], np.ndarray],
    floor: float = 1e-14,
) -> np.ndarray | None:
    """``x - start`` for the solution ``x`` of ``matrix @ x = rhs``, by GMRES on the correction
    equation ``A d = rhs - A start`` preconditioned from the right by ``precondition``, the factors
    or AMG cycle of a nearby matrix (another order's on the same nodes): to
    :data:`CORRECTION_TOLERANCE` of its first residual (the correction to five digits or more,
    however small it is beside the solution), or to ``floor`` of ``||rhs||`` (the rounding of the
    rows), whichever is larger. None where that preconditioner does not serve (no convergence within
    :data:`CORRECTION_ITERATIONS`, a stagnating or non-finite residual): then solve the matrix
    itself. The matrix is only multiplied (its rows need not be sorted); each iteration applies the
    preconditioner once (:func:`_right_gmres`)."""
    n = matrix.shape[0]
    if start.shape != (n,) or rhs.shape != (n,):
        return None
    first = rhs - matrix @ start
    scale = float(np.linalg.norm(first))
    if scale == 0.0:
        return np.zeros(n)
    atol = floor * float(np.linalg.norm(rhs))
    if scale <= atol:
        return np.zeros(n)
    target = max(CORRECTION_TOLERANCE * scale, atol)
    watch = StagnationWatch(CORRECTION_TOLERANCE, CORRECTION_ITERATIONS)
    try:
        correction = _right_gmres(matrix, first, precondition, target, watch)
    except Stagnation:
        return None
    if correction is None or not np.all(np.isfinite(correction)):  # _right_gmres checked its true residual
        return None
    return correction


def _right_gmres(matrix, first: np.ndarray, precondition, target: float, watch: StagnationWatch) -> np.ndarray | None:
    """``d`` with ``||matrix @ d - first|| <= target`` (the true residual, checked after each cycle),
    from ``d = 0``: restarted GMRES preconditioned from the right, keeping each preconditioned
    direction ``z_j = M v_j`` so that the update ``d += Z y`` needs no further product with the
    preconditioner (flexible GMRES's bookkeeping, Saad's Algorithm 9.6): one preconditioner product
    an iteration. SciPy's GMRES preconditions from the left and applies it two or three times more a
    call (nine AMG cycles for five iterations at 10^5 nodes), the cycles being the iterations' cost.
    Modified Gram-Schmidt, Givens rotations; ``watch`` gets the residual estimate over the first
    residual's norm each iteration (and may end the solve). None: not converged within the watch's
    iteration limit, or a breakdown that left the residual above ``target``."""
    d = np.zeros(len(first))
    residual = first
    beta = float(np.linalg.norm(residual))
    scale = beta
    done = 0
    while done < watch.maxiter:
        steps = min(CORRECTION_KEPT, watch.maxiter - done)
        basis, directions = [residual / beta], []
        hessenberg = np.zeros((steps + 1, steps))
        cosines, sines = np.zeros(steps), np.zeros(steps)
        g = np.zeros(steps + 1)
        g[0] = beta
        k = 0
        for j in range(steps):
            z = precondition(basis[j])
            directions.append(z)
            w = matrix @ z
            for i, v in enumerate(basis):  # modified Gram-Schmidt
                hessenberg[i, j] = v @ w
                w -= hessenberg[i, j] * v
            size = float(np.linalg.norm(w))
            hessenberg[j + 1, j] = size
            for i in range(j):  # the earlier rotations on the new column
                a, b = hessenberg[i, j], hessenberg[i + 1, j]
                hessenberg[i, j], hessenberg[i + 1, j] = cosines[i] * a + sines[i] * b, -sines[i] * a + cosines[i] * b
            a, b = hessenberg[j, j], hessenberg[j + 1, j]
            radius = float(np.hypot(a, b))
            if not np.isfinite(radius) or radius == 0.0:
                return None
            cosines[j], sines[j] = a / radius, b / radius
            hessenberg[j, j], hessenberg[j + 1, j] = radius, 0.0
            g[j + 1], g[j] = -sines[j] * g[j], cosines[j] * g[j]
            k, done = j + 1, done + 1
            watch(abs(g[j + 1]) / scale)
            if abs(g[j + 1]) <= target or size == 0.0:
                break
            basis.append(w / size)
        y = np.linalg.solve(np.triu(hessenberg[:k, :k]), g[:k])
        for coefficient, z in zip(y, directions, strict=True):
            d += coefficient * z
        residual = first - matrix @ d
        beta = float(np.linalg.norm(residual))
        if not np.isfinite(beta):
            return None
        if beta <= target:
            return d
    return None


#: Off-diagonal entries below this fraction of their row's largest off-diagonal magnitude are left
#: out of the matrix the AMG hierarchy is built on (and added to its diagonal, keeping the row sums):
#: the weights of the fits fall fast with distance, so a 44-68-entry row of the DTM family keeps its
#: nearest 8-10 neighbours (9 entries a row at 10^5 nodes, 10 on scattered nodes, 23 of 204 in 3D).
#: GMRES still solves the whole matrix: the same iterations (9-32) as AMG on the whole matrix, 2-4x
#: less time in setup and cycles; 0.2 loses iterations on quasi-random nodes (32 -> 177-265):
#: benchmarks/perf/perf_amg.py.
AMG_FILTER = 0.05


def strong_part(matrix: sps.spmatrix, theta: float = AMG_FILTER) -> sps.csr_matrix:
    """The matrix with each off-diagonal entry below ``theta`` times its row's largest off-diagonal
    magnitude dropped and added to the row's diagonal (row sums kept: the constant vector, which
    the AMG's coarse spaces must carry, sees the same rows). A classical strength-of-connection
    filter (Ruge and Stueben's measure, pyamg's ``classical_strength_of_connection_abs``, which
    keeps the diagonal); the preconditioner's matrix, never the one solved."""
    from pyamg import amg_core

    csr = sps.csr_matrix(matrix)
    n = csr.shape[0]
    pointers, columns = np.empty_like(csr.indptr), np.empty_like(csr.indices)
    values = np.empty_like(csr.data)  # only the kept prefix is written (and so resident)
    amg_core.classical_strength_of_connection_abs(
        n, theta, csr.indptr, csr.indices, csr.data, pointers, columns, values
    )
    # the buffers cut to the kept prefix in place (a view of it would be copied by scipy, which
    # prunes a view of less than half its buffer): 3.6-6x faster at 10^6 nodes, half the peak
    kept = int(pointers[-1])
    columns.resize(kept, refcheck=False)
    values.resize(kept, refcheck=False)
    strong = sps.csr_matrix((values, columns, pointers), shape=csr.shape, copy=False)
    ones = np.ones(n)
    diagonal = strong.diagonal() + (csr @ ones - strong @ ones)
    if np.count_nonzero(csr.diagonal()) == n:  # in place: every diagonal entry is there
        strong.setdiag(diagonal)
        return strong
    return sps.csr_matrix(strong - sps.diags(strong.diagonal()) + sps.diags(diagonal))


def amg_preconditioner(matrix: sps.spmatrix, fields: int = 1, family: str = "dtm") -> spla.LinearOperator:
    """One V-cycle of the AMG hierarchy of :func:`strong_part` of ``matrix``: classical
    (Ruge-Stueben, :data:`RUGE_STUBEN_OPTIONS`) for one field of the ``dtm`` family, smoothed
    aggregation otherwise (module docstring)."""
    import pyamg

    strong = strong_part(matrix)
    if fields == 1 and family == "dtm":  # 1.7-4x faster than smoothed aggregation here
        ml = pyamg.ruge_stuben_solver(strong, max_coarse=500, **RUGE_STUBEN_OPTIONS)
    else:
        ml = pyamg.smoothed_aggregation_solver(strong, symmetry="nonsymmetric", max_coarse=500)
    return ml.aspreconditioner(cycle="V")


class Stagnation(Exception):
    """Raised by :class:`StagnationWatch` to end a Krylov solve that will not converge in time."""


#: A restarted GMRES is judged from this many iterations on, on its rate over the last
#: :data:`STAGNATION_WINDOW`: it stops where that rate, kept up, would not reach the tolerance
#: within its iteration limit (DTM-III at order 4 on 10^5 jittered nodes: 60 iterations instead
#: of 600 before the direct fallback, benchmarks/perf/perf_amg.py).
STAGNATION_START = 60
STAGNATION_WINDOW = 30


class StagnationWatch:
    """A Krylov callback that counts iterations, keeps the residual estimates and raises
    :class:`Stagnation` where the observed rate of the last :data:`STAGNATION_WINDOW` iterations
    cannot reach ``tol`` within ``maxiter`` (judged from :data:`STAGNATION_START` iterations on;
    only with ``rate_check``: GMRES's ``pr_norm`` estimates are monotone, other methods' are not
    given)."""

    def __init__(self, tol: float, maxiter: int, rate_check: bool = True):
        self.tol, self.maxiter, self.rate_check = tol, maxiter, rate_check
        self.history: list[float] = []
        self.stopped = ""

    @property
    def iterations(self) -> int:
        return len(self.history)

    def __call__(self, estimate) -> None:
        if not self.rate_check:  # the callback gets an iterate, not a residual estimate
            self.history.append(np.nan)
            return
        value = float(estimate)
        self.history.append(value)
        k = len(self.history)
        if not np.isfinite(value):
            self.stopped = "its residual is not finite: the preconditioner broke down"
            raise Stagnation(self.stopped)
        if k < STAGNATION_START:
            return
        earlier = self.history[k - 1 - STAGNATION_WINDOW]
        if value <= self.tol or not earlier > 0:
            return
        rate = (value / earlier) ** (1.0 / STAGNATION_WINDOW)
        needed = np.inf if rate >= 1.0 else np.log(self.tol / value) / np.log(rate)
        if k + needed > self.maxiter:
            self.stopped = (
                f"its residual fell by {earlier / max(value, np.finfo(float).tiny):.3g} over the last "
                f"{STAGNATION_WINDOW} iterations, too slowly to reach {self.tol:g} within {self.maxiter}"
            )
            raise Stagnation(self.stopped)


def _direct_solve(matrix, rhs, banded, limit: float) -> LinearSolve:
    """The direct solve: LAPACK's banded LU in ``banded``'s form (:func:`banded_form`), or SuperLU
    where that is None."""
    if banded is not None:
        values, condition, resolve = _direct_banded(matrix, rhs, banded, limit)
        name = "banded"
    else:
        values, condition, resolve = _direct(matrix, rhs, limit)
        name = "superlu"
    left = matrix @ values - rhs  # one product for both measures
    residual, error = _residual(matrix, values, rhs, left), backward_error(matrix, values, rhs, left)
    return LinearSolve(values, name, None, residual, condition, error, resolve=resolve, precondition=resolve)


def _residual(matrix, values, rhs, left: np.ndarray | None = None) -> float:
    """``||A x - b|| / ||b||`` (``left``: ``A x - b`` if already at hand)."""
    scale = max(np.linalg.norm(rhs), np.finfo(float).tiny)
    left = matrix @ values - rhs if left is None else left
    return float(np.linalg.norm(left) / scale)


def backward_error(matrix, values, rhs, left: np.ndarray | None = None) -> float:
    """The normwise backward error ``||A x - b|| / (||A|| ||x|| + ||b||)`` (infinity norms, Rigal
    and Gaches): the relative change of ``A`` and ``b`` that makes ``x`` exact. A backward-stable
    direct solve gives a few units of the roundoff whatever the condition; the residual relative
    to ``||b||`` alone does not, where ``b`` is small beside ``A x`` (a fourth-order equation's
    rows, whose right-hand sides carry h^4). ``left``: ``A x - b`` if already at hand."""
    residual = np.abs(matrix @ values - rhs if left is None else left).max(initial=0.0)
    norm_a = _norm_inf(matrix)
    scale = norm_a * np.abs(values).max(initial=0.0) + np.abs(rhs).max(initial=0.0)
    return float(residual / max(scale, np.finfo(float).tiny))


_ROW_BLOCK = 1 << 16  # rows at a time in _norm_inf: no temporary as large as the matrix


def _norm_inf(matrix: sps.spmatrix) -> float:
    """``||A||_inf``, the largest row sum of magnitudes, a block of rows at a time (``abs(A)``
    would copy the matrix: 0.5 GB and 1.7 s at 10^6 nodes)."""
    csr = matrix if sps.isspmatrix_csr(matrix) else sps.csr_matrix(matrix)
    n, largest = csr.shape[0], 0.0
    for lo in range(0, n, _ROW_BLOCK):
        hi = min(lo + _ROW_BLOCK, n)
        start, end = csr.indptr[lo], csr.indptr[hi]
        if end == start:
            continue
        counts = np.diff(csr.indptr[lo : hi + 1])
        filled = np.flatnonzero(counts)
        sums = np.add.reduceat(np.abs(csr.data[start:end]), (csr.indptr[lo:hi] - start)[filled])
        largest = max(largest, float(sums.max(initial=0.0)))
    return largest


def unknown_order(node_order: np.ndarray | None, fields: int) -> np.ndarray | None:
    """A node order as an order of the unknowns ``node * fields + field`` (a node's fields together)."""
    if node_order is None:
        return None
    return (np.asarray(node_order, dtype=np.int64)[:, None] * fields + np.arange(fields)).ravel()


def banded_form(
    matrix: sps.spmatrix,
    limit_bytes: float | None,
    order: np.ndarray | None = None,
    widths: BandWidths | None = None,
) -> tuple[np.ndarray, int, int, np.ndarray] | None:
    """The matrix in LAPACK band storage under ``order`` (a permutation of the unknowns: ``order[k]``
    goes k-th) or, without one, a reverse Cuthill-McKee ordering of the pattern of ``A + A^T``:
    ``(permutation, kl, ku, ab)``, or None where the band exceeds ``limit_bytes`` or is too sparse
    for :data:`BAND_MIN_DENSITY` (``limit_bytes=None``: only :data:`FORCED_BAND_LIMIT_BYTES`).
    ``widths``: the band :func:`band_widths` already measured (in place of ``order``; consumed)."""
    widths = band_widths(matrix, order) if widths is None else widths
    if not fits_band(widths, limit_bytes):
        return None
    return fill_band(widths)


@dataclass(frozen=True)
class BandWidths:
    """A matrix's band under an order of its unknowns: ``permutation`` (``permutation[k]`` goes
    k-th), ``kl`` and ``ku`` (sub- and super-diagonals), and each entry's ``row - col`` and column
    in that order (``below``, ``col``), which :func:`fill_band` places."""

    permutation: np.ndarray
    kl: int
    ku: int
    below: np.ndarray = field(repr=False)
    col: np.ndarray = field(repr=False)
    csr: sps.csr_matrix = field(repr=False)

    @property
    def bytes(self) -> int:
        """The band storage ``gbtrf`` needs, ``(2 kl + ku + 1) n`` doubles."""
        return (2 * self.kl + self.ku + 1) * len(self.permutation) * 8

    @property
    def work(self) -> float:
        """The banded LU's multiply-adds, ``n kl (kl + ku)``: its cost, for ``auto``'s choice."""
        return float(len(self.permutation)) * self.kl * (self.kl + self.ku)


def band_widths(matrix: sps.spmatrix, order: np.ndarray | None = None) -> BandWidths:
    """The band of ``matrix`` under ``order`` or, without one, a reverse Cuthill-McKee ordering of
    the pattern of ``A + A^T`` (:func:`banded_form`), before any band storage is allocated."""
    csr = sps.csr_matrix(matrix)
    csr.sum_duplicates()  # a no-op on the assembled (canonical) matrices
    n = matrix.shape[0]
    if order is not None:
        if len(order) != n:
            raise ValueError(f"a band order for {len(order)} unknowns given for a matrix of {n}")
        if order.min(initial=0) < 0 or np.bincount(order, minlength=n).max(initial=1) != 1:
            raise ValueError("a band order must list every unknown exactly once (a permutation)")
        permutation = order
    else:
        pattern = sps.csr_matrix((np.ones(csr.nnz, dtype=np.int8), csr.indices, csr.indptr), shape=(n, n))
        permutation = reverse_cuthill_mckee(pattern + pattern.T, symmetric_mode=True)
    # 32-bit positions and places while the limit allows (half the memory traffic of these passes
    # over every entry): a band within FORCED_BAND_LIMIT_BYTES has under 2^28 places
    position = np.empty(n, dtype=_PLACE_DTYPE)
    position[permutation] = np.arange(n, dtype=position.dtype)
    col = position.take(csr.indices)
    below = np.repeat(position, np.diff(csr.indptr))  # the rows; then each entry's row - col
    below -= col
    kl = max(int(below.max(initial=0)), 0)
    ku = max(-int(below.min(initial=0)), 0)
    return BandWidths(permutation, kl, ku, below, col, csr)


def fits_band(widths: BandWidths, limit_bytes: float | None) -> bool:
    """Whether the banded LU takes the matrix: its band within ``limit_bytes`` and filled to
    :data:`BAND_MIN_DENSITY` (``limit_bytes=None``, forced: within :data:`FORCED_BAND_LIMIT_BYTES` only)."""
    n = len(widths.permutation)
    if limit_bytes is None:
        return widths.bytes <= FORCED_BAND_LIMIT_BYTES
    return widths.bytes <= limit_bytes and widths.csr.nnz >= BAND_MIN_DENSITY * n * (widths.kl + widths.ku + 1)


def fill_band(widths: BandWidths) -> tuple[np.ndarray, int, int, np.ndarray]:
    """:func:`banded_form`'s ``(permutation, kl, ku, ab)`` from the widths :func:`band_widths` found
    (their passes over the entries reused; ``below`` and ``col`` are consumed: once per widths)."""
    csr, kl, ku, n = widths.csr, widths.kl, widths.ku, widths.csr.shape[0]
    below, col, permutation = widths.below, widths.col, widths.permutation
    ab = np.zeros((2 * kl + ku + 1, n), order="F")  # kl extra rows for the pivoting's fill
    # entry (row, col) sits at ab[kl + ku + row - col, col]: scattered through the flat (column
    # major) view, 3x faster than the two-index assignment
    below += kl + ku
    col *= ab.shape[0]
    below += col
    ab.reshape(-1, order="F")[below] = csr.data
    return permutation, kl, ku, ab


#: Above this many multiply-adds in one solve with the banded factors (``n (2 kl + ku)``) the
#: condition estimate runs on ``dgbtrs`` instead of ``dgbcon``: the same estimate, 1.2-6.7 times
#: faster from 1586 to 2 x 10^4 unknowns (the plate at 793 nodes to poisson2d at 2 x 10^4), where
#: ``dgbcon`` took 0.5-1.9 times the factorisation; below it, at 629 nodes (1.3-2.6 x 10^5),
#: ``dgbcon`` is 1.4-1.7 times faster, its solves free of the Python calls' overhead
#: (benchmarks/perf/direct_solvers.py, study condition, two runs).
PLAIN_SOLVE_WORK = 300_000


def _direct_banded(matrix, rhs, banded, limit: float) -> tuple[np.ndarray, float, Callable]:
    """Banded LU with partial pivoting (LAPACK ``gbtrf``/``gbtrs``) and its 1-norm condition
    estimate, in the order of :func:`banded_form`: ``gbcon``'s algorithm, on plain solves with
    the factors (:mod:`~dtmgen.runtime.condition`) where one costs more than
    :data:`PLAIN_SOLVE_WORK`, by ``gbcon`` itself below."""
    permutation, kl, ku, ab = banded
    work = ab.shape[1] * kl * (kl + ku)  # the factorisation's multiply-adds, about
    with all_blas_threads() if work > BLAS_THREADED_WORK else nullcontext():
        lu, pivots, info = lapack.dgbtrf(ab, kl, ku, overwrite_ab=1)
    if info > 0:
        raise SolveError(f"the global system is singular (a zero pivot in its LU factorisation); {SINGULAR_ADVICE}")

    def resolve(b: np.ndarray) -> np.ndarray:
        x, _ = lapack.dgbtrs(lu, kl, ku, b[permutation], pivots)
        out = np.empty_like(x)
        out[permutation] = x
        return out

    values = resolve(rhs)
    # of the permuted system P A P^T, whose 1-norms (and A^-1's) are A's
    condition = banded_condition(lu, pivots, kl, ku, norm_1(matrix))
    _check_direct(values, condition, limit)
    return values, condition, resolve


def banded_condition(lu: np.ndarray, pivots: np.ndarray, kl: int, ku: int, norm: float) -> float:
    """The 1-norm condition estimate from banded LU factors and ``||A||_1``: ``gbcon``'s
    algorithm on plain ``gbtrs`` solves above :data:`PLAIN_SOLVE_WORK`, ``gbcon`` below."""
    n = lu.shape[1]
    if n * (2 * kl + ku) > PLAIN_SOLVE_WORK:

        def solve(b: np.ndarray, transpose: bool) -> np.ndarray:
            return lapack.dgbtrs(lu, kl, ku, b, pivots, trans=int(transpose))[0]

        return norm * inverse_norm_1(solve, n)
    rcond, _ = lapack.dgbcon(kl, ku, lu, pivots, norm)
    return 1.0 / rcond if rcond > 0 else np.inf


def norm_1(matrix: sps.spmatrix) -> float:
    """``||A||_1``, the largest column sum of magnitudes (one pass; ``spla.norm`` copies): a
    weighted bincount of the columns up to :data:`NORM_BINCOUNT_ENTRIES` entries (no sparse
    matrix to build: 2.9x faster at 171 nodes, 6 500 entries; equal at 629, 33 000), ``A^T 1``
    above (1.6x the bincount at 10^6 nodes). The same sums, in the same order, bit for bit."""
    csr = matrix if sps.isspmatrix_csr(matrix) else sps.csr_matrix(matrix)
    if csr.nnz <= NORM_BINCOUNT_ENTRIES:
        sums = np.bincount(csr.indices, weights=np.abs(csr.data), minlength=csr.shape[1])
        return float(sums.max(initial=0.0))
    magnitudes = sps.csr_matrix((np.abs(csr.data), csr.indices, csr.indptr), shape=csr.shape)
    return float((np.ones(csr.shape[0]) @ magnitudes).max(initial=0.0))  # A^T 1: 1.6x a weighted bincount


#: :func:`norm_1` takes a weighted bincount up to this many entries, the sparse product above.
NORM_BINCOUNT_ENTRIES = 1 << 15


def _check_direct(values: np.ndarray, condition: float, limit: float) -> None:
    if not np.all(np.isfinite(values)) or not np.isfinite(condition) or condition > limit:
        raise SolveError(
            f"the global system is singular to working precision (condition estimate {condition:.3g}); "
            f"{SINGULAR_ADVICE}"
        )


def _direct(matrix, rhs, limit: float) -> tuple[np.ndarray, float, Callable]:
    """Sparse LU solve with a 1-norm condition estimate (Hager/Higham, a few extra solves).

    The column ordering is minimum degree on ``A^T + A``: the stencils are structurally near
    symmetric, and this ordering factors 2-4x faster than SuperLU's default COLAMD here (629 to
    5 x 10^4 unknowns, benchmarks/perf/direct_solvers.py, study ordering) with lower residuals. SuperLU runs in its
    symmetric mode (:data:`SUPERLU_OPTIONS`), which that ordering is made for."""
    try:
        lu = spla.splu(matrix.tocsc(), permc_spec="MMD_AT_PLUS_A", options=SUPERLU_OPTIONS)
    except RuntimeError as exc:  # exactly singular
        raise SolveError(f"the global system is singular ({exc}); {SINGULAR_ADVICE}") from None
    values = lu.solve(rhs)
    n = matrix.shape[0]
    inverse = spla.LinearOperator((n, n), matvec=lu.solve, rmatvec=lambda v: lu.solve(v, trans="T"))
    condition = norm_1(matrix) * float(spla.onenormest(inverse))
    _check_direct(values, condition, limit)
    return values, condition, lu.solve
