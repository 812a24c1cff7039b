"""``solve``: nodes, neighbours, local systems, assembly and the global solve of one scene."""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sps

from ..codegen.cache import as_scene, cached_module
from ..expansion.limits import MAX_ORDER
from ..options import OptionError, SolveOptions
from ..scene.errors import SceneError
from .allocator import keep_freed_memory, opted_in
from .assembly import assemble, equilibrating_scales
from .consistency import reproduction_error
from .extent import thin_axis_note
from .fictitious import with_fictitious
from .finite import check_boundary_values, check_sources
from .kernels import KERNELS, Kernel
from .linear import SolveError, solve_linear
from .local import FitProblem, FitSettings, LocalFits, LocalSystemError, ScaledBasis, local_fits
from .memory import check_solve_memory, supports_released
from .negligible import drop_negligible, row_largest, scale_rows
from .neighbours import find_neighbours
from .nodes import INTERIOR, NodeSet, uniform_grid
from .refine import available as refine_available
from .refine import refine_solution
from .result import SolveResult, l2_error_percent
from .support import check_support, default_support, local_unknowns, module_unknowns, wider_supports
from .threads import serial_blas

if TYPE_CHECKING:
    from ..scene.model import Scene


def family_for(method: str) -> str:
    """SSPH collocates the PDE on the full basis; the DTM methods build it into the basis."""
    return "ssph" if method == "ssph" else "dtm"


@dataclass
class Discretisation:
    """A scene discretised by one method: the nodes, their fits and the row-equilibrated
    global system ``matrix @ values.ravel() = rhs`` (what :func:`solve` then solves)."""

    scene: Scene
    method: str
    order: int
    terms: int | None
    kernel: Kernel
    h: float
    nodes: NodeSet
    basis: ScaledBasis
    fits: LocalFits
    sources: np.ndarray | None
    required: np.ndarray
    matrix: sps.csr_matrix
    rhs: np.ndarray
    direct: np.ndarray
    timings: dict[str, float]
    family: str = "dtm"  # the local basis: "dtm" (reduced, PDE built in) or "ssph" (full, PDE collocated)
    options: SolveOptions | None = None
    module: object = None  # the generated module
    neighbours: object = None  # the supports (Neighbourhood)
    #: the equilibrated rows in extended precision (``matrix`` is their rounding), or None
    exact_matrix: sps.csr_matrix | None = None
    support_note: str | None = None  # where the default support grew to fit every node

    @property
    def band_order(self) -> np.ndarray | None:
        """A tensor grid's node order for a banded LU of couplings within the support radius
        (:meth:`~dtmgen.runtime.nodes.Lattice.band_order`), or None (reverse Cuthill-McKee then)."""
        lattice = self.nodes.lattice
        return None if lattice is None else lattice.band_order(self.kernel.radius * self.h)


def resolve_options(
    scene: Scene, options: SolveOptions | None, nodes: NodeSet | None
) -> tuple[SolveOptions, NodeSet | None]:
    """The options of a solve (the defaults where none are given) and a node set of the caller's
    own, if any, the order defaulting to the PDE's (at least 2)."""
    if options is None:
        options = SolveOptions()
    elif not isinstance(options, SolveOptions):
        raise OptionError(
            f"options must be a SolveOptions (dtmgen.SolveOptions(method=..., order=..., spacing=...)), not "
            f"{type(options).__name__}"
        )
    if nodes is not None and not isinstance(nodes, NodeSet):
        raise OptionError(
            f"nodes= takes a NodeSet of your own, not {type(nodes).__name__}; a uniform grid of about N nodes "
            "is SolveOptions(nodes=N)"
        )
    if options.order is None:
        options = replace(options, order=max(2, max(scene.field_orders)))
    if nodes is None and options.spacing is None and options.nodes is None and not _brings_nodes(scene):
        raise OptionError("give spacing or nodes (or a node set)")
    return options, nodes


def _brings_nodes(scene: Scene) -> bool:
    from ..scene.domains import NodeCloud

    return isinstance(scene.domain, NodeCloud)


def make_nodes(scene: Scene, options: SolveOptions) -> NodeSet:
    """The node set the options ask for: on a box, a disk or a box minus a disk at one spacing, the
    uniform (or, with ``jitter``, jittered) grid; elsewhere, or where the spacing varies, the
    generated nodes (:func:`~dtmgen.runtime.nodes.generate_nodes`); a node cloud's own nodes."""
    from .nodes import Spacing, generate_nodes, is_classic

    spacing = options.spacing
    if _brings_nodes(scene) or spacing is None and options.nodes is None:
        return generate_nodes(scene, 1.0)
    if spacing is not None:
        resolved = Spacing.of(spacing, scene)
        spacing = resolved.value if resolved.constant else resolved
    classic = is_classic(scene.domain) and options.fill == "auto" and not isinstance(spacing, Spacing)
    if not classic and options.nodes is not None:
        raise OptionError(
            f"nodes (a count) sets the uniform grid of a box, a disk or a box minus a disk; a "
            f"{scene.domain.describe()['kind']} domain takes a spacing (--spacing)"
        )
    if not classic and options.jitter:
        raise OptionError(
            "jitter moves the nodes of a box's, a disk's or a plate's uniform grid; this domain's are generated"
        )
    if options.jitter:
        from .nodes import jittered_grid

        return jittered_grid(scene, spacing, options.jitter, seed=0)
    if classic:
        return uniform_grid(scene, spacing=spacing, nodes=options.nodes)
    return generate_nodes(scene, spacing, seed=options.seed, fill=options.fill)


@dataclass
class Setup:
    """What a discretisation needs before its local fits: the scene, its options and generated
    module, the nodes (with the fictitious layer of fourth-order equations), the kernel and
    smoothing length, the supports, the known functions' transforms at each node (``sources``,
    evaluated at ``at``: a fictitious node takes its boundary node's position) and which nodes'
    fits enter the global system (``required``). The linear solve fits once; Newton's method
    refits every iteration from the same setup (:mod:`dtmgen.drivers.newton`)."""

    scene: Scene
    options: SolveOptions
    module: object
    nodes: NodeSet
    at: np.ndarray
    kernel: Kernel
    h: float
    neighbours: object
    sources: np.ndarray | None
    required: np.ndarray
    timings: dict[str, float]
    started: float = 0.0  # perf_counter() when the setup began (the solve's total time counts from it)
    support_chosen: bool = False  # the kernel parameter and h factor are the default support's (support.py)
    #: (N,) each node's spacing over the node set's, where it varies (its support and kernel scale with it)
    ratio: np.ndarray | None = None
    #: ``(nodes, {part: data})``: the boundary data checked at these nodes, which the assembly takes
    boundary_data: tuple | None = None

    @property
    def nonlinear(self) -> bool:
        return is_nonlinear(self.module)

    def fit_problem(self, basis: ScaledBasis, **changes) -> FitProblem:
        """What the local fits of this setup are made of, in ``basis`` (any field changed by
        ``changes``: another module, no sources, ...)."""
        problem = FitProblem(
            self.module,
            basis,
            self.nodes.points,
            self.neighbours,
            self.kernel,
            self.h,
            self.sources,
            self.required,
            scale=self.ratio,
            lattice=self.nodes.lattice,
        )
        return replace(problem, **changes) if changes else problem

    def with_support(self, parameter: float, h_factor: float) -> Setup:
        """The same setup with another kernel parameter and smoothing length (new supports)."""
        kernel = Kernel.make(self.options.kernel, parameter)
        h = h_factor * self.nodes.spacing
        if self.ratio is None:
            neighbours = find_neighbours(self.nodes.points, kernel.radius * h, self.nodes.lattice)
        else:
            from .neighbours_varying import varying_neighbours

            neighbours = varying_neighbours(self.nodes.points, kernel.radius * h * self.ratio)
        return replace(self, kernel=kernel, h=h, neighbours=neighbours)


def is_nonlinear(module) -> bool:
    """Whether a generated module holds nonlinear relations (solved by Newton's method)."""
    return hasattr(module, "relation_residuals")


def prepare(
    scene: Scene | str,
    options: SolveOptions | None = None,
    *,
    nodes: NodeSet | None = None,
    keep: tuple[str, ...] = (),
    neighbours=None,
    known: tuple[tuple, np.ndarray] | None = None,
    supports=None,
) -> Setup:
    """Everything of a discretisation up to the local fits (:class:`Setup`); ``keep`` names
    parameters of a nonlinear scene that stay arguments of the generated functions
    (continuation). ``neighbours``: supports found before on the same nodes, taken where their
    radius is this setup's (the error estimate's higher orders). ``known``: the known functions'
    transforms evaluated before on the same nodes by another order's module of the same scene,
    ``(its SOURCES, its sources (N, n_s))``: this module's columns are taken from them where all
    are there (the error estimate's lower reference), else evaluated. ``supports``: a function
    ``(nodes, radius, module) -> Neighbourhood or None`` whose supports stand for the search's
    within ``radius`` where it gives them (the error estimate's nearest supports on a lattice)."""
    if opted_in():  # a process-wide setting: only where the program asked for it (allocator.py)
        keep_freed_memory()
    timings: dict[str, float] = {}
    tick = started = time.perf_counter()
    scene = as_scene(scene)
    timings["scene"] = time.perf_counter() - tick  # loading and parsing a scene file (0 for a Scene)
    options, node_set = resolve_options(scene, options, nodes)
    method, order, terms, kernel = options.method, options.order, options.terms, options.kernel
    family = options.family or family_for(method)
    if order > MAX_ORDER:
        raise OptionError(f"order {order} is above {MAX_ORDER}, the highest order dtmgen generates; lower the order")
    # what can be checked before generating (a high order can take seconds of symbolic work)
    _check_support(
        kernel,
        scene.dimension,
        local_unknowns(scene, order, terms, family),
        len(scene.field_names),
        options.rho,
        options.h_factor,
        order,
    )
    tick = time.perf_counter()
    if keep:
        module = cached_module(scene, order, terms, family, keep=keep)
    else:
        module = cached_module(scene, order, terms, family)
    timings["generate"] = time.perf_counter() - tick

    varying = hasattr(module, "constraint_rows") or is_nonlinear(module)
    if varying and method in ("dtm1", "dtm2"):
        what = "nonlinear equations" if is_nonlinear(module) else "coordinate-dependent coefficients"
        raise LocalSystemError(
            f"{method} does not support {what} (its formulation moves derivatives "
            "between the data and the kernel, which a node-dependent expansion does not commute with); "
            "use --method dtm3, dtm4 or ssph"
        )

    if options.precision == "extended" and method in COUPLED_ROWS:
        raise OptionError(f"--precision extended supports ssph, dtm3 and dtm4, not {method}")
    if node_set is None:  # before any node or support array is made (runtime/memory.py)
        check_solve_memory(scene, options, module)
    tick = time.perf_counter()
    node_set = make_nodes(scene, options) if node_set is None else node_set
    if node_set.local_spacing is not None and max(scene.conditions_needed) > 1:
        raise OptionError(
            "a fourth-order equation needs one spacing (a number): its fictitious nodes sit one spacing out"
        )
    node_set = with_fictitious(scene, node_set)  # fourth-order equations: a layer outside the boundary
    if node_set.fictitious_count and method == "dtm2":
        raise LocalSystemError(
            "dtm2 estimates derivatives at every neighbour from the neighbour's own fit, and the fictitious nodes "
            "a fourth-order equation needs outside the boundary have no reliable fit; use --method dtm3, dtm4 or ssph"
        )
    if kernel in KERNELS:  # a default support wide enough for the order (support.py); explicit values stay
        unknowns = module_unknowns(module)
        fields = len(module.FIELDS)
        parameter, h_factor = default_support(kernel, scene.dimension, unknowns, fields, options.rho, options.h_factor)
    else:
        parameter, h_factor = options.rho, 1.0 if options.h_factor is None else options.h_factor
    ker = Kernel.make(kernel, parameter)
    h = h_factor * node_set.spacing
    ratio = _spacing_ratio(node_set, method, module, scene)
    nb = None if ratio is not None or supports is None else supports(node_set, ker.radius * h, module)
    if nb is None and ratio is not None:
        from .neighbours_varying import varying_neighbours

        nb = varying_neighbours(node_set.points, ker.radius * h * ratio)
    elif nb is None and neighbours is not None and _same_supports(neighbours, node_set, ker.radius * h):
        nb = neighbours
    elif nb is None:
        nb = find_neighbours(node_set.points, ker.radius * h, node_set.lattice)
    timings["neighbours"] = time.perf_counter() - tick

    # known functions are evaluated in the domain: a fictitious node (whose own fit no row uses) takes its
    # boundary node's position for them
    at = node_set.points
    if node_set.fictitious_count:
        at = np.vstack([node_set.points[: node_set.real_count], node_set.points[node_set.parent]])
    sources = _known_columns(module, known, len(at))
    if sources is None and hasattr(module, "source_coefficients"):
        with np.errstate(all="ignore"):  # a non-finite datum is named by check_sources, not warned about by numpy
            sources = module.source_coefficients(*at.T)
    check_sources(scene, module, sources, at)  # runtime/finite.py: a non-finite datum named, not a NaN solve
    boundary_data = (node_set, check_boundary_values(scene, module, node_set))
    required = fit_used(module, node_set)
    chosen = kernel in KERNELS and options.rho is None and options.h_factor is None
    parts = (scene, options, module, node_set, at, ker, h, nb, sources, required, timings, started, chosen, ratio)
    return Setup(*parts, boundary_data=boundary_data)


@lru_cache(maxsize=256)
def _check_support(kernel: str, dimension: int, unknowns: int, fields: int, rho, h_factor, order: int) -> None:
    """:func:`~dtmgen.runtime.support.check_support` (a function of these numbers alone) once per
    set of them: a refusal raises every time, a support that passes is not counted again."""
    check_support(kernel, dimension, unknowns, fields, rho, h_factor, order)


def _known_columns(module, known, count: int) -> np.ndarray | None:
    """This module's source columns taken from ``known = (SOURCES, sources)`` of another module
    of the same scene on the same ``count`` nodes, or None (not given, not all there)."""
    if known is None or not hasattr(module, "source_coefficients"):
        return None
    names, values = known
    column = {tuple(name): j for j, name in enumerate(names)}
    wanted = [column.get(tuple(name)) for name in module.SOURCES]
    if values is None or len(values) != count or any(j is None for j in wanted):
        return None
    return values[:, wanted]


def _same_supports(neighbours, nodes: NodeSet, radius: float) -> bool:
    """Whether supports found before serve these nodes at this radius (the same count and radius)."""
    return len(neighbours.index) == nodes.count and abs(neighbours.radius - radius) <= 1e-12 * radius


def _spacing_ratio(nodes: NodeSet, method: str, module, scene: Scene) -> np.ndarray | None:
    """Each node's spacing over the node set's where the density varies (None where it is one
    spacing); refused where the method or the equations do not take it."""
    if nodes.local_spacing is None:
        return None
    if method in COUPLED_ROWS or is_nonlinear(module) or hasattr(module, "constraint_rows"):
        raise OptionError(
            f"a varying spacing is supported for linear constant-coefficient scenes with dtm3, dtm4 and ssph; "
            f"{method} on {scene.name!r} needs one spacing (a number)"
        )
    ratio = np.ones(nodes.count)
    ratio[: len(nodes.local_spacing)] = nodes.local_spacing / nodes.spacing
    return ratio


@serial_blas()
def discretise(
    scene: Scene | str,
    options: SolveOptions | None = None,
    *,
    nodes: NodeSet | None = None,
    setup: Setup | None = None,
    products_only: bool = False,
) -> Discretisation:
    """Nodes, neighbours, local fits and the assembled global system of a scene (options as in
    :func:`solve`, or a prepared ``setup``); ``timings`` holds scene, generate, neighbours, kernel,
    local_solve, assembly. ``products_only``: a matrix for products only (its rows' entries
    unsorted, :func:`~dtmgen.runtime.assembly.assemble`'s ``canonical=False``; ``sum_duplicates()``
    makes it canonical)."""
    if setup is None:
        setup = prepare(scene, options, nodes=nodes)
    if setup.scene.eigenvalue is not None:
        raise SceneError(
            f"scene {setup.scene.name!r} is an eigenproblem (its eigenvalue is {setup.scene.eigenvalue}): "
            "find its eigenvalues with `dtmgen eigen` (dtmgen.eigen); a steady solve needs a value for it"
        )
    if setup.nonlinear:
        raise SolveError(
            f"scene {setup.scene.name!r} is nonlinear: its fields appear in products or inside functions, so one "
            "linear solve cannot solve it; use dtmgen.solve (or `dtmgen solve`), which runs Newton's method "
            "(dtmgen.drivers.newton)"
        )
    tick = time.perf_counter()
    setup, basis, fits, support_note = fitted(setup)
    scene, options, module, node_set = setup.scene, setup.options, setup.module, setup.nodes
    method, order, terms = options.method, options.order, options.terms
    ker, h, nb, sources, required, timings = (
        setup.kernel,
        setup.h,
        setup.neighbours,
        setup.sources,
        setup.required,
        setup.timings,
    )
    tick_assembly = time.perf_counter()
    extended = extended_precision(scene, options, method)
    checked = setup.boundary_data  # evaluated once, for the check and the rows
    system = assemble(
        module,
        basis,
        node_set,
        nb,
        fits,
        sources,
        scene.conditions_needed,
        extended_h=h if extended else None,
        canonical=not products_only,
        boundary_data=checked[1] if checked is not None and checked[0] is node_set else None,
        equilibrate=not extended and not products_only,  # written equilibrated and pruned
    )
    exact_matrix = None
    if system.scale is not None:
        matrix, scale = system.matrix, system.scale
    else:
        matrix, scale = equilibrate_rows(system.matrix, len(scene.field_names), in_place=True)  # kept only scaled
        if extended:  # the extended rows stay for the refinement; the solver factors their rounding
            exact_matrix, matrix = matrix, matrix.astype(np.float64)
        drop_negligible(matrix)
    timings["assembly"] = time.perf_counter() - tick_assembly
    timings["assemble"] = time.perf_counter() - tick  # kernel + local_solve + assembly
    return Discretisation(
        scene,
        method,
        order,
        terms,
        ker,
        h,
        node_set,
        basis,
        fits,
        sources,
        required,
        matrix,
        system.rhs * scale,
        system.direct,
        timings,
        module.FAMILY,
        options,
        module,
        nb,
        exact_matrix,
        support_note,
    )


def fitted(setup: Setup) -> tuple[Setup, ScaledBasis, LocalFits, str | None]:
    """The scaled basis and the local fits of every node of a prepared setup (what
    :func:`discretise` assembles; the eigen driver assembles its pencil from them), with the setup
    they were made on (its support may have grown: :func:`_fits_within_support`) and a note where it
    did; their seconds go into ``setup.timings`` (``kernel``, ``local_solve``)."""
    local_times: dict[str, float] = {}
    setup, basis, fits, note = _fits_within_support(setup, local_times)
    setup.timings["kernel"] = local_times.get("kernel", 0.0)
    setup.timings["local_solve"] = local_times.get("local_solve", 0.0)
    return setup, basis, fits, note


def _fits_within_support(setup: Setup, local_times: dict) -> tuple[Setup, ScaledBasis, LocalFits, str | None]:
    """The local fits of a setup, with the setup they were made on and a note where its support
    changed. A fit refused for its conditioning is refitted on the wider supports of
    :func:`~dtmgen.runtime.support.wider_supports`: the default support climbs its ladder to the
    first step that fits every node (noted in the result); a support the user gave stays, and the
    refusal names the first wider one that fits (checked here, not guessed)."""
    try:
        return (setup, *_fit(setup, local_times), None)
    except LocalSystemError as exc:
        if not exc.support_limited or setup.nodes.count > ADVICE_NODE_LIMIT:
            _add_thin_axis(exc, setup)
            raise
        first = exc
    h_factor = setup.h / setup.nodes.spacing
    name = setup.kernel.spec.parameter  # "rho" or "d"
    for parameter, hf in wider_supports(setup.options.kernel, setup.kernel.parameter, h_factor, setup.support_chosen):
        trial = setup.with_support(parameter, hf)
        try:
            basis, fits = _fit(trial, local_times)
        except LocalSystemError as exc:
            if not exc.support_limited:
                raise
            continue
        if setup.support_chosen:
            note = (
                f"the default support grew to {name} = {parameter:g}, h = {hf:g} x spacing: at {name} = "
                f"{setup.kernel.parameter:g}, h = {h_factor:g} x spacing {_refused_node(first)}"
            )
            return trial, basis, fits, note
        option = "--h-factor" if parameter == setup.kernel.parameter else f"--{name.replace('d', 'shape-d')}"
        raise LocalSystemError(
            f"{first}; {option} {hf if option == '--h-factor' else parameter:g} fits every node (checked)"
        ) from None
    _add_thin_axis(first, setup)
    raise first


def _add_thin_axis(exc: LocalSystemError | SolveError, setup: Setup) -> None:
    """Append to ``exc``'s message the note of :func:`~dtmgen.runtime.extent.thin_axis_note` where
    the nodes lie in too few rows along an axis for the order (a refusal a finer spacing may cure);
    the exception itself, its type, attributes and traceback stay."""
    nodes = setup.nodes
    if nodes.local_spacing is not None:
        return
    coordinates = getattr(setup.module, "COORDINATES", ())
    note = thin_axis_note(nodes.real().points, nodes.spacing, int(setup.module.ORDER), coordinates)
    if note is not None:
        exc.args = (f"{exc}; {note}", *exc.args[1:])


#: Above this many nodes a refused fit is not refitted on wider supports (each try is the whole local work).
ADVICE_NODE_LIMIT = 200_000


def _refused_node(exc: LocalSystemError) -> str:
    """``node 420 at [0.0, 1.0] had condition number 1.19e+12`` from a conditioning refusal."""
    text = str(exc)
    start, end = text.find("node "), text.find(" (limit")
    return text[start:end].replace("has condition", "had condition") if 0 <= start < end else text


def _fit(setup: Setup, local_times: dict) -> tuple[ScaledBasis, LocalFits]:
    basis = ScaledBasis.from_module(setup.module, setup.h, setup.at, setup.sources, setup.required)
    fits = local_fits(setup.fit_problem(basis), FitSettings.of(setup.options), timings=local_times)
    return basis, fits


#: Methods whose rows mix data and kernel derivatives instead of applying one fit each: their
#: rows have no basis to reproduce, and stay in double precision.
COUPLED_ROWS = ("dtm1", "dtm2")


def extended_precision(scene: Scene, options: SolveOptions, method: str) -> bool:
    """Whether the global rows are built in extended precision (``options.precision``; ``auto``:
    for equations of fourth order and above, whose round-off floor it lowers, where ``longdouble``
    is wider than double). Never for :data:`COUPLED_ROWS` (``extended`` with them is refused by
    :func:`prepare`)."""
    if options.precision == "double" or method in COUPLED_ROWS:
        return False
    if not refine_available():
        if options.precision == "extended":
            warnings.warn(
                "numpy's longdouble is no wider than double on this machine: --precision extended runs in double",
                stacklevel=3,
            )
        return False
    return options.precision == "extended" or max(scene.conditions_needed, default=1) > 1


@serial_blas()
def solve(
    scene: Scene | str,
    options: SolveOptions | None = None,
    *,
    nodes: NodeSet | None = None,
    setup: Setup | None = None,
    keep_solver: bool = False,
) -> SolveResult:
    """Solve a linear scene with one of ``ssph, dtm1, dtm2, dtm3, dtm4`` (see docs/methods.md).

    The options are a :class:`~dtmgen.options.SolveOptions` (``method``, ``order``, ``spacing`` or
    ``nodes``, ``kernel``, ``rho``, ``h_factor``, ``jitter``, ``local_solve``, ``solver``, ...);
    ``nodes`` here is a :class:`~dtmgen.runtime.nodes.NodeSet` of the caller's own.
    ``family`` picks the local basis: ``dtm`` (reduced, PDE built in; default for the DTM
    methods) or ``ssph`` (full Taylor basis, PDE collocated; default for ssph).
    ``share_patterns=False`` fits every node at its own offsets instead of sharing one operator
    among nodes with the same neighbour pattern (slower; differs at the round-off level). A
    prepared ``setup`` (:func:`prepare`) replaces the scene and options. ``keep_solver``: the
    result keeps, in ``extra["_reuse"]``, what a solve of another order on the same nodes can
    reuse (the global solve's preconditioner, all nodal values, the supports: the error estimate's)."""
    if setup is None:
        setup = prepare(scene, options, nodes=nodes)
    start = setup.started
    d = discretise(scene, setup=setup)
    options = d.options
    solver, residual_tolerance = options.solver, options.residual_tolerance
    timings = d.timings
    consistency = fit_consistency(d)  # before the global solve, which a large solve makes without the supports
    with supports_released(setup, d):  # the peak of a large solve's memory: runtime/memory.py
        tick = time.perf_counter()
        try:
            linear = solve_linear(
                d.matrix,
                d.rhs,
                solver,
                tol=min(1e-10, residual_tolerance / 100),
                fields=d.basis.fields,
                family=d.family,
                band_order=d.band_order,
                derivative_order=max(d.scene.field_orders),
            )
        except SolveError as exc:
            _add_thin_axis(exc, setup)
            raise
        if d.exact_matrix is not None:  # residuals in extended precision, corrections by the same factors
            linear = refine_solution(d.exact_matrix, d.rhs, linear)
        timings["solve"] = time.perf_counter() - tick
        if not keep_solver:  # the preconditioner (an AMG hierarchy, LU factors) goes before the supports return
            linear = replace(linear, resolve=None, precondition=None)
    if not linear.backward_error <= residual_tolerance:
        raise SolveError(
            f"the global solve's backward error {linear.backward_error:.3g} (relative residual "
            f"{linear.residual:.3g}) exceeds {residual_tolerance:g}; the system is ill-posed"
        )
    values = linear.values.reshape(d.nodes.count, d.basis.fields)
    coefficients = _coefficients(d.basis, d.fits, values, d.sources)
    timings["total"] = time.perf_counter() - start
    result = result_of(d, linear, values, coefficients, consistency=consistency)
    if keep_solver:
        result.extra["_reuse"] = {
            "precondition": linear.precondition,
            "values": linear.values,
            "neighbours": d.neighbours,
            "family": d.family,
        }
    return result


def fit_consistency(d: Discretisation) -> float | None:
    """The local fits' polynomial reproduction error (:func:`~dtmgen.runtime.consistency.reproduction_error`)."""
    return reproduction_error(d.module, d.basis, d.fits, d.nodes.points, d.neighbours, d.h, d.required)


def result_of(
    d: Discretisation, linear, values: np.ndarray, coefficients: np.ndarray, *, consistency=None
) -> SolveResult:
    """The result of a solved discretisation (nodal ``values (N, F)``, physical local
    ``coefficients``), with the checks every result carries: the method's range, the fits'
    polynomial reproduction (``consistency``, checked here where not given: :func:`fit_consistency`),
    the global solve's accuracy bound and an all-Dirichlet node set."""
    options, method, order, terms, timings = d.options, d.method, d.order, d.terms, d.timings
    real = d.nodes.real_count  # fictitious nodes (fourth-order equations) are not part of the result
    result = SolveResult(
        d.scene,
        method,
        order,
        terms,
        d.kernel,
        d.h,
        d.nodes.real(),
        values[:real],
        coefficients[:real],
        d.basis.exponents,
        float(np.max(d.fits.condition[d.required])) if d.required.any() else 1.0,
        linear.residual,
        timings,
    )
    result.extra["_direct"] = d.direct.reshape(d.nodes.count, d.basis.fields)[:real]
    result.extra["options"] = options.as_dict()
    result.extra["h_factor"] = d.h / d.nodes.spacing
    if d.support_note:
        result.extra["support_note"] = d.support_note
    if d.nodes.fictitious_count:
        result.extra["fictitious_nodes"] = int(d.nodes.fictitious_count)
    result.extra["warnings"] = method_warnings(method, order, d.nodes)
    if consistency is None:
        consistency = fit_consistency(d)
    result.extra["consistency_error"] = consistency
    # a consistent fit reproduces to about its condition times the rounding: an ill-conditioned one
    # is reported as such by its condition number, not as inconsistent
    limit = max(CONSISTENCY_LIMIT, 100 * np.finfo(float).eps * result.max_local_condition)
    if consistency is not None and consistency > limit:
        result.extra["warnings"].append(
            f"the local fits do not reproduce the functions their expansion carries (largest error {consistency:.2g}, "
            f"rounding would give about 1e-12): {method} is inconsistent here, its error need not vanish under "
            "refinement; use dtm3 or dtm4"
        )
    if linear.condition is not None and linear.condition * linear.backward_error > SOLVE_ACCURACY_LIMIT:
        result.extra["warnings"].append(
            f"the global solve may have lost accuracy: condition {linear.condition:.3g} times backward error "
            f"{linear.backward_error:.3g} bounds the relative error of the solution by "
            f"{linear.condition * linear.backward_error:.3g}; a better-conditioned configuration (fewer nodes at a "
            "higher order, a smaller h factor) helps"
        )
    if np.all(result.extra["_direct"]):
        result.extra["warnings"].append(
            "every node is a boundary node with a Dirichlet condition; nothing was solved: refine the spacing"
        )
    result.extra["global_condition"] = linear.condition
    result.extra["backward_error"] = linear.backward_error
    result.extra["solver"] = linear.solver
    result.extra["iterations"] = linear.iterations
    result.extra["solver_fallback"] = linear.fallback
    result.extra["precision"] = "double" if d.exact_matrix is None else "extended"
    result.extra["refinement_steps"] = linear.refinement_steps
    result.l2_error_percent = l2_error_percent(result)
    return result


#: A fit's polynomial reproduction error above which the result warns (rounding gives 1e-16 to
#: 1e-10 on the shipped scenes, DTM-I 0.2 on poisson2d), or 100 times the rounding times the largest
#: local condition number if that is more.
CONSISTENCY_LIMIT = 1e-7
#: Condition times backward error above which the result warns (a bound on the relative error the
#: global solve itself may add).
SOLVE_ACCURACY_LIMIT = 1e-6


def method_warnings(method: str, order: int, nodes: NodeSet) -> list[str]:
    """Where a method runs outside what it is consistent for (measured: docs/stability.md,
    docs/verification.md). DTM-I and DTM-II stay for the thesis's tables."""
    warnings = []
    if method == "dtm1":
        warnings.append(
            "dtm1 (DTM-I) is not consistent: its reading of Eq. 4.14-4.21 leaves an error that does not vanish "
            "under refinement (a quadratic solution comes out 0.9 % wrong on a grid), so its errors can grow as the "
            "nodes are refined; it is kept for the thesis's tables: use dtm3 or dtm4"
        )
    if method == "dtm2" and nodes.lattice is None:
        warnings.append(
            "dtm2 (DTM-II) does not converge on scattered nodes (its neighbour-derivative estimates amplify the "
            "truncation error: 88 / 6.5 / 11.8 % on 10 %-jittered grids that dtm3 solves to 1.4 / 0.37 / 0.094 %); "
            "use dtm3 or dtm4"
        )
    elif method == "dtm2" and order > 4:
        warnings.append(
            f"dtm2 (DTM-II) converges erratically above order 4 (observed rates 3.75, 2.70, 9.17 at order 6); "
            f"order {order}: use dtm3 or dtm4"
        )
    return warnings


def equilibrate_rows(
    matrix: sps.spmatrix, fields: int = 1, in_place: bool = False
) -> tuple[sps.csr_matrix, np.ndarray]:
    """Rows scaled to a largest magnitude of one, and the scale factors (a new CSR matrix, or
    ``matrix`` itself, a CSR matrix, rescaled with ``in_place=True``).

    Traction rows carry E0 / (1 - nu0^2) beside unit Dirichlet rows; scaling leaves the solution
    unchanged and makes the condition estimate and the residual meaningful. An empty row (a
    degenerate local fit) is an error naming its node. Rows are scaled a block at a time, so no
    temporary is as large as the matrix."""
    matrix = matrix if in_place and sps.isspmatrix_csr(matrix) else sps.csr_matrix(matrix)
    scale = equilibrating_scales(row_largest(matrix), fields)
    data = matrix.data if in_place else np.empty_like(matrix.data)
    scale_rows(matrix, scale, data, _ROW_BLOCK)
    if in_place:
        return matrix, scale
    return sps.csr_matrix((data, matrix.indices, matrix.indptr), shape=matrix.shape), scale  # the pattern is shared


_ROW_BLOCK = 1 << 16  # rows scaled at a time by equilibrate_rows


def fit_used(module, nodes: NodeSet) -> np.ndarray:
    """Nodes whose local fit enters the global system: all but those where every field is
    set directly by a Dirichlet row, and the fictitious nodes (their rows use their boundary node's fit)."""
    used = nodes.part == INTERIOR
    for p_index, part in enumerate(nodes.parts):
        kinds = module.BOUNDARY_KIND[part]
        index = module.BOUNDARY_INDEX[part]
        natural = any(k != "dirichlet" for k, i in zip(kinds, index, strict=True) if not any(i))
        if natural:
            used |= nodes.part == p_index
    return used


def _coefficients(basis: ScaledBasis, fits: LocalFits, values, sources) -> np.ndarray:
    free = fits.apply(values)
    F, ne = basis.fields, len(basis.exponents)
    if basis.per_node:
        scaled = (basis.reduction.reshape(len(free), F * ne, -1) @ free[:, :, None])[..., 0]
        if basis.node_known is not None:
            scaled += basis.node_known.reshape(len(free), -1)
        return scaled * basis.unscale[None, :]
    scaled = free @ basis.reduction.reshape(F * ne, -1).T  # BLAS, not einsum
    if basis.known is not None and sources is not None:
        scaled += sources @ basis.known.reshape(F * ne, -1).T
    return scaled * basis.unscale[None, :]
