"""The scene: what a user writes (coordinates, fields, PDEs, domain, boundary conditions).

Both front doors, Python (:class:`Scene` built from SymPy objects) and TOML
(:func:`dtmgen.scene.load_scene`), end in the same validated, immutable object. Validation
happens at construction, so a :class:`Scene` that exists is one the pipeline can process.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType

import sympy as sp
from sympy.core.function import AppliedUndef, UndefinedFunction

from .domains import FACES, Box, Difference, Disk, Domain, exact_number  # noqa: F401  (re-exported)
from .errors import SceneError
from .expressions import GENERATED_NAMES, IDENTIFIER, SCENE_NAME, check_name  # noqa: F401  (re-exported)
from .extent import check_extent

#: Components of the outward unit normal, usable in boundary equations (Eq. 5.27).
NORMALS: tuple[sp.Symbol, ...] = sp.symbols("nx ny nz")

#: What each kind of declared name is called in messages (dtmgen.scene.expressions.check_name).
NAME_KINDS = {"coordinates": "coordinate", "fields": "field", "parameters": "parameter", "eigenvalue": "eigenvalue"}


@dataclass(frozen=True)
class BoundaryCondition:
    """One ``[[boundary]]`` entry: equations that hold on some boundary parts.

    A Dirichlet condition ``T = g`` is stored as the equation ``T = g``; natural
    conditions (Neumann, Robin, traction, Eq. 5.27) are general linear equations in the
    fields, their derivatives and the outward normal ``nx, ny, nz``.
    """

    parts: tuple[str, ...]
    kind: str
    equations: tuple[sp.Eq, ...]
    label: str = ""

    def fields(self, scene_fields: Sequence[sp.Expr]) -> frozenset[int]:
        """Indices of the scene fields that these equations constrain."""
        found = set()
        for eq in self.equations:
            atoms = eq.lhs.atoms(AppliedUndef) | eq.rhs.atoms(AppliedUndef)
            for i, f in enumerate(scene_fields):
                if f in atoms:
                    found.add(i)
        return frozenset(found)


def dirichlet(where: str | Sequence[str], field: sp.Expr, value: object, label: str = "") -> BoundaryCondition:
    """Essential condition ``field = value`` on the given parts."""
    return BoundaryCondition(_parts(where), "dirichlet", (sp.Eq(field, sp.sympify(value), evaluate=False),), label)


def boundary_equations(where: str | Sequence[str], equations: Iterable[sp.Eq], label: str = "") -> BoundaryCondition:
    """General linear boundary equations (Neumann, Robin, traction) on the given parts."""
    return BoundaryCondition(_parts(where), "equation", tuple(equations), label)


def _parts(where: str | Sequence[str]) -> tuple[str, ...]:
    return (where,) if isinstance(where, str) else tuple(where)


@dataclass(frozen=True)
class Scene:
    """A boundary value problem, validated on construction.

    ``fields`` may be given as undefined SymPy functions (``Function('T')``) or applied ones
    (``T(x, y)``); they are stored applied to the coordinates. ``parameters`` map symbols to
    numbers (kept symbolic in the derived relations, substituted for code generation).
    """

    name: str
    coordinates: tuple[sp.Symbol, ...]
    fields: tuple[sp.Expr, ...]
    equations: tuple[sp.Eq, ...]
    domain: Domain
    boundary: tuple[BoundaryCondition, ...]
    parameters: Mapping[sp.Symbol, sp.Rational] = field(default_factory=dict)
    exact: Mapping[sp.Expr, sp.Expr] = field(default_factory=dict)
    derived: Mapping[str, sp.Expr] = field(default_factory=dict)
    origin: str = "<python>"
    guess: Mapping[sp.Expr, sp.Expr] = field(default_factory=dict)  # Newton's initial iterate, per field
    #: an eigenproblem's eigenvalue (``eigenvalue = "lam"``), a symbol of the equations; None for a steady scene
    eigenvalue: sp.Symbol | None = None
    exact_eigenvalues: tuple[sp.Expr, ...] = ()  # an eigen scene's reference eigenvalues (numbers, parameters)
    #: the space part of a transient scene (scene/time.py): a polynomial its boundary conditions leave free
    #: (a constant under Neumann conditions on every part) is determined by the time problem, so the
    #: expansion does not refuse it (expansion/determined.py)
    time_dependent: bool = False

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "coordinates", tuple(self.coordinates))
        coords = self.coordinates
        set_(self, "fields", tuple(_applied(f, coords, self.origin) for f in self.fields))
        set_(self, "equations", tuple(self.equations))
        set_(self, "boundary", tuple(self.boundary))
        params = {
            _as_symbol(k, self.origin): exact_number(v, f"{self.origin}: parameters.{k}")
            for k, v in dict(self.parameters).items()
        }
        set_(self, "parameters", MappingProxyType(params))
        exact = {_applied(k, coords, self.origin): sp.sympify(v) for k, v in dict(self.exact).items()}
        set_(self, "exact", MappingProxyType(exact))
        guess = {_applied(k, coords, self.origin): sp.sympify(v) for k, v in dict(self.guess).items()}
        set_(self, "guess", MappingProxyType(guess))
        set_(self, "derived", MappingProxyType({str(k): sp.sympify(v) for k, v in dict(self.derived).items()}))
        if isinstance(self.eigenvalue, str):
            set_(self, "eigenvalue", sp.Symbol(self.eigenvalue))
        set_(self, "exact_eigenvalues", tuple(sp.sympify(v) for v in self.exact_eigenvalues))
        _validate(self)

    # -- derived views -------------------------------------------------------------
    @property
    def dimension(self) -> int:
        return len(self.coordinates)

    @property
    def field_names(self) -> tuple[str, ...]:
        return tuple(f.func.__name__ for f in self.fields)

    @property
    def derived_names(self) -> tuple[str, ...]:
        """The names of the ``[derived]`` quantities, in the scene's order."""
        return tuple(self.derived)

    @cached_property
    def field_orders(self) -> tuple[int, ...]:
        """The highest order of derivative of each field in the PDEs (0: it appears undifferentiated)."""
        orders = [0] * len(self.fields)
        for eq in self.equations:
            expr = (eq.lhs - eq.rhs).doit()
            for d in expr.atoms(sp.Derivative):
                if d.expr in self.fields:
                    i = self.fields.index(d.expr)
                    orders[i] = max(orders[i], sum(int(n) for _, n in d.variable_count))
        return tuple(orders)

    @cached_property
    def conditions_needed(self) -> tuple[int, ...]:
        """Boundary conditions each field needs on every boundary part: half the order of its
        highest derivative, rounded up, and at least one (two for a fourth-order field: ``u`` and
        ``du/dn`` on a clamped edge)."""
        return tuple(max(1, -(-q // 2)) for q in self.field_orders)

    def conditions_on(self, part: str) -> tuple[BoundaryCondition, ...]:
        """The conditions in force on one part after later entries override earlier ones.

        Entries naming the part (or ``all``) are taken in order; while the part then carries
        more equations than the fields need (:attr:`conditions_needed`, one per field for
        second-order equations), the earliest entry sharing a field with the new one is
        dropped. So ``all`` then ``right`` replaces the Dirichlet condition on the right, while
        ``u = 0`` and a shear-traction equation on the same edge (a symmetry condition) stand
        side by side, as do ``u = 0`` and ``du/dn = 0`` (a clamped edge) for a fourth-order
        field. A Dirichlet entry always replaces an earlier Dirichlet entry of its field.
        """
        active: list[int] = []
        count = sum(self.conditions_needed)
        constrained = self._constrained
        for k, bc in enumerate(self.boundary):
            if part not in bc.parts and "all" not in bc.parts:
                continue
            if bc.kind == "dirichlet":  # a field has one value on a part: a new one replaces the old
                active = [
                    a for a in active if not (self.boundary[a].kind == "dirichlet" and constrained[a] & constrained[k])
                ]
            active.append(k)
            while sum(len(self.boundary[a].equations) for a in active) > count:
                older = next((a for a in active[:-1] if constrained[a] & constrained[k]), None)
                if older is None:
                    break
                active.remove(older)
        return tuple(self.boundary[a] for a in active)

    @cached_property
    def _constrained(self) -> tuple[frozenset[int], ...]:
        """The fields each boundary entry constrains (SymPy traversals: once per scene, not per
        node set; the scene is immutable)."""
        return tuple(bc.fields(self.fields) for bc in self.boundary)

    def substitute_parameters(self, expr: sp.Expr) -> sp.Expr:
        return expr.xreplace(dict(self.parameters)) if self.parameters else expr


# -- validation --------------------------------------------------------------------
def _validate(scene: Scene) -> None:
    where = scene.origin
    check_name(scene.name, f"{where}: name", "scene name")
    coords = scene.coordinates
    if not 1 <= len(coords) <= 3:
        raise SceneError("a scene has 1, 2 or 3 coordinates", where=f"{where}: coordinates")
    names: dict[str, str] = {}
    for kind, items in (
        ("coordinates", [c.name for c in coords]),
        ("fields", list(scene.field_names)),
        ("parameters", [p.name for p in scene.parameters]),
        ("eigenvalue", [] if scene.eigenvalue is None else [scene.eigenvalue.name]),
    ):
        for n in items:
            check_name(n, f"{where}: {kind}", NAME_KINDS[kind])
            if n in names:
                raise SceneError(
                    f"name {n!r} is declared twice (as {names[n]} and as {kind})",
                    where=f"{where}: {kind}",
                )
            names[n] = kind
    if not scene.fields:
        raise SceneError("a scene needs at least one field", where=f"{where}: fields")
    if len(scene.equations) != len(scene.fields):
        raise SceneError(
            f"{len(scene.equations)} equation(s) for {len(scene.fields)} field(s) "
            f"{list(scene.field_names)}: give one PDE per field",
            where=f"{where}: equations",
        )
    if not isinstance(scene.domain, Domain) or scene.domain.dimension != len(coords):
        raise SceneError(
            f"the domain must be {len(coords)}-dimensional, one dimension per coordinate",
            where=f"{where}: domain",
        )
    for part in scene.domain.parts:  # written into the generated module (BOUNDARY_PARTS, boundary_rows_<part>)
        check_name(part, f"{where}: domain", "boundary part")
    check_extent(scene.domain, coords, f"{where}: domain")  # bounds double precision can discretise (extent.py)
    allowed = set(coords) | set(scene.parameters)
    if scene.eigenvalue is None and scene.exact_eigenvalues:
        raise SceneError('exact_eigenvalues need an eigenvalue (eigenvalue = "lam")', where=f"{where}: eigenvalue")
    eigenvalue = set() if scene.eigenvalue is None else {scene.eigenvalue}  # refused in boundary conditions below
    for i, eq in enumerate(scene.equations):
        _check_expression(scene, eq, allowed | eigenvalue, f"{where}: equations[{i}]", need_field=True)
    _check_boundary(scene, allowed | eigenvalue | set(NORMALS[: len(coords)]))
    for name, expr in scene.derived.items():
        check_name(name, f"{where}: derived", "derived quantity")
        if name in names:
            raise SceneError(f"derived quantity {name!r} clashes with a declared name", where=f"{where}: derived")
        _check_expression(scene, sp.Eq(expr, 0), allowed, f"{where}: derived.{name}", need_field=True)
    for table, what in (("exact", "exact solution"), ("guess", "initial guess")):
        for fld, value in getattr(scene, table).items():
            if fld not in scene.fields:
                raise SceneError(f"{what} given for unknown field {fld}", where=f"{where}: {table}")
            if value.atoms(AppliedUndef):
                raise SceneError(f"an {what} may not contain fields", where=f"{where}: {table}")
            bad = value.free_symbols - allowed
            if bad:
                raise SceneError(
                    f"{what} uses undeclared names {sorted(map(str, bad))}",
                    where=f"{where}: {table}.{fld.func.__name__}",
                )
    if scene.eigenvalue is not None:
        from .eigen import check_eigen_scene

        check_eigen_scene(scene)


def _check_boundary(scene: Scene, allowed: set[sp.Symbol]) -> None:
    where = scene.origin
    parts = scene.domain.parts
    for i, bc in enumerate(scene.boundary):
        key = f"{where}: boundary[{i}]"
        if bc.kind not in ("dirichlet", "equation"):
            raise SceneError(f"unknown boundary kind {bc.kind!r}; use 'dirichlet' or 'equation'", where=key)
        if not bc.parts:
            raise SceneError("boundary entry names no part", where=key)
        for p in bc.parts:
            if p != "all" and p not in parts:
                why = scene.domain.explain_missing(p)  # a piece an operation removed (CSG)
                raise SceneError(
                    (f"{why}; remove its condition. " if why else "")
                    + f"unknown boundary part {p!r}; parts of this domain are {['all', *parts]}",
                    where=f"{key}.where",
                )
        if not bc.equations:
            raise SceneError("boundary entry has no equation", where=key)
        for j, eq in enumerate(bc.equations):
            _check_expression(scene, eq, allowed, f"{key}.equations[{j}]", need_field=True)
    for name, q in zip(scene.field_names, scene.field_orders, strict=True):
        if q >= 3 and q % 2:
            raise SceneError(
                f"field {name!r} has derivatives of odd order {q} in the PDEs: an equation of odd order needs "
                "conditions on some boundary parts and not on others (a third-order ODE: two at one end, one at the "
                "other), which dtmgen's boundary model (the same number of conditions on every part) does not "
                "express; odd orders above one are not supported",
                where=f"{where}: equations",
            )
    needed = scene.conditions_needed
    for part in parts:
        active = scene.conditions_on(part)
        covered: set[int] = set()
        per_field = [0] * len(scene.fields)
        count = 0
        for bc in active:
            covered |= bc.fields(scene.fields)
            for eq in bc.equations:
                count += 1
                for i in BoundaryCondition(bc.parts, bc.kind, (eq,)).fields(scene.fields):
                    per_field[i] += 1
        missing = [scene.field_names[i] for i in range(len(scene.fields)) if i not in covered]
        if missing:
            raise SceneError(
                f"field(s) {missing} have no boundary condition on part {part!r}; "
                'add a [[boundary]] entry for it (or use where = "all")',
                where=f"{where}: boundary",
            )
        if count != sum(needed):
            raise SceneError(_count_message(scene, part, count, per_field), where=f"{where}: boundary")
        _check_values(scene, part, active, where)


def _count_message(scene: Scene, part: str, count: int, per_field: list[int]) -> str:
    """Which field has too many or too few conditions on a part, how many it needs and why."""
    needed = scene.conditions_needed
    names = scene.field_names
    wrong = [i for i in range(len(names)) if per_field[i] != needed[i]] or list(range(len(names)))
    i = wrong[0]
    order = scene.field_orders[i]
    why = (
        f"its highest derivative in the PDEs has order {order}, so it needs {needed[i]} condition(s) on every part"
        if needed[i] > 1
        else "a second-order (or lower) equation needs one condition per field on every part"
    )
    example = " (e.g. u and du/dn on a clamped edge, u and d2u/dn2 on a simply supported one)" if needed[i] == 2 else ""
    return (
        f"part {part!r} carries {per_field[i]} condition(s) for field {names[i]!r}, but {needed[i]} are needed: "
        f"{why}{example}; in all the part carries {count} boundary equation(s) where the fields need {sum(needed)}"
    )


def _check_values(scene: Scene, part: str, active: Sequence[BoundaryCondition], where: str) -> None:
    """At most one condition on a field's value (no derivative) per part: ``u = 0`` beside ``u = 1``
    (one a Dirichlet entry, one an equation entry) contradict each other or repeat."""
    seen: dict[int, int] = {}
    for bc in active:
        for eq in bc.equations:
            expr = eq.lhs - eq.rhs
            if expr.atoms(sp.Derivative):
                continue
            for i in BoundaryCondition(bc.parts, bc.kind, (eq,)).fields(scene.fields):
                if i in seen:
                    raise SceneError(
                        f"part {part!r} carries two conditions on the value of field {scene.field_names[i]!r} "
                        f"(boundary[{seen[i]}] and boundary[{scene.boundary.index(bc)}]); a field has one value on a "
                        "part: give its further conditions on derivatives",
                        where=f"{where}: boundary",
                    )
                seen[i] = scene.boundary.index(bc)


def _check_expression(scene: Scene, eq: object, allowed: set[sp.Symbol], key: str, need_field: bool) -> None:
    if not isinstance(eq, sp.Equality):
        raise SceneError("expected an equation (sympy.Eq)", where=key, text=str(eq))
    expr = eq.lhs - eq.rhs
    applied = expr.atoms(AppliedUndef)
    for a in applied:
        if a not in scene.fields:
            raise SceneError(
                f"{a} is not a declared field applied to the coordinates {scene.coordinates}",
                where=key,
                text=str(eq),
            )
    for d in expr.atoms(sp.Derivative):
        if not set(d.variables) <= set(scene.coordinates):
            raise SceneError("derivatives may only be taken with respect to coordinates", where=key)
    bad = expr.free_symbols - allowed
    if bad:
        raise SceneError(f"undeclared names {sorted(map(str, bad))}", where=key, text=str(eq))
    if need_field and not applied:
        raise SceneError("the equation contains no field", where=key, text=str(eq))


def _applied(f: object, coords: tuple[sp.Symbol, ...], origin: str) -> sp.Expr:
    if isinstance(f, UndefinedFunction):
        return f(*coords)
    if isinstance(f, AppliedUndef):
        if f.args != coords:
            raise SceneError(f"field {f} must be applied to the coordinates {coords}", where=origin)
        return f
    if isinstance(f, str):
        return sp.Function(f)(*coords)
    raise SceneError(f"a field must be a sympy Function, got {f!r}", where=origin)


def _as_symbol(k: object, origin: str) -> sp.Symbol:
    if isinstance(k, sp.Symbol):
        return k
    if isinstance(k, str):
        return sp.Symbol(k)
    raise SceneError(f"parameter names must be symbols or strings, got {k!r}", where=origin)
