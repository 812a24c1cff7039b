"""Transient scenes: a ``[time]`` table, ``[initial]`` (and ``[initial_rate]``) data, and PDEs
with a time derivative ``diff(u, t)`` or ``diff(u, t, 2)``.

A transient scene is read into a :class:`TransientScene`: the time interval, the initial data,
and the equations split into their time part and their space part,

    a_e(x) d^q u_e / dt^q + G_e(u) + g_e(x, t) = 0,        q = 1 or 2 for every equation,

where ``G_e`` is linear in the fields and their space derivatives (coefficients free of ``t``)
and ``g_e`` holds every term without a field. The space part becomes an ordinary steady
:class:`~dtmgen.scene.model.Scene` (``space``), whose module the pipeline generates like any
other: its equations are ``G_e(u) = m_e`` and its boundary conditions those of the transient scene
with each right-hand side replaced by a distinct constant *marker* ``m``. The time-dependent data
(``g_e``, Dirichlet values, the right-hand sides of boundary equations, the exact solution) are
kept as SymPy expressions of the space coordinates, ``t`` and the outward normal; the driver
(:mod:`dtmgen.drivers.transient`) finds which global row carries which datum by its marker and
evaluates the data (and their time derivatives, exactly) at any time.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import sympy as sp
from sympy.core.function import AppliedUndef

from .domains import exact_number
from .errors import SceneError
from .expressions import (
    MAX_EXPANDED_SERIES_TERMS,
    MAX_SERIES_TERMS,
    Namespace,
    check_name,
    parse_equation,
    parse_expression,
)
from .model import NORMALS, BoundaryCondition, Scene
from .tables import KNOWN_KEYS, TIME_KEYS, check_boundary_keys, read_domain, string_list


@dataclass(frozen=True)
class TimeInterval:
    coordinate: sp.Symbol
    start: float
    stop: float
    inflow: tuple[str, ...] | None = None  # the inflow parts of a first-order hyperbolic scene, where named


@dataclass(frozen=True)
class BoundaryDatum:
    """The right-hand side of one boundary equation (``field = value`` for a Dirichlet entry,
    ``G(u) = value`` for an equation entry), a function of the coordinates, ``t`` and the normal."""

    marker: int
    kind: str
    value: sp.Expr
    where: str  # the key, for messages: "heat.toml: boundary[1].value"
    field: int | None = None  # the field a Dirichlet entry sets


@dataclass(frozen=True)
class Characteristics:
    """A first-order hyperbolic scene (first order in time and in space, each equation's first
    derivatives of its own field only): ``u_e,t + v_e . grad u_e + ... = 0`` needs conditions on
    the parts where its flow ``v_e`` enters only. The driver tells inflow from outflow at the nodes
    (the sign of ``v_e . n``) unless the scene names its inflow parts."""

    velocity: tuple[tuple[sp.Expr, ...], ...]  # v_e per field, one expression of the coordinates per axis
    conditioned: Mapping[str, tuple[int, ...]]  # part -> the fields with a condition there (the user's)
    entries: Mapping[tuple[str, int], str]  # (part, field) -> the boundary entry giving it (for messages)
    named: tuple[str, ...] | None = None  # [time] inflow: the inflow parts, named by the scene
    placeholders: frozenset[int] = frozenset()  # markers of the rows put on parts without a condition


@dataclass(frozen=True)
class TransientScene:
    """A transient scene, validated on construction by :func:`transient_from_mapping`."""

    name: str
    origin: str
    space: Scene  # the space operator and the boundary conditions, right-hand sides replaced by markers
    time: TimeInterval
    time_order: int  # 1 or 2: the order in time of every equation
    time_coefficients: tuple[sp.Expr, ...]  # a_e(x), per equation (= per field)
    sources: tuple[sp.Expr, ...]  # g_e(x, t): the field-free terms of each equation, on its left side
    pde_markers: tuple[int, ...]
    boundary_data: Mapping[int, BoundaryDatum]  # marker -> datum
    initial: tuple[sp.Expr, ...]  # u_e(x, start)
    initial_rate: tuple[sp.Expr, ...] | None  # du_e/dt(x, start), second order in time only
    exact: tuple[sp.Expr, ...] | None  # u_e(x, t), every field, or None
    description: str = ""
    reactions: tuple[sp.Expr, ...] = ()  # R_e(u): the terms nonlinear in the fields without a derivative
    #: N_e(u): the terms nonlinear in the fields and their space derivatives (u diff(u, x)), per equation
    transport: tuple[sp.Expr, ...] = ()
    #: the space part with its nonlinear terms, G_e(u) + N_e(u) = 0, a steady nonlinear scene whose generated
    #: relations and Jacobian give the implicit integrators' Newton iterations (None when it is linear)
    nonlinear_space: Scene | None = None
    #: first order in time and space: the parts that need conditions are the inflow parts (None otherwise)
    characteristics: Characteristics | None = None

    @property
    def coordinates(self) -> tuple[sp.Symbol, ...]:
        return self.space.coordinates

    @property
    def field_names(self) -> tuple[str, ...]:
        return self.space.field_names

    @property
    def t(self) -> sp.Symbol:
        return self.time.coordinate

    def arguments(self) -> tuple[sp.Symbol, ...]:
        """The arguments of every numeric datum: the space coordinates, ``t``, then the normal."""
        return (*self.coordinates, self.t, *NORMALS[: self.space.dimension])


def transient_from_mapping(data: dict, origin: str, folder: Path | None = None) -> TransientScene:
    """Read and check a transient scene (module docstring), refusing with the key named."""
    unknown = set(data) - KNOWN_KEYS - set(TIME_KEYS)
    eigen = [key for key in ("eigenvalue", "exact_eigenvalues") if key in data]
    if eigen:
        raise SceneError(f"{eigen[0]}: a transient scene has no eigenvalue; an eigen scene is steady", where=origin)
    if unknown:
        known = sorted(KNOWN_KEYS | set(TIME_KEYS))
        raise SceneError(f"unknown top-level keys {sorted(unknown)}; known keys are {known}", where=origin)
    for key in ("name", "coordinates", "fields", "equations", "domain", "boundary"):
        if key not in data:
            raise SceneError(f"missing required key {key!r}", where=origin)
    if "time" not in data:
        raise SceneError(
            "a scene with [initial] or [initial_rate] needs a [time] table (coordinate, start, stop)", where=origin
        )
    if data.get("derived"):
        raise SceneError("[derived] quantities are not supported in transient scenes yet", where=f"{origin}: derived")
    name = check_name(data["name"], f"{origin}: name", "scene name")
    coordinates = string_list(data["coordinates"], f"{origin}: coordinates")
    fields = string_list(data["fields"], f"{origin}: fields")
    params_raw = data.get("parameters", {}) or {}
    if not isinstance(params_raw, dict):
        raise SceneError("parameters must be a table name = number", where=f"{origin}: parameters")
    interval = _time_table(data["time"], origin)
    t = interval.coordinate
    declared = {c: "coordinate" for c in coordinates} | {f: "field" for f in fields} | dict.fromkeys(params_raw, "p")
    if t.name in declared:
        raise SceneError(
            f"the time coordinate {t.name!r} is also declared as a {declared[t.name]}",
            where=f"{origin}: time.coordinate",
        )
    for n in coordinates:
        check_name(n, f"{origin}: coordinates", "coordinate")
    for n in fields:
        check_name(n, f"{origin}: fields", "field")
    params = {}
    for k, v in params_raw.items():
        check_name(k, f"{origin}: parameters", "parameter")
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise SceneError(f"parameter {k!r} must be a number, got {v!r}", where=f"{origin}: parameters.{k}")
        params[sp.Symbol(k)] = exact_number(v, f"{origin}: parameters.{k}")
    coords = tuple(sp.Symbol(c) for c in coordinates)
    space_fields = {f: sp.Function(f)(*coords) for f in fields}
    timed_fields = {f: sp.Function(f)(*coords, t) for f in fields}
    to_space = {timed_fields[f]: space_fields[f] for f in fields}
    symbols = {c.name: c for c in coords} | {p.name: p for p in params} | {t.name: t}
    normals = {n.name: n for n in NORMALS[: len(coords)]}
    expanded = MAX_EXPANDED_SERIES_TERMS
    pde_ns = Namespace(symbols=symbols, fields=timed_fields, coordinates=(*coords, t), max_series_terms=expanded)
    bc_ns = Namespace(
        symbols=symbols | normals, fields=timed_fields, coordinates=(*coords, t), max_series_terms=expanded
    )
    data_ns = Namespace(symbols=symbols, coordinates=(*coords, t), max_series_terms=MAX_SERIES_TERMS)
    values = dict(params)

    def numeric(expr: sp.Expr) -> sp.Expr:
        return expr.xreplace(values) if values else expr

    domain_symbols = {**{c.name: c for c in coords}, **{p.name: p for p in params}, "_coordinates": coords}
    domain = read_domain(data["domain"], f"{origin}: domain", {**domain_symbols, "_values": dict(params)}, folder)
    eq_texts = data["equations"]
    if not isinstance(eq_texts, list) or not all(isinstance(e, str) for e in eq_texts):
        raise SceneError("equations must be a list of strings", where=f"{origin}: equations")
    if len(eq_texts) != len(fields):
        raise SceneError(
            f"{len(eq_texts)} equation(s) for {len(fields)} field(s) {fields}: give one PDE per field",
            where=f"{origin}: equations",
        )

    # -- the equations: time part, space part, source -------------------------------------
    orders, coefficients, space_equations, sources, markers, reactions = [], [], [], [], [], []
    transports = []
    for e, text in enumerate(eq_texts):
        key = f"{origin}: equations[{e}]"
        eq = parse_equation(text, pde_ns, where=key)
        expr = eq.lhs - eq.rhs
        order, coefficient, rest = _time_part(expr, t, timed_fields[fields[e]], timed_fields, key)
        orders.append(order)
        space, source = _split(rest.doit(), timed_fields, key)
        space = space.xreplace(to_space)
        space, reaction = reaction_terms(space, tuple(space_fields.values()))
        space, transport = transport_terms(space, tuple(space_fields.values()))
        for what, terms in (("a reaction term (nonlinear in the fields)", reaction), ("a nonlinear term", transport)):
            if t in terms.free_symbols:
                raise SceneError(f"{what} may not depend on the time coordinate", where=key, text=text)
        if transport != 0 and not space.atoms(AppliedUndef):
            raise SceneError(
                "the space part of this equation is nonlinear only (no linear term in the fields, as inviscid "
                "Burgers' u diff(u, x)): the collocated space operator needs a linear part to carry the "
                "boundary conditions; add the diffusion (viscosity) the problem has",
                where=key,
                text=text,
            )
        reactions.append(numeric(reaction))
        transports.append(numeric(transport))
        if t in space.free_symbols:
            raise SceneError(
                "a coefficient of the fields depends on the time coordinate; only the terms without a field "
                "(sources) may depend on it",
                where=key,
                text=text,
            )
        if order and (t in coefficient.free_symbols or coefficient.atoms(AppliedUndef)):
            raise SceneError(
                "the coefficient of the time derivative may depend on the space coordinates only", where=key
            )
        coefficients.append(numeric(coefficient))
        sources.append(numeric(source))
        markers.append(e + 1)
        space_equations.append(sp.Eq(space, markers[-1], evaluate=False))
    if not any(orders):
        raise SceneError(
            f"the scene has a [time] table but no equation has a time derivative diff(u, {t.name}); remove [time] "
            "for a steady problem",
            where=f"{origin}: time",
        )
    if len(set(orders)) > 1:
        missing = [fields[e] for e, q in enumerate(orders) if q == 0]
        detail = f" (no time derivative for {missing})" if missing else ""
        raise SceneError(
            f"every equation needs a time derivative of the same order (1 or 2); the orders are {orders}{detail}",
            where=f"{origin}: equations",
        )
    time_order = orders[0]

    # -- boundary entries: right-hand sides become markers ---------------------------------
    raw_boundary = data["boundary"]
    if not isinstance(raw_boundary, list) or not raw_boundary:
        raise SceneError("boundary must be a non-empty array of [[boundary]] tables", where=f"{origin}: boundary")
    boundary, boundary_data = [], {}
    next_marker = len(fields) + 1
    for i, entry in enumerate(raw_boundary):
        key = f"{origin}: boundary[{i}]"
        if not isinstance(entry, dict):
            raise SceneError("each [[boundary]] entry must be a table", where=key)
        where = entry.get("where")
        parts = (where,) if isinstance(where, str) else where
        if not isinstance(parts, list | tuple) or not parts or not all(isinstance(p, str) for p in parts):
            raise SceneError("where must name a boundary part or a list of parts", where=f"{key}.where")
        kind = entry.get("kind")
        label = str(entry.get("label", ""))
        if kind == "dirichlet":
            check_boundary_keys(entry, "dirichlet", key)
            fname = entry.get("field")
            if fname not in space_fields:
                raise SceneError(f"field {fname!r} is not declared; fields are {fields}", where=f"{key}.field")
            if "value" not in entry:
                raise SceneError("a dirichlet entry needs a value", where=key)
            value = parse_expression(entry["value"], data_ns, where=f"{key}.value")
            marker = next_marker
            next_marker += 1
            boundary_data[marker] = BoundaryDatum(marker, kind, numeric(value), f"{key}.value", fields.index(fname))
            equations = (sp.Eq(space_fields[fname], marker, evaluate=False),)
        elif kind == "equation":
            check_boundary_keys(entry, "equation", key)
            texts = entry.get("equations")
            if not isinstance(texts, list) or not texts:
                raise SceneError("an equation entry needs a list of equations", where=f"{key}.equations")
            equations = []
            for j, text in enumerate(texts):
                ekey = f"{key}.equations[{j}]"
                eq = parse_equation(text, bc_ns, where=ekey)
                expr = eq.lhs - eq.rhs
                if any(t in d.variables for d in expr.atoms(sp.Derivative)):
                    raise SceneError(
                        "a time derivative in a boundary equation (a dynamic boundary condition) is not supported",
                        where=ekey,
                        text=text,
                    )
                space, source = _split(expr, timed_fields, ekey)
                space = space.xreplace(to_space)
                if t in space.free_symbols:
                    raise SceneError(
                        "a coefficient of the fields in a boundary equation depends on the time coordinate; only "
                        "the terms without a field may",
                        where=ekey,
                        text=text,
                    )
                marker = next_marker
                next_marker += 1
                boundary_data[marker] = BoundaryDatum(marker, kind, numeric(-source), ekey)
                equations.append(sp.Eq(space, marker, evaluate=False))
            equations = tuple(equations)
        else:
            raise SceneError(f"unknown boundary kind {kind!r}; use 'dirichlet' or 'equation'", where=f"{key}.kind")
        boundary.append(BoundaryCondition(tuple(parts), kind, tuple(equations), label))

    characteristics = None
    if time_order == 1 and not any(term != 0 for term in transports):
        characteristics = _characteristics(
            space_equations, coefficients, space_fields, coords, domain, boundary, numeric, interval, origin
        )
    if characteristics is not None:  # a row on each part without a condition (the driver makes them PDE rows)
        placeholders = _placeholders(characteristics, domain, len(fields), next_marker)
        for (part, f), marker in placeholders.items():
            boundary.append(
                BoundaryCondition(
                    (part,), "dirichlet", (sp.Eq(space_fields[fields[f]], marker, evaluate=False),), "outflow"
                )
            )
            where = f"{origin}: (no condition on {part}: an outflow part)"
            boundary_data[marker] = BoundaryDatum(marker, "dirichlet", sp.Integer(0), where, f)
        characteristics = Characteristics(
            characteristics.velocity,
            characteristics.conditioned,
            characteristics.entries,
            characteristics.named,
            frozenset(placeholders.values()),
        )
    elif interval.inflow is not None:
        raise SceneError(
            "time.inflow names the inflow parts of a first-order problem (first order in time and space, each "
            "equation's first derivatives of its own field); this scene is not one",
            where=f"{origin}: time.inflow",
        )

    space_scene = Scene(
        name=name,
        coordinates=coords,
        fields=tuple(space_fields.values()),
        equations=tuple(space_equations),
        domain=domain,
        boundary=tuple(boundary),
        parameters=params,
        origin=origin,
        time_dependent=True,
    )
    nonlinear_space = None
    if any(term != 0 for term in transports):  # the generated relations of the whole space part (Newton's)
        nonlinear_space = Scene(
            name=f"{name}_space",
            coordinates=coords,
            fields=tuple(space_fields.values()),
            equations=tuple(
                sp.Eq(eq.lhs + term, 0, evaluate=False) for eq, term in zip(space_equations, transports, strict=True)
            ),
            domain=domain,
            boundary=tuple(boundary),
            parameters=params,
            origin=origin,
            time_dependent=True,
        )

    # -- initial data, exact solution -------------------------------------------------------
    initial = _per_field(data.get("initial"), "initial", fields, data_ns, origin, numeric)
    if initial is None:
        raise SceneError(
            f"a transient scene needs [initial] with one expression per field {fields}", where=f"{origin}: initial"
        )
    rate = _per_field(data.get("initial_rate"), "initial_rate", fields, data_ns, origin, numeric)
    if time_order == 2 and rate is None:
        raise SceneError(
            f"the equations are of second order in time: [initial_rate] needs one expression per field {fields} "
            "(du/dt at the start)",
            where=f"{origin}: initial_rate",
        )
    if time_order == 1 and rate is not None:
        raise SceneError(
            "[initial_rate] is only for equations of second order in time; these are of first order",
            where=f"{origin}: initial_rate",
        )
    start = sp.Float(interval.start)
    initial = tuple(expr.subs(t, start) if t in expr.free_symbols else expr for expr in initial)
    if rate is not None:
        rate = tuple(expr.subs(t, start) if t in expr.free_symbols else expr for expr in rate)
    exact_raw = data.get("exact")
    exact = None
    if exact_raw:
        exact = _per_field(exact_raw, "exact", fields, data_ns, origin, numeric)
    description = data.get("description", "")
    return TransientScene(
        name=name,
        origin=origin,
        space=space_scene,
        time=interval,
        time_order=time_order,
        time_coefficients=tuple(coefficients),
        sources=tuple(sources),
        pde_markers=tuple(markers),
        boundary_data=boundary_data,
        initial=initial,
        initial_rate=rate,
        exact=exact,
        description=str(description),
        reactions=tuple(reactions) if any(r != 0 for r in reactions) else (),
        transport=tuple(transports) if nonlinear_space is not None else (),
        nonlinear_space=nonlinear_space,
        characteristics=characteristics,
    )


def _characteristics(equations, coefficients, fields, coords, domain, boundary, numeric, interval, origin):
    """The flows of a first-order hyperbolic scene and the parts its entries give conditions on (None when
    the scene is not one: a derivative of second order, or a first derivative of another field)."""
    applied = list(fields.values())
    velocity = []
    for e, eq in enumerate(equations):
        G = sp.expand(eq.lhs)
        derivatives = [d for d in G.atoms(sp.Derivative) if d.expr in applied]
        if any(sum(int(n) for _, n in d.variable_count) > 1 for d in derivatives) or not derivatives:
            return None
        if any(d.expr != applied[e] for d in derivatives):
            return None  # a coupled first-order system: its characteristics mix the fields (refused in the driver)
        row = []
        for x in coords:
            d = sp.Derivative(applied[e], x)
            row.append(numeric(sp.simplify(G.coeff(d) / coefficients[e])) if d in derivatives else sp.Integer(0))
        velocity.append(tuple(row))
    conditioned: dict[str, set[int]] = {}
    entries: dict[tuple[str, int], str] = {}
    for i, bc in enumerate(boundary):
        parts = domain.parts if "all" in bc.parts else bc.parts
        for part in parts:
            for eq in bc.equations:
                for f, u in enumerate(applied):
                    if eq.has(u):
                        conditioned.setdefault(part, set()).add(f)
                        entries.setdefault((part, f), f"{origin}: boundary[{i}]")
    named = interval.inflow
    if named is not None:
        unknown = [p for p in named if p not in domain.parts]
        if unknown:
            raise SceneError(
                f"time.inflow names unknown part(s) {unknown}; the parts are {list(domain.parts)}",
                where=f"{origin}: time.inflow",
            )
    return Characteristics(tuple(velocity), {p: tuple(sorted(f)) for p, f in conditioned.items()}, entries, named)


def _placeholders(characteristics: Characteristics, domain, fields: int, first_marker: int) -> dict:
    """A marker for each (part, field) without a condition: the scene's steady form needs a row there,
    which the driver replaces by the PDE (an outflow part) or refuses (an inflow part)."""
    out, marker = {}, first_marker
    for part in domain.parts:
        for f in range(fields):
            if f not in characteristics.conditioned.get(part, ()):
                out[(part, f)] = marker
                marker += 1
    return out


def _time_table(raw: object, origin: str) -> TimeInterval:
    where = f"{origin}: time"
    if not isinstance(raw, dict):
        raise SceneError("[time] must be a table with coordinate, start and stop", where=where)
    extra = set(raw) - {"coordinate", "start", "stop", "inflow"}
    if extra:
        raise SceneError(
            f"unknown keys {sorted(extra)} in [time]; it takes coordinate, start, stop and (first-order problems) "
            "inflow",
            where=where,
        )
    inflow = raw.get("inflow")
    if inflow is not None:
        inflow = (inflow,) if isinstance(inflow, str) else inflow
        if not isinstance(inflow, list | tuple) or not all(isinstance(p, str) for p in inflow):
            raise SceneError("time.inflow must name a boundary part or a list of parts", where=f"{where}.inflow")
        inflow = tuple(inflow)
    name = raw.get("coordinate", "t")
    check_name(name, f"{where}.coordinate", "time coordinate")
    values = {}
    for key in ("start", "stop"):
        if key not in raw:
            raise SceneError(f"[time] needs {key} (a number)", where=f"{where}.{key}")
        value = raw[key]
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or value != value
            or abs(value) == float("inf")
        ):
            raise SceneError(f"time.{key} must be a finite number, got {value!r}", where=f"{where}.{key}")
        values[key] = float(value)
    if values["stop"] <= values["start"]:
        raise SceneError(
            f"time.stop ({values['stop']:g}) must be after time.start ({values['start']:g})", where=f"{where}.stop"
        )
    return TimeInterval(sp.Symbol(name), values["start"], values["stop"], inflow)


def _time_part(expr: sp.Expr, t: sp.Symbol, own: sp.Expr, fields: dict, key: str):
    """``(q, a, rest)`` with ``expr = a d^q own / dt^q + rest``: one time-derivative term, of the
    equation's own field, pure in ``t``; ``q = 0`` (and ``a = 0``) when there is none."""
    timed = [d for d in expr.atoms(sp.Derivative) if t in d.variables]
    if not timed:
        return 0, sp.Integer(0), expr
    found = {}
    for d in timed:
        if d.expr not in fields.values():
            raise SceneError("a time derivative must be of a field: diff(u, t)", where=key)
        if d.expr != own:
            raise SceneError(
                f"equation governs field {own.func.__name__!r} (one equation per field, in order) but carries a time "
                f"derivative of {d.expr.func.__name__!r}; put each field's time derivative in its own equation",
                where=key,
            )
        if set(d.variables) != {t}:
            raise SceneError("a mixed space-time derivative is not supported; differentiate in t alone", where=key)
        q = len(d.variables)
        if q > 2:
            raise SceneError(f"a time derivative of order {q}; orders 1 and 2 are supported", where=key)
        found[q] = d
    if len(found) > 1:
        raise SceneError(
            "an equation with both diff(u, t) and diff(u, t, 2) (a damped wave) is not supported yet", where=key
        )
    ((q, d),) = found.items()
    marker = sp.Dummy("time_derivative")
    replaced = expr.xreplace({d: marker})
    a = sp.expand(replaced).coeff(marker, 1)
    rest = sp.expand(replaced - a * marker)
    if marker in rest.free_symbols or marker in a.free_symbols or a == 0:
        raise SceneError("the equation must be linear in its time derivative", where=key)
    return q, sp.simplify(a), rest


def reaction_terms(expr: sp.Expr, fields: tuple[sp.Expr, ...]) -> tuple[sp.Expr, sp.Expr]:
    """``(linear, reaction)``: the terms of ``expr`` that are nonlinear in the fields and carry no
    derivative (a pointwise reaction, stepped by drivers/reaction.py), and the rest."""
    symbols = sp.symbols(f"_r0:{len(fields)}")
    linear, reaction = [], []
    for term in sp.Add.make_args(sp.expand(expr)):
        if term.atoms(sp.Derivative) or not term.atoms(AppliedUndef):
            linear.append(term)
            continue
        flat = term.xreplace(dict(zip(fields, symbols, strict=True)))
        nonlinear = any(sp.diff(flat, s).free_symbols & set(symbols) for s in symbols)
        (reaction if nonlinear else linear).append(term)
    return sp.Add(*linear), sp.Add(*reaction)


def transport_terms(expr: sp.Expr, fields: tuple[sp.Expr, ...]) -> tuple[sp.Expr, sp.Expr]:
    """``(linear, nonlinear)``: the terms of ``expr`` that are nonlinear in the fields and their
    derivatives (products with a derivative, ``u diff(u, x)``, ``diff(u, x)**2``, functions of them),
    and the rest (linear in them; pointwise reactions are split off before, :func:`reaction_terms`)."""
    linear, nonlinear = [], []
    for term in sp.Add.make_args(sp.expand(expr)):
        atoms = sorted(
            {d for d in term.atoms(sp.Derivative) if d.expr in fields} | (term.atoms(AppliedUndef) & set(fields)),
            key=sp.default_sort_key,
        )
        symbols = sp.symbols(f"_n0:{len(atoms)}")
        flat = term.xreplace(dict(zip(atoms, symbols, strict=True)))  # derivatives first: xreplace is exact
        is_nonlinear = any(sp.diff(flat, s).free_symbols & set(symbols) for s in symbols)
        (nonlinear if is_nonlinear else linear).append(term)
    return sp.Add(*linear), sp.Add(*nonlinear)


def _split(expr: sp.Expr, fields: dict, key: str) -> tuple[sp.Expr, sp.Expr]:
    """``(G, g)``: the terms with a field and the terms without one."""
    expr = sp.expand(expr)
    terms = sp.Add.make_args(expr)
    with_field = [term for term in terms if term.atoms(AppliedUndef)]
    without = [term for term in terms if not term.atoms(AppliedUndef)]
    return sp.Add(*with_field), sp.Add(*without)


def _per_field(raw, key, fields, ns, origin, numeric):
    if raw is None:
        return None
    where = f"{origin}: {key}"
    if not isinstance(raw, dict):
        raise SceneError(f"[{key}] must be a table field = expression", where=where)
    unknown = sorted(set(raw) - set(fields))
    if unknown:
        raise SceneError(f"[{key}] names unknown field(s) {unknown}; the fields are {fields}", where=where)
    missing = [f for f in fields if f not in raw]
    if missing:
        raise SceneError(f"[{key}] gives no expression for field(s) {missing}", where=f"{where}.{missing[0]}")
    return tuple(numeric(parse_expression(raw[f], ns, where=f"{where}.{f}")) for f in fields)
