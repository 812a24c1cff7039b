"""Newton's method for nonlinear scenes, on the linear discretisation of the runtime.

A nonlinear scene's generated module holds the local relations ``r(c_i) = 0`` of each node's
Taylor coefficients ``c_i`` (the DTM theorems for products and composite functions, Th. 5, 12,
14-16, applied to the equation on the local series) and their exact Jacobian ``J(c_i)``. One
Newton step linearises them about the current local coefficients, ``J(c_i) dc = -r(c_i)``, which
is a linear problem whose coefficients vary from node to node, and solves it with the machinery
of coordinate-dependent coefficients:

* ``dtm`` family (dtm3, dtm4): the linearised relations are solved for the dependent
  coefficients (:func:`~dtmgen.runtime.elimination.eliminate`: ``dc = R_i da + k_i``), so node
  ``i`` carries the expansion ``c = R_i a + (c_i - R_i a_i + k_i)`` in its free coefficients ``a``;
  the fits of that node-dependent expansion (:mod:`~dtmgen.runtime.varying`) and the global rows
  (``T_i = u_i(x_i)`` and the boundary rows) give the new nodal values. For dtm3 (square moment fits) this is
  Newton's method on the whole discrete system, nodal values and local coefficients together;
  for dtm4 (least-squares fits) it is the Gauss-Newton method of the nonlinear least-squares
  fits, whose fixed point is the nonlinear fit and whose convergence is fast where the fits'
  residuals are small (docs/nonlinear.md measures both).
* ``ssph`` family: the fits are the linear full-basis fits of every iteration; the collocated PDE
  rows are linearised, ``J_0(c_i) c_new = J_0(c_i) c_i - r_0(c_i)``.

The residual that decides convergence is the largest relation residual of the nodes that enter
the global system, row ``k`` scaled by ``h^(|k| + q)`` (``q`` the equation's order: what the
relation is in the scaled coefficients) and divided by ``max(1, |T|_inf)``; Newton stops when it
is below ``newton_tol`` after a full step that changed the nodal values by at most
:data:`STEP_TOLERANCE` relative to ``max(1, |T|_inf)``. Each step is damped by
a backtracking line search on that residual; a step that cannot lower it, a residual that is not
finite, or ``max_newton`` steps without convergence is a :class:`NewtonError` that names the
iteration, the residual history and what to try.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import sympy as sp

from ..options import OptionError, SolveOptions
from ..runtime.assembly import assemble
from ..runtime.elimination import eliminate
from ..runtime.linear import LinearSolve, SolveError, solve_linear
from ..runtime.local import FitSettings, LocalSystemError, ScaledBasis, local_fits
from ..runtime.negligible import drop_negligible
from ..runtime.nodes import INTERIOR, NodeSet
from ..runtime.offsets import known_offsets
from ..runtime.result import numeric_function
from ..runtime.solver import (
    Discretisation,
    Setup,
    SolveResult,
    _coefficients,
    equilibrate_rows,
    prepare,
    result_of,
)
from ..runtime.threads import serial_blas
from ..runtime.varying import regular_nodes
from ..scene.errors import SceneError
from ..scene.expressions import Namespace, parse_expression
from ..scene.model import Scene

#: Smallest damping of a step before the line search gives up.
SMALLEST_STEP = 2.0**-10
#: Armijo's sufficient decrease.
DECREASE = 1e-4
#: The largest relative change of the nodal values in the last step at convergence: with the residual
#: below ``newton_tol`` alone, the iterate is only as accurate as the residual times the condition of
#: the discrete problem (Burgers at nu = 0.1, order 8: 1.4e-6 % left); one more quadratically
#: converging step leaves about the square of this.
STEP_TOLERANCE = 1e-9
#: A residual below which a step that cannot lower it further counts as converged at the rounding
#: floor (the fits' condition times the rounding), with a note in the result.
ROUNDING_FLOOR = 1e-7


class NewtonError(SolveError):
    """Newton's method did not converge; the message names the iteration, the residual history
    and what to try. ``history`` holds the residuals."""

    def __init__(self, message: str, history: list[float]):
        super().__init__(message)
        self.history = list(history)


ADVICE = (
    "try a parameter continuation towards this problem (`dtmgen continue`), an initial guess closer to the "
    "solution (--initial, or the scene's [guess] table), another method (dtm4 converges where dtm3's moment fits "
    "are ill-conditioned), a finer node set or a lower order"
)


@dataclass
class Linearisation:
    """One Newton step's linear problem about local coefficients ``c`` (physical, ``(N, F n_e)``):
    its basis and fits, the row-equilibrated global system and, in continuation, the right-hand
    side of a unit change of the parameter (``rhs_parameter``) with its parts of the expansion."""

    basis: ScaledBasis
    fits: object
    matrix: object
    rhs: np.ndarray
    direct: np.ndarray
    rhs_parameter: np.ndarray | None = None
    offset_parameter: np.ndarray | None = None  # (N, n_free)
    known_parameter: np.ndarray | None = None  # (N, F, n_e) scaled

    def coefficients(self, values: np.ndarray, change: float = 0.0) -> np.ndarray:
        """Physical local coefficients ``(N, F n_e)`` of nodal values ``(N, F)`` (and a parameter
        change, in continuation)."""
        c = _coefficients(self.basis, self.fits, values, None)
        if change and self.offset_parameter is not None:  # the parameter's part: its offsets and known part
            N = len(values)
            reduction = self.basis.reduction.reshape(N, -1, self.basis.n_free)
            scaled = np.einsum("nck,nk->nc", reduction, change * self.offset_parameter)
            c += (scaled + change * self.known_parameter.reshape(N, -1)) * self.basis.unscale[None, :]
        return c


class NonlinearProblem:
    """A nonlinear scene on one node set: its residual, its initial iterate and the linear
    problem of a Newton step. ``parameter`` names a scene parameter the generated functions take
    as an argument (continuation); its value is ``value`` in each call. ``linearisations`` counts
    the calls of :meth:`linearise` so far, ``linear_solves`` the solves of their linear problems
    (:meth:`solve_step`, continuation's bordered solves, each a sparse LU there)."""

    def __init__(self, setup: Setup, parameter: str | None = None):
        if not setup.nonlinear:
            raise ValueError("NonlinearProblem needs a module with nonlinear relations")
        self.setup = setup
        self.module = m = setup.module
        self.parameter = parameter
        self.family = m.FAMILY
        self.exponents = np.asarray(m.EXPONENTS)
        self.F, self.ne = len(m.FIELDS), len(self.exponents)
        self.scale = np.tile(setup.h ** self.exponents.sum(axis=1).astype(float), self.F)
        nodes = setup.nodes
        index = np.asarray(m.CONSTRAINT_INDEX).reshape(len(m.CONSTRAINT_INDEX), -1).sum(axis=1)
        q = max(setup.scene.field_orders)
        weight = setup.h ** (index + q).astype(float)
        if self.family == "dtm":
            self.rows = np.asarray(m.PIVOT_ROWS)
            self.checked = np.flatnonzero(setup.required)
        else:
            self.rows = np.array([r for r, idx in enumerate(m.CONSTRAINT_INDEX) if not any(idx)])
            self.checked = np.flatnonzero(nodes.part == INTERIOR)
        self.weight = weight[self.rows]
        self.coords = setup.at.T
        self._fixed_fits = None
        self._ssph_basis = None
        self.linearisations = 0
        self.linear_solves = 0

    # -- the residual ------------------------------------------------------------------------
    def _args(self, ids, c, value):
        coords = tuple(x[ids] for x in self.coords)
        return (*coords, c[ids]) + (() if self.parameter is None else (value,))

    def residual(self, values: np.ndarray, c: np.ndarray, value: float | None = None) -> float:
        """The scaled largest relation residual (module docstring)."""
        ids = self.checked
        if not ids.size:
            return 0.0
        with np.errstate(all="ignore"):
            r = self.module.relation_residuals(*self._args(ids, c, value))[:, self.rows] * self.weight
            size = max(1.0, float(np.max(np.abs(values)))) if values.size else 1.0
            worst = float(np.max(np.abs(r))) / size
        return worst if np.isfinite(worst) else float("inf")

    # -- the first iterate -----------------------------------------------------------------------
    def initial(self, guesses: dict[int, sp.Expr]) -> tuple[np.ndarray, np.ndarray]:
        """Nodal values ``(N, F)`` and local coefficients of the first iterate: each field's guess
        and its Taylor coefficients about every node (zero for a field without one)."""
        nodes = self.setup.nodes
        coords = self.setup.scene.coordinates
        values = np.zeros((nodes.count, self.F))
        c = np.zeros((nodes.count, self.F * self.ne))
        points = nodes.points
        for f, expr in guesses.items():
            if expr == 0:
                continue
            for e, exponent in enumerate(self.exponents):
                derivative = expr
                for axis, power in enumerate(exponent):
                    if power:
                        derivative = sp.diff(derivative, coords[axis], int(power))
                factor = float(np.prod([sp.factorial(int(p)) for p in exponent]))
                numbers = np.broadcast_to(
                    np.asarray(numeric_function(derivative, coords)(*points.T), dtype=float), len(points)
                )
                c[:, f * self.ne + e] = numbers / factor
            values[:, f] = c[:, f * self.ne]
        if not np.all(np.isfinite(c)):
            raise SceneError("the initial guess is not finite at every node; give one defined on the whole domain")
        return values, c

    def from_result(self, result: SolveResult) -> tuple[np.ndarray, np.ndarray]:
        """The first iterate from a result on the same nodes: its nodal values, and its local
        coefficients where its expansion has them (zero for the higher-degree ones)."""
        values = np.array(result.values, dtype=float)
        c = np.zeros((len(values), self.F * self.ne))
        place = {tuple(e): i for i, e in enumerate(self.exponents)}
        ne_old = len(result.exponents)
        for j, exponent in enumerate(result.exponents):
            i = place.get(tuple(exponent))
            if i is not None:
                for f in range(self.F):
                    c[:, f * self.ne + i] = result.coefficients[:, f * ne_old + j]
        return values, c

    # -- one Newton step's linear problem -------------------------------------------------------
    def linearise(self, c: np.ndarray, value: float | None = None, with_parameter: bool = False) -> Linearisation:
        self.linearisations += 1
        s, m = self.setup, self.module
        all_ids = np.arange(s.nodes.count)
        args = self._args(all_ids, c, value)
        with np.errstate(all="ignore"):
            jacobian = m.relation_jacobian(*args)
            residual = m.relation_residuals(*args)
            dparam = m.relation_parameter_derivative(*args) if with_parameter else None
        if not (np.all(np.isfinite(jacobian[self.checked])) and np.all(np.isfinite(residual[self.checked]))):
            bad = self.checked[~np.all(np.isfinite(residual[self.checked]), axis=1)]
            node = int(bad[0]) if bad.size else int(self.checked[0])
            raise NewtonError(
                f"the local relations are not finite at node {node} at {s.nodes.points[node].tolist()} "
                "(an exponential or a power overflowed: the iterate diverged)",
                [],
            )
        if self.family == "ssph":
            return self._linearise_ssph(c, jacobian, residual, dparam)
        return self._linearise_dtm(c, jacobian, residual, dparam)

    def _linearise_dtm(self, c, jacobian, residual, dparam) -> Linearisation:
        s, m = self.setup, self.module
        N, F, ne = s.nodes.count, self.F, self.ne
        rows = jacobian[:, m.PIVOT_ROWS, :]
        rhs = -residual[:, m.PIVOT_ROWS, None]
        if dparam is not None:
            rhs = np.concatenate([rhs, -dparam[:, m.PIVOT_ROWS, :1]], axis=-1)
        with np.errstate(all="ignore"):
            reduced, known, ratio = eliminate(m, rows, rhs)  # physical: dc = reduced da + known
        source = regular_nodes(
            ratio,
            s.at,
            s.required,
            what="the linearised PDE relations",
            why="the equation's leading coefficient vanishes there at the current iterate; use --method ssph, or "
            "another initial guess",
        )
        bad = np.flatnonzero(source != np.arange(N))
        if bad.size:  # a node whose fit serves derived quantities only: its nearest regular node's relations
            with np.errstate(all="ignore"):
                reduced[bad], known[bad], _ = eliminate(m, rows[source[bad]], rhs[bad])
        finite = np.all(np.isfinite(reduced), axis=(1, 2)) & np.all(np.isfinite(known), axis=(1, 2))
        if not np.all(finite[s.required]):
            node = int(np.flatnonzero(~finite & s.required)[0])
            raise NewtonError(
                f"the linearised relations overflow at node {node} at {s.nodes.points[node].tolist()} "
                "(the iterate diverged)",
                [],
            )
        if not finite.all():  # nodes whose fits serve derived quantities only
            reduced[~finite], known[~finite] = reduced[finite][0], known[finite][0]
        free_cols = np.asarray(m.FREE_COLUMNS)
        a = c[:, free_cols]
        node_known = c - np.einsum("nck,nk->nc", reduced, a) + known[..., 0]
        free_scale = np.array([s.h ** sum(e) for _, e in m.FREE])
        red_scaled = (reduced * (self.scale[:, None] / free_scale[None, :])).reshape(N, F, ne, -1)
        known_scaled = (node_known * self.scale).reshape(N, F, ne)
        free = tuple((f, tuple(e)) for f, e in m.FREE)
        basis = ScaledBasis(self.exponents, F, red_scaled, None, free, 1.0 / self.scale, None)
        problem = s.fit_problem(basis, module=m, sources=None, scale=None, lattice=None)
        fits = local_fits(problem, FitSettings.of(s.options))
        offset = known_offsets(m, fits, s.nodes.points, s.neighbours, s.h, known_scaled)
        basis = replace(basis, node_known=known_scaled)
        fits = replace(fits, offset=offset)
        system = assemble(m, basis, s.nodes, s.neighbours, fits, None, s.scene.conditions_needed)
        matrix, row_scale = equilibrate_rows(system.matrix, F, in_place=True)
        drop_negligible(matrix)
        step = Linearisation(basis, fits, matrix, system.rhs * row_scale, system.direct)
        if dparam is not None:
            k_param = (known[..., 1] * self.scale).reshape(N, F, ne)
            o_param = known_offsets(m, fits, s.nodes.points, s.neighbours, s.h, k_param)
            shifted = assemble(
                m,
                replace(basis, node_known=known_scaled + k_param),
                s.nodes,
                s.neighbours,
                replace(fits, offset=offset + o_param),
                None,
                s.scene.conditions_needed,
            )
            step.rhs_parameter = (shifted.rhs - system.rhs) * row_scale
            step.offset_parameter, step.known_parameter = o_param, k_param
        return step

    def _ssph_fits(self):
        if self._fixed_fits is None:
            s, m = self.setup, self.module
            self._ssph_basis = ScaledBasis.from_module(m, s.h)
            problem = s.fit_problem(self._ssph_basis, module=m, sources=None, scale=None, lattice=None)
            self._fixed_fits = local_fits(problem, FitSettings.of(s.options))
        return self._ssph_basis, self._fixed_fits

    def coefficients_of(self, values: np.ndarray) -> np.ndarray:
        """The ssph family's local coefficients of nodal values (its fits do not change)."""
        basis, fits = self._ssph_fits()
        return Linearisation(basis, fits, None, None, None).coefficients(values)

    def _linearise_ssph(self, c, jacobian, residual, dparam) -> Linearisation:
        s, m = self.setup, self.module
        basis, fits = self._ssph_fits()
        interior = np.flatnonzero(s.nodes.part == INTERIOR)
        collocation, parameter_rows = [], []
        for r in self.rows:
            L = jacobian[interior, r, :]
            data = np.einsum("nc,nc->n", L, c[interior]) - residual[interior, r]
            collocation.append((int(m.CONSTRAINT_EQUATION[r]), L, data))
            if dparam is not None:
                parameter_rows.append((int(m.CONSTRAINT_EQUATION[r]), -dparam[interior, r, 0]))
        system = assemble(m, basis, s.nodes, s.neighbours, fits, None, s.scene.conditions_needed, collocation)
        matrix, row_scale = equilibrate_rows(system.matrix, self.F, in_place=True)
        drop_negligible(matrix)
        step = Linearisation(basis, fits, matrix, system.rhs * row_scale, system.direct)
        if dparam is not None:
            rhs = np.zeros_like(system.rhs)
            for e, data in parameter_rows:
                rhs[interior * self.F + e] = data
            step.rhs_parameter = rhs * row_scale
        return step

    def solve_step(self, step: Linearisation) -> LinearSolve:
        self.linear_solves += 1
        s = self.setup
        o = s.options
        lattice = s.nodes.lattice
        band_order = None if lattice is None else lattice.band_order(s.kernel.radius * s.h)
        linear = solve_linear(
            step.matrix,
            step.rhs,
            o.solver,
            tol=min(1e-10, o.residual_tolerance / 100),
            fields=self.F,
            family=self.family,
            band_order=band_order,
            derivative_order=max(s.scene.field_orders),
        )
        if not linear.backward_error <= o.residual_tolerance:
            raise SolveError(
                f"a Newton step's linear solve has backward error {linear.backward_error:.3g}, above "
                f"{o.residual_tolerance:g}: the linearised system is ill-posed at this iterate"
            )
        return linear


def guess_expressions(scene: Scene, initial: dict[str, str] | None) -> dict[int, sp.Expr]:
    """Each field's first iterate: ``initial`` (field name -> expression of the coordinates and
    parameters, checked like scene input), else the scene's ``[guess]`` table, else zero."""
    names = scene.field_names
    out: dict[int, sp.Expr] = {}
    for fld, expr in scene.guess.items():
        out[scene.fields.index(fld)] = expr.subs(scene.parameters)
    if initial:
        symbols = {c.name: c for c in scene.coordinates} | {p.name: p for p in scene.parameters}
        namespace = Namespace(symbols=symbols, coordinates=scene.coordinates)
        for name, text in initial.items():
            if name not in names:
                raise SceneError(f"--initial names unknown field {name!r}; the fields are {list(names)}")
            expr = parse_expression(text, namespace, where=f"--initial {name}")
            out[names.index(name)] = expr.subs(scene.parameters)
    return out


@dataclass
class NewtonRun:
    """A converged Newton iteration: the last step's linear problem and solve, the nodal values and
    local coefficients, the residual after each step (``history[0]`` is the first iterate's)."""

    step: Linearisation
    linear: LinearSolve
    values: np.ndarray
    coefficients: np.ndarray
    history: list[float]
    notes: list[str]


def newton(
    problem: NonlinearProblem,
    values: np.ndarray,
    c: np.ndarray,
    value: float | None = None,
    *,
    tol: float = 1e-10,
    max_newton: int = 30,
    progress=None,
) -> NewtonRun:
    """Newton's method with a backtracking line search from ``(values, c)`` (module docstring)."""
    history = [problem.residual(values, c, value)]
    notes: list[str] = []
    previous_change = float("inf")
    if not np.isfinite(history[0]):
        raise NewtonError(f"the initial iterate's residual is not finite; {ADVICE}", history)
    for iteration in range(1, max_newton + 1):
        try:
            step = problem.linearise(c, value)
        except LocalSystemError as exc:
            if iteration == 1:
                raise  # the first iterate's fits: the node set and support, not Newton
            message = f"Newton iteration {iteration}: {exc}; residuals {_history(history)}; {ADVICE}"
            raise NewtonError(message, history) from None
        except NewtonError as exc:
            message = f"Newton iteration {iteration}: {exc}; residuals {_history(history)}; {ADVICE}"
            raise NewtonError(message, history) from None
        try:
            linear = problem.solve_step(step)
        except SolveError as exc:
            if isinstance(exc, NewtonError):
                raise
            message = f"Newton iteration {iteration}: {exc}; residuals {_history(history)}; {ADVICE}"
            raise NewtonError(message, history) from None
        new_values = linear.values.reshape(values.shape)
        new_c = step.coefficients(new_values)
        alpha, trial = 1.0, problem.residual(new_values, new_c, value)
        # Armijo on the residual from the second step on: the first full step satisfies the linear
        # parts of the discrete system (fits, global and boundary rows), which the first iterate need
        # not (u = 0 satisfies a homogeneous PDE's relations but not its boundary data); damped steps
        # between two such iterates keep them, so only the relations' residual is weighed
        # (and below the tolerance, where the residual is at rounding level and only the step is judged)
        first = iteration == 1 or history[-1] <= tol
        while not first and not trial <= (1 - DECREASE * alpha) * history[-1] and alpha > SMALLEST_STEP:
            alpha /= 2
            trial_values = values + alpha * (new_values - values)
            trial_c = c + alpha * (new_c - c)
            trial = problem.residual(trial_values, trial_c, value)
        if alpha < 1:
            new_values = values + alpha * (new_values - values)
            new_c = c + alpha * (new_c - c)
        change = float(np.max(np.abs(new_values - values))) / max(1.0, float(np.max(np.abs(new_values))))
        if not np.isfinite(trial):
            raise NewtonError(
                f"Newton iteration {iteration}: the residual is not finite (the iterate diverged); residuals "
                f"{_history(history)}; {ADVICE}",
                history,
            )
        if not first and not trial <= (1 - DECREASE * alpha) * history[-1]:
            if history[-1] <= ROUNDING_FLOOR and change <= 1e-9:
                notes.append(
                    f"Newton stopped at the rounding floor: residual {history[-1]:.2g} (asked for {tol:g}) after "
                    f"{iteration - 1} iteration(s)"
                )
                return NewtonRun(step, linear, values, c, history, notes)
            history.append(trial)
            raise NewtonError(
                f"Newton iteration {iteration}: no step along the Newton direction lowers the residual (stagnation "
                f"at {history[-2]:.3g}); residuals {_history(history)}; {ADVICE}",
                history,
            )
        values, c = new_values, new_c
        history.append(trial)
        if progress is not None:
            progress(iteration, trial)
        # converged: a small residual after a full step that was small too, or that no longer
        # shrinks (the nodal values then move by the global solve's rounding, not by Newton)
        if trial <= tol and alpha == 1.0 and (change <= STEP_TOLERANCE or change > previous_change / 4):
            return NewtonRun(step, linear, values, c, history, notes)
        previous_change = change
        if trial <= ROUNDING_FLOOR and change <= 1e-12:  # the iterate no longer moves: rounding decides
            notes.append(
                f"Newton stopped at the rounding floor: residual {trial:.2g} (asked for {tol:g}) after {iteration} "
                "iterations, the iterate no longer changing"
            )
            return NewtonRun(step, linear, values, c, history, notes)
    raise NewtonError(
        f"Newton's method did not converge in {max_newton} iterations (residual {history[-1]:.3g}, asked for "
        f"{tol:g}); residuals {_history(history)}; raise --max-newton if they are still falling, else {ADVICE}",
        history,
    )


def _history(history: list[float]) -> str:
    return "[" + ", ".join(f"{h:.2e}" for h in history) + "]"


@serial_blas()
def solve_nonlinear(
    scene: Scene | str,
    options: SolveOptions | None = None,
    *,
    nodes: NodeSet | None = None,
    setup: Setup | None = None,
    start_from: SolveResult | None = None,
) -> SolveResult:
    """Solve a nonlinear scene by Newton's method (options as in :func:`dtmgen.runtime.solve`,
    plus ``initial``, ``newton_tol`` and ``max_newton``; or a prepared ``setup``). The result's
    ``extra`` adds ``newton_iterations`` and ``newton_residuals`` (one per iteration).
    ``start_from``, a result on the same nodes (of another order or method), is the first iterate
    instead (the error estimate's higher-order solves start from the solve they check)."""
    if setup is None:
        setup = prepare(scene, options, nodes=nodes)
    start = setup.started
    if not setup.nonlinear:
        raise SolveError(f"scene {setup.scene.name!r} is linear; solve it with dtmgen.runtime.solve")
    options = setup.options
    if options.precision == "extended":
        raise OptionError(
            "--precision extended builds the rows of a linear solve in extended precision; Newton's method runs "
            "in double: leave --precision at auto (or double)"
        )
    problem = NonlinearProblem(setup)
    if start_from is not None and len(start_from.values) == setup.nodes.count:
        values, c = problem.from_result(start_from)
    else:
        values, c = problem.initial(guess_expressions(setup.scene, options.initial))
    if problem.family == "ssph":  # its state is the nodal values: the coefficients are their fits
        c = problem.coefficients_of(values)
    tick = time.perf_counter()
    run = newton(problem, values, c, tol=options.newton_tol, max_newton=options.max_newton)
    timings = setup.timings
    timings["newton"] = time.perf_counter() - tick
    timings["total"] = time.perf_counter() - start
    return newton_result(problem, run)


def newton_result(problem: NonlinearProblem, run: NewtonRun) -> SolveResult:
    """The solve's result of a converged Newton run, with its checks and Newton's record."""
    s = problem.setup
    o = s.options
    d = Discretisation(
        s.scene,
        o.method,
        o.order,
        o.terms,
        s.kernel,
        s.h,
        s.nodes,
        run.step.basis,
        run.step.fits,
        None,
        s.required,
        run.step.matrix,
        run.step.rhs,
        run.step.direct,
        s.timings,
        problem.family,
        o,
        s.module,
        s.neighbours,
    )
    result = result_of(d, run.linear, run.values, run.coefficients)
    result.extra["newton_iterations"] = len(run.history) - 1
    result.extra["newton_residuals"] = [float(h) for h in run.history[1:]]
    result.extra["warnings"].extend(run.notes)
    return result
