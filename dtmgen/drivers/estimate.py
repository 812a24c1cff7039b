"""An a-posteriori error estimate for every solve: the difference from a higher-order solve on
the same nodes (a hierarchical estimate, as p-adaptive methods use).

The solve of order ``p`` is compared with DTM-IV solves of orders ``p + 1`` and ``p + 2`` on the
same node set: where the expansion's truncation error dominates, a higher-order solution is more
accurate and its difference from the first is the first's error, node by node. The estimate in
percent is Eq. 5.4's norm of the larger of the two differences, relative to that reference (the
nodes set by Dirichlet rows agree exactly in all). Two references, because on a node set too
coarse for the geometry the orders do not converge yet (the Kirsch plate at spacing 0.25: 5.8, 22,
6.6 % at orders 4, 5, 6) and one reference may agree with the first solve by chance (0.8 % from
order 6 alone), while on poisson2d (DTM-IV, order 4, 10^5 nodes) the order 5 reference differs
from the solve by 5e-9 % where its error is 4.9e-7 %, which order 6 sees. DTM-IV is the reference
because it is consistent on every node set, order and equation dtmgen solves; comparing a method
with itself would hide an error the method makes at every order (DTM-II's: docs/methods.md).
Where DTM-IV is refused at an order, SSPH is tried.

A reference need only be clearly more accurate than the solve, not as accurate as the default
support of its order makes it: by default (``support="nearest"``, ``--estimate-support``) each
node's fit takes its nearest neighbours within that default support, :data:`NEAREST_PER_UNKNOWN`
neighbour values per local unknown (:func:`nearest_supports`), which cuts the fits, the assembly
and every product of the reference's global solve with the support's size (order 6 in 3D: 106
neighbours a node on average instead of 254). Where a fit on those supports is refused, the
reference is fitted on the next, wider step of the default support's ladder, whole.
``support="default"`` keeps the default supports whole. The effectivities of both are side by
side in docs/estimates.md.

What it cannot see: an error no higher order reduces, as near a singularity of the solution
(discontinuous boundary data at a corner, checked and warned about separately: ``corner_jumps``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from dataclasses import field as dataclass_field

import numpy as np

from ..expansion.limits import MAX_ORDER
from ..options import ESTIMATE_SUPPORTS, SolveOptions
from ..runtime import KernelError, LocalSystemError, NodeError, SolveError, solve
from ..runtime.neighbours import Neighbourhood, find_neighbours
from ..runtime.result import SolveResult
from ..runtime.support import REFERENCE_NEIGHBOURS_PER_UNKNOWN
from ..scene.errors import SceneError
from .estimate_supports import nearest_count, nearest_on_lattice, nearest_supports, supports_rows_use

#: The nearest supports' neighbour values per local unknown.
NEAREST_PER_UNKNOWN = REFERENCE_NEIGHBOURS_PER_UNKNOWN

#: An estimated error (percent) above which a result warns (steady and time-dependent alike).
LARGE_ERROR_PERCENT = 10.0


@dataclass(frozen=True)
class ErrorEstimate:
    """``percent``: the estimate of Eq. 5.4's L2 error; ``nodes``: the estimated error per node and
    field ``(N, F)``; the reference solve's ``order`` and ``method``; ``seconds`` it took; or a
    ``reason`` why there is none."""

    percent: float | None
    nodes: np.ndarray | None
    order: int | None
    method: str | None
    seconds: float
    reason: str = ""
    #: by reference order, where the reference was a corrected one (:func:`_corrected_reference`):
    #: the seconds of each stage (``prepare``, ``kernel``, ``local_solve``, ``assembly``,
    #: ``correction``) and the ``support`` its fits took (``nearest``; ``wider``: a fit refused there,
    #: the next step of the default support's ladder, whole; ``default``)
    stages: dict = dataclass_field(default_factory=dict)
    #: the estimate (percent) against each reference order that gave one
    by_order: dict = dataclass_field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "order": self.order,
            "method": self.method,
            "seconds": self.seconds,
            "reason": self.reason or None,
            "percent_by_order": {str(k): v for k, v in self.by_order.items()},
        }


def estimate_error(
    result: SolveResult,
    options: SolveOptions,
    reuse: dict | None = None,
    weights: np.ndarray | None = None,
    lean: bool = True,
    support: str = "nearest",
) -> ErrorEstimate:
    """The estimate for ``result``, solved with ``options`` (module docstring): the larger of its
    differences from the solves of orders ``p + 1`` and ``p + 2``. ``reuse``: what the solve kept
    for it (``dtmgen.runtime.solve(..., keep_solver=True)``): its supports serve a reference
    whose support is the same, and its factors or AMG cycle precondition the reference's global
    solve, which starts from the solve's values (:func:`_corrected_reference`). With ``weights``
    (each node's share of the domain, ``(N,)``) the norm is ``sqrt(sum_i w_i |e_i|^2 / sum_i w_i
    |u_i|^2)``, the L2 integral's quadrature on a node set whose density varies (the adaptive loop's).
    ``lean=False`` (with ``reuse``) builds each reference as a solve would, every node fitted and its
    matrix canonical: the same estimate, slower (:func:`_corrected_reference`). ``support``: the
    references' supports with ``reuse`` (module docstring: ``nearest`` or ``default``); a reference
    solved whole (no ``reuse``, a nonlinear scene) takes the default supports."""
    start = time.perf_counter()
    if support not in ESTIMATE_SUPPORTS:  # nearest or default (module docstring)
        raise ValueError(f"support {support!r}: one of {', '.join(ESTIMATE_SUPPORTS)}")
    per_unknown = NEAREST_PER_UNKNOWN if support == "nearest" else None
    order = options.order
    best: tuple[float, np.ndarray, int, str] | None = None
    reasons = []
    shared: dict = {}  # what one reference evaluated that the next takes (the known functions' transforms)
    stages: dict = {}
    by_order: dict = {}
    for higher in (order + 2, order + 1):
        stage = stages.setdefault(higher, {})
        reference = _reference(result, options, higher, reasons, reuse, lean, shared, per_unknown, stage)
        if reference is None:
            continue
        fine, method = reference
        difference = result.values - fine
        root = np.ones(len(difference)) if weights is None else np.sqrt(weights)
        scale = np.linalg.norm(root[:, None] * fine)
        norm = float(np.linalg.norm(root[:, None] * difference))
        percent = 100 * norm / scale if scale > 0 else norm
        by_order[higher] = percent
        if best is None or percent > best[0]:
            best = (percent, np.abs(difference), higher, method)
    seconds = time.perf_counter() - start
    if best is None:
        return ErrorEstimate(None, None, None, None, seconds, "; ".join(reasons), stages, by_order)
    return ErrorEstimate(best[0], best[1], best[2], best[3], seconds, stages=stages, by_order=by_order)


def reference_options(options: SolveOptions, method: str, order: int) -> SolveOptions:
    """A reference solve's options: ``method`` at ``order`` with the default support of that order
    (no explicit rho, h factor, terms or family) on unjittered nodes, the rest as given."""
    return replace(options, method=method, order=order, rho=None, h_factor=None, terms=None, family=None, jitter=0.0)


def _reference(
    result: SolveResult,
    options: SolveOptions,
    higher: int,
    reasons: list[str],
    reuse: dict | None,
    lean: bool = True,
    shared: dict | None = None,
    per_unknown: float | None = None,
    stage: dict | None = None,
):
    """The nodal values ``(N, F)`` of a solve of order ``higher`` on the result's nodes, DTM-IV or
    else SSPH, and its method; or None."""
    if higher > MAX_ORDER:
        reasons.append(f"order {higher} is above {MAX_ORDER}")
        return None
    for method in ("dtm4", "ssph"):
        reference = reference_options(options, method, higher)
        try:
            if "newton_iterations" in result.extra:  # Newton from the solve it checks: 1-3 iterations
                from .newton import solve_nonlinear

                fine = solve_nonlinear(result.scene, reference, nodes=result.nodes, start_from=result)
                return fine.values, method
            if reuse is not None:
                values = _corrected_reference(result, reference, reuse, lean, shared, per_unknown, stage)
                if values is not None:
                    return values, method
            return solve(result.scene, reference, nodes=result.nodes).values, method
        except (LocalSystemError, SolveError, KernelError, NodeError, SceneError) as exc:
            reasons.append(f"{method} order {higher}: {str(exc).split(';')[0]}")
    return None


#: A true error against the scene's ``[exact]`` more than this many times the estimate warns: the
#: measured effectivities (estimate / true error, docs/estimates.md) lie between 0.24 (a corner
#: where the boundary data jump, warned about on its own) and 8.0 (8.4 on the default supports),
#: so an honest estimate has never been more than 4.2 times below the true error; ten times is
#: beyond every measured case.
DISAGREEMENT_RATIO = 10.0
#: ... and the true error is above this (percent): below it the exact solution's own evaluation in
#: double precision and the solve's rounding (the finest shipped solves reach 1e-9 %) dominate, and
#: no result is misread.
DISAGREEMENT_FLOOR_PERCENT = 1e-6


def exact_disagreement(result: SolveResult, estimated_percent: float | None) -> str | None:
    """A warning where the true error against ``[exact]`` is far beyond the estimate
    (:data:`DISAGREEMENT_RATIO`, :data:`DISAGREEMENT_FLOOR_PERCENT`), or None. The estimate compares
    the solve with higher orders of the same problem, so it cannot see either cause: an ``[exact]``
    that is not this scene's solution, or (a nonlinear scene) Newton's method converged to another
    solution branch than the one ``[exact]`` describes (the reference solves start from the
    result and stay on its branch)."""
    true = result.l2_error_percent
    if true is None or estimated_percent is None or not np.isfinite(true):
        return None
    if true <= DISAGREEMENT_FLOOR_PERCENT or true <= DISAGREEMENT_RATIO * estimated_percent:
        return None
    ratio = true / estimated_percent if estimated_percent > 0 else float("inf")
    causes = "the scene's [exact] is not the solution of its equations and conditions (check its expression)"
    if "newton_iterations" in result.extra:
        causes = (
            f"either {causes}, or Newton's method converged to another solution than the one [exact] describes "
            "(a nonlinear problem can have several: start it elsewhere with --initial, or follow the branch with "
            "dtmgen continue)"
        )
    else:
        causes = f"most likely {causes}"
    return (
        f"the error against [exact] ({true:.3g} %) is {ratio:.3g} times the estimated error ({estimated_percent:.3g} "
        f"%), far beyond the estimate's measured effectivity (within a factor {DISAGREEMENT_RATIO:g}): {causes}"
    )


def _corrected_reference(
    result: SolveResult,
    reference: SolveOptions,
    reuse: dict,
    lean: bool = True,
    shared: dict | None = None,
    per_unknown: float | None = None,
    stage: dict | None = None,
) -> np.ndarray | None:
    """The reference's nodal values ``(N, F)`` from its discretisation (its supports the solve's
    where they are the same) and a global solve for its difference from the solve's values,
    preconditioned by the solve's own factors or AMG cycle (the two orders discretise the same
    equations on the same nodes, so one's inverse is close to the other's: a handful of GMRES
    iterations, :func:`~dtmgen.runtime.linear.solve_correction`), instead of factoring the
    reference's matrix. The same solution to the correction's tolerance (1e-8 of its first
    residual): the estimate is unchanged to its printed digits (docs/estimates.md). For a solve of
    the same basis family only (an SSPH solve's preconditioner serves DTM-IV's rows poorly). None where
    this does not apply (rows in extended precision, other unknowns): the caller then solves the
    reference whole; where the preconditioner does not serve, the reference's matrix is solved.

    ``lean`` (the default) leaves out what the reference's nodal values do not need: the fits of
    nodes no row uses (:func:`supports_rows_use`), an assembled matrix (GMRES only multiplies it: its
    rows are written straight from the fits, :func:`_reference_system`, summed and sorted only for
    the fallback's own solve), and a second evaluation of the known functions (the lower reference
    takes its transforms from the higher one's, ``shared``). ``lean=False`` builds the reference as
    a solve would (for comparison: perf_estimate). ``per_unknown``: fit on the nearest supports of
    that many neighbour values per local unknown (:func:`nearest_supports`; on a tensor grid built
    from its stencil without the default supports, :func:`nearest_on_lattice`); where a fit is
    refused there, on the next step of the default support's ladder, whole (as a solve whose
    default support is refused), or past the ladder's node limit on the default supports whole.
    ``stage`` receives the seconds of each stage."""
    from ..runtime.linear import solve_correction, solve_linear
    from ..runtime.solver import fit_used, prepare
    from ..runtime.threads import serial_blas

    shared = {} if shared is None or not lean else shared
    stage = {} if stage is None else stage
    tick = time.perf_counter()
    known = shared.get("known")
    found: dict = {}

    def nearest_found(nodes, radius, module):  # a lattice's nearest supports, without the default ones
        alone = ~fit_used(module, nodes) if lean else None  # supports_rows_use's, written at once
        found["nearest"] = nearest_on_lattice(nodes, radius, nearest_count(module, per_unknown), alone)
        found["radius"] = radius  # the default supports' (the nearest's is that of their farthest kept neighbour)
        return found["nearest"]

    setup = prepare(
        result.scene,
        reference,
        nodes=result.nodes,
        neighbours=reuse.get("neighbours"),
        known=known,
        supports=None if per_unknown is None else nearest_found,
    )
    if setup.nonlinear:
        return None
    if lean and setup.sources is not None and "known" not in shared:  # the higher order's: the lower's are among them
        shared["known"] = (setup.module.SOURCES, setup.sources)

    def rows_use(neighbours: Neighbourhood) -> Neighbourhood:
        return supports_rows_use(neighbours, setup.required) if lean else neighbours

    whole = replace(setup, neighbours=rows_use(setup.neighbours)) if per_unknown is None else None
    stage["support"] = "default"
    if whole is not None:
        d = _reference_system(whole, lean)
    else:
        # a fit refused there climbs the default support's ladder from the default of the order, as a
        # solve's does (its next step, whole); past the ladder's advice limit the default supports take over
        nearest = found.get("nearest")
        try:
            near = nearest if nearest is not None else rows_use(nearest_supports(setup, per_unknown))
            d = _reference_system(replace(setup, neighbours=near), lean)
            stage["support"] = "nearest" if d.support_note is None else "wider"
        except LocalSystemError:
            default = setup.neighbours
            if nearest is not None:  # the default supports themselves, searched now
                default = find_neighbours(setup.nodes.points, found["radius"], setup.nodes.lattice)
            d = _reference_system(replace(setup, neighbours=rows_use(default)), lean)
    for name in ("kernel", "local_solve", "assembly"):
        stage[name] = d.timings.get(name, 0.0)
    stage["prepare"] = time.perf_counter() - tick - sum(stage[name] for name in ("kernel", "local_solve", "assembly"))
    tick = time.perf_counter()
    start = reuse["values"]
    if d.exact_matrix is not None or d.matrix.shape[0] != len(start):
        return None
    correction = None
    if d.family == reuse.get("family"):  # SSPH's collocated rows precondition DTM-IV's poorly (40 cycles at 10^5)
        with serial_blas():  # as in a solve: GMRES's small products on one BLAS thread
            correction = solve_correction(d.matrix, d.rhs, start, reuse["precondition"])
    if correction is None:  # the solve's preconditioner does not serve here: the reference's matrix solved whole
        d.matrix.indices = d.matrix.indices.copy()  # product_rows may have taken the supports' index itself
        d.matrix.sum_duplicates()  # canonical rows (sorted, repeats summed) for a factorisation or AMG
        d.matrix.eliminate_zeros()  # the padding's and the pruned entries' zeros (product_rows.py keeps them)
        with serial_blas():
            solved = solve_linear(
                d.matrix,
                d.rhs,
                reference.solver,
                tol=min(1e-10, reference.residual_tolerance / 100),
                fields=d.basis.fields,
                family=d.family,
                band_order=d.band_order,
            )
        values = solved.values
    else:
        values = start + correction
    stage["correction"] = time.perf_counter() - tick
    return values.reshape(d.nodes.count, d.basis.fields)[: d.nodes.real_count]


def _reference_system(setup, lean: bool):
    """A reference's discretisation on ``setup``: with ``lean``, its fits (:func:`~dtmgen.runtime.solver.fitted`)
    and the rows for products only written straight from them (:func:`~dtmgen.runtime.product_rows.product_system`:
    the products of the assembled, equilibrated and pruned matrix, bit for bit, without its
    assembly), where they apply; else :func:`~dtmgen.runtime.solver.discretise` (``products_only``
    with ``lean``). Its ``timings["assembly"]`` holds the rows' seconds."""
    from ..runtime.product_rows import product_system
    from ..runtime.solver import Discretisation, discretise, extended_precision, fitted
    from ..runtime.threads import serial_blas

    scene, options = setup.scene, setup.options
    if not lean or scene.eigenvalue is not None or extended_precision(scene, options, options.method):
        return discretise(scene, setup=setup, products_only=lean)
    sources, module, nodes = setup.sources, setup.module, setup.nodes
    # a grid's few patterns: the known part of each row taken per pattern, not fitted per node
    by_pattern = (
        sources is not None
        and setup.ratio is None
        and module.FAMILY == "dtm"
        and not hasattr(module, "constraint_rows")
        and nodes.lattice is not None
        and nodes.lattice.count == nodes.count
    )
    with serial_blas():  # as discretise: the fits' small products on one BLAS thread each
        setup, basis, fits, note = fitted(replace(setup, sources=None) if by_pattern else setup)
        tick = time.perf_counter()
        checked = setup.boundary_data
        data = checked[1] if checked is not None and checked[0] is nodes else None
        neighbourhood = (nodes.points, setup.h) if by_pattern else None
        system = product_system(module, basis, nodes, fits, sources, scene.conditions_needed, data, neighbourhood)
    setup = replace(setup, sources=sources)
    if system is None:  # DTM-II's coupled rows (never a reference's): assembled as a solve's
        return discretise(scene, setup=setup, products_only=True)
    timings = setup.timings
    timings["assembly"] = time.perf_counter() - tick
    return Discretisation(
        scene=scene,
        method=options.method,
        order=options.order,
        terms=options.terms,
        kernel=setup.kernel,
        h=setup.h,
        nodes=setup.nodes,
        basis=basis,
        fits=fits,
        sources=setup.sources,
        required=setup.required,
        matrix=system.matrix,
        rhs=system.rhs,
        direct=system.direct,
        timings=timings,
        family=setup.module.FAMILY,
        options=options,
        module=setup.module,
        neighbours=setup.neighbours,
        support_note=note,
    )


def corner_jumps(result: SolveResult, tolerance: float = 1e-6) -> list[str]:
    """Corners (nodes on two or more boundary parts) where the Dirichlet data of the parts meeting
    there disagree: the solution is singular at such a corner, its error falls slowly under
    refinement, and the estimate (which compares orders) does not see it."""
    scene, nodes = result.scene, result.nodes
    module_free = [p for p in scene.domain.parts if scene.domain.is_planar(p)]
    if len(module_free) < 2:
        return []
    from ..codegen.compiled_scene import dirichlet_functions, evaluate  # the data printed once per scene

    values = {}
    for part in module_free:
        for field, function in dirichlet_functions(scene, part):
            if function is not None:
                values.setdefault(field, []).append((part, function))
    warnings = []
    points = nodes.points
    tol = 1e-9 * max(1.0, float(np.ptp(points)))
    for field, entries in values.items():
        for (part_a, value_a), (part_b, value_b) in _pairs(entries):
            on_a = scene.domain.on_part(part_a, points, tol)
            on_b = scene.domain.on_part(part_b, points, tol)
            both = np.flatnonzero(on_a & on_b)
            if not both.size:
                continue
            va, vb = evaluate(value_a, points[both]), evaluate(value_b, points[both])
            scale = max(1.0, float(np.max(np.abs(np.concatenate([va, vb])))))
            jump = np.abs(va - vb) > tolerance * scale
            if jump.any():
                k = both[np.flatnonzero(jump)[0]]
                i = int(np.flatnonzero(jump)[0])
                warnings.append(
                    f"the Dirichlet data of {scene.field_names[field]!r} jump at the corner {points[k].tolist()} "
                    f"({part_a}: {va[i]:.6g}, {part_b}: {vb[i]:.6g}): the solution is singular there, its error "
                    "falls slowly under refinement, and the error estimate (which compares orders) does not see it"
                )
    return warnings


def _pairs(entries):
    for i in range(len(entries)):
        for j in range(i + 1, len(entries)):
            yield entries[i], entries[j]
