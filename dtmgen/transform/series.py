"""The DTM relations of any equation, linear or not, as truncated local Taylor series.

About a node every field is ``u = sum_e U(e) X^e`` (``X = x - x_i``). The relation of an
equation ``E(u) = 0`` at multi-index ``k`` is the ``k``-th Taylor coefficient of ``E`` evaluated on
these series: the DTM theorems are the rules of that arithmetic (Th. 1-2 sums, Th. 3-4 and 9-11
derivatives, Th. 5 and 12 products, Th. 6 and 13 known coefficients, and the composite-function
recursions of :mod:`~dtmgen.transform.composite` for ``exp(u)``, ``u^a``, ``sin(u)``, ...). For a
linear equation this gives the relations of :mod:`~dtmgen.transform.relations`; for a nonlinear
one it gives relations polynomial (or, through ``exp``, ``log``, ... of ``U(0)``, transcendental) in
the coefficients, whose exact Jacobian is their symbolic derivative.

:func:`equation_series` evaluates an equation on truncated series with symbolic coefficients
``Coef`` symbols (``U0_2_0`` for field 0, exponent (2, 0)) and known functions expanded about the
node symbols ``x_i`` (:func:`~dtmgen.transform.taylor.node_symbols`).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from functools import cache
from math import factorial, prod

import sympy as sp
from sympy.core.function import AppliedUndef

from ..scene.errors import SceneError
from .multiindex import graded_exponents
from .taylor import node_symbols, taylor_coefficient

Exponent = tuple[int, ...]


def coefficient_symbol(field: int, exponent: Exponent) -> sp.Symbol:
    """The symbol of ``U_field(exponent)`` in the series relations."""
    return sp.Symbol(f"U{field}_" + "_".join(str(e) for e in exponent))


class Series:
    """A truncated Taylor series ``{exponent: coefficient}`` of total degree at most ``degree``."""

    __slots__ = ("terms", "degree", "dimension")

    def __init__(self, terms: dict[Exponent, sp.Expr], degree: int, dimension: int):
        self.terms = {e: c for e, c in terms.items() if c != 0 and sum(e) <= degree}
        self.degree = degree
        self.dimension = dimension

    @classmethod
    def constant(cls, value, degree: int, dimension: int) -> Series:
        return cls({(0,) * dimension: sp.sympify(value)}, degree, dimension)

    def __getitem__(self, exponent: Exponent) -> sp.Expr:
        return self.terms.get(exponent, sp.Integer(0))

    @property
    def zero(self) -> Exponent:
        return (0,) * self.dimension

    def __add__(self, other: Series) -> Series:
        out = dict(self.terms)
        for e, c in other.terms.items():
            out[e] = out.get(e, sp.Integer(0)) + c
        return Series(out, min(self.degree, other.degree), self.dimension)

    def __neg__(self) -> Series:
        return Series({e: -c for e, c in self.terms.items()}, self.degree, self.dimension)

    def __sub__(self, other: Series) -> Series:
        return self + (-other)

    def __mul__(self, other: Series) -> Series:
        degree = min(self.degree, other.degree)
        out: dict[Exponent, sp.Expr] = {}
        for (ea, ca), (eb, cb) in itertools.product(self.terms.items(), other.terms.items()):
            e = tuple(a + b for a, b in zip(ea, eb, strict=True))
            if sum(e) <= degree:
                out[e] = out.get(e, sp.Integer(0)) + ca * cb
        return Series(out, degree, self.dimension)

    def scale(self, factor: sp.Expr) -> Series:
        return Series({e: factor * c for e, c in self.terms.items()}, self.degree, self.dimension)

    def power(self, n: int) -> Series:
        result = Series.constant(1, self.degree, self.dimension)
        base = self
        while n:
            if n & 1:
                result = result * base
            n >>= 1
            if n:
                base = base * base
        return result

    def apply(self, name: str, exponent: sp.Expr | None = None) -> Series:
        """``f(self)`` by the composite-function recursions (module docstring of ``composite``)."""
        exponents = graded_exponents(self.dimension, self.degree)
        U = [self[e] for e in exponents]
        W = _recursion(name, U, tuple(exponents), exponent)
        return Series(dict(zip(exponents, W, strict=True)), self.degree, self.dimension)


def _recursion(name: str, U: list, exponents: tuple[Exponent, ...], a) -> list:
    """The composite recursions of :mod:`~dtmgen.transform.composite`, on symbolic coefficients."""
    index = {e: i for i, e in enumerate(exponents)}
    W = [sp.Integer(0)] * len(exponents)
    V = [sp.Integer(0)] * len(exponents)  # sin/cos: the companion; tanh: w^2
    u0 = U[0]
    first = {
        "exp": sp.exp(u0),
        "log": sp.log(u0),
        "power": u0**a if a is not None else None,
        "sin": sp.sin(u0),
        "cos": sp.cos(u0),
        "sinh": sp.sinh(u0),
        "cosh": sp.cosh(u0),
        "tanh": sp.tanh(u0),
    }
    if name not in first:
        raise SceneError(f"no DTM recursion for the function {name!r} of a field")
    W[0] = first[name]
    if name in ("sin", "cos"):
        S, C = (
            [sp.sin(u0)] + [sp.Integer(0)] * (len(exponents) - 1),
            [sp.cos(u0)] + [sp.Integer(0)] * (len(exponents) - 1),
        )
    if name in ("sinh", "cosh"):
        S, C = (
            [sp.sinh(u0)] + [sp.Integer(0)] * (len(exponents) - 1),
            [sp.cosh(u0)] + [sp.Integer(0)] * (len(exponents) - 1),
        )
    if name == "tanh":
        V[0] = W[0] ** 2
    for k in range(1, len(exponents)):
        e = exponents[k]
        d = next(i for i, v in enumerate(e) if v)
        kd = e[d]
        splits = [(r, tuple(x - y for x, y in zip(e, r, strict=True))) for r in _below(e) if any(r)]
        if name == "exp":
            W[k] = sum((r[d] * U[index[r]] * W[index[s]] for r, s in splits), sp.Integer(0)) / kd
        elif name == "log":
            inner = sum((r[d] * W[index[r]] * U[index[s]] for r, s in splits if any(s)), sp.Integer(0))
            W[k] = (kd * U[k] - inner) / (kd * u0)
        elif name == "power":
            W[k] = sum(((a * r[d] - (kd - r[d])) * U[index[r]] * W[index[s]] for r, s in splits), sp.Integer(0)) / (
                kd * u0
            )
        elif name in ("sin", "cos", "sinh", "cosh"):
            sign = 1 if name in ("sinh", "cosh") else -1
            S[k] = sum((r[d] * U[index[r]] * C[index[s]] for r, s in splits), sp.Integer(0)) / kd
            C[k] = sign * sum((r[d] * U[index[r]] * S[index[s]] for r, s in splits), sp.Integer(0)) / kd
            W[k] = S[k] if name in ("sin", "sinh") else C[k]
        elif name == "tanh":
            W[k] = (
                sum((r[d] * U[index[r]] * ((1 if not any(s) else 0) - V[index[s]]) for r, s in splits), sp.Integer(0))
                / kd
            )
            V[k] = W[0] * W[k] + sum((W[index[r]] * W[index[s]] for r, s in splits), sp.Integer(0))
    return [sp.expand(w) for w in W]


def _below(e: Exponent):
    return itertools.product(*(range(v + 1) for v in e))


FUNCTIONS = {
    sp.exp: "exp",
    sp.log: "log",
    sp.sin: "sin",
    sp.cos: "cos",
    sp.sinh: "sinh",
    sp.cosh: "cosh",
    sp.tanh: "tanh",
}


def equation_series(
    expr: sp.Expr,
    coordinates: Sequence[sp.Symbol],
    fields: Sequence[sp.Expr],
    degree: int,
    where: str = "",
) -> Series:
    """The local Taylor series of ``expr`` (fields, their derivatives, known functions) about a
    node, to total degree ``degree``, with the fields' coefficients as :func:`coefficient_symbol`
    symbols; the series' coefficient at ``k`` is the equation's DTM relation at ``k``."""
    coordinates = tuple(coordinates)
    fields = tuple(fields)
    dim = len(coordinates)
    nodes = node_symbols(coordinates)

    def field_series(f: int, alpha: Exponent) -> Series:
        out = {}
        for e in graded_exponents(dim, degree):
            weight = prod(factorial(a + b) // factorial(a) for a, b in zip(e, alpha, strict=True))
            out[e] = weight * coefficient_symbol(f, tuple(a + b for a, b in zip(e, alpha, strict=True)))
        return Series(out, degree, dim)

    def known(node: sp.Expr) -> Series:
        return Series(
            {e: taylor_coefficient(node, coordinates, e, nodes) for e in graded_exponents(dim, degree)}, degree, dim
        )

    @cache
    def walk(node: sp.Expr) -> Series:
        if not (node.atoms(AppliedUndef) & set(fields)):
            return known(node)
        if node in fields:
            return field_series(fields.index(node), (0,) * dim)
        if isinstance(node, sp.Derivative):
            if node.expr not in fields:
                return walk(node.doit()) if node.doit() != node else _refuse(node)
            counts = dict(node.variable_count)
            return field_series(fields.index(node.expr), tuple(int(counts.get(c, 0)) for c in coordinates))
        if isinstance(node, sp.Add):
            total = walk(node.args[0])
            for arg in node.args[1:]:
                total = total + walk(arg)
            return total
        if isinstance(node, sp.Mul):
            total = walk(node.args[0])
            for arg in node.args[1:]:
                total = total * walk(arg)
            return total
        if isinstance(node, sp.Pow):
            base, exponent = node.args
            if exponent.atoms(AppliedUndef) & set(fields):
                return _refuse(node)
            if exponent.is_Integer and exponent > 0:
                return walk(base).power(int(exponent))
            if not exponent.free_symbols & set(coordinates):
                return walk(base).apply("power", exponent)
            return _refuse(node)
        if type(node) in FUNCTIONS and len(node.args) == 1:
            return walk(node.args[0]).apply(FUNCTIONS[type(node)])
        return _refuse(node)

    def _refuse(node):
        raise SceneError(
            "dtmgen has no DTM rule for this function of a field; the rules cover sums, products, powers, "
            f"derivatives and {sorted(set(FUNCTIONS.values()))} of fields",
            where=where,
            text=str(node),
        )

    return walk(sp.expand(expr.doit(), power_exp=False, power_base=False, log=False, mul=True, multinomial=False))


class NonlinearEquation:
    """An equation with a function of a field (``exp(u)``, ``u^(1/2)``, ``1/(1 + u)``, ...), whose
    relations come from its local series (:func:`equation_series`) rather than term by term.

    It offers what code generation and ``dtmgen show`` need of a transformed equation: its order,
    the multi-indices of its relations within a truncation, and the relation at an index."""

    is_linear = False
    has_source = False
    terms = ()
    source = sp.Integer(0)

    def __init__(self, label: str, key: str, expression: sp.Expr, coordinates, fields, field_names):
        self.label, self.key, self.expression = label, key, expression
        self.coordinates, self.fields, self.field_names = tuple(coordinates), tuple(fields), tuple(field_names)

    @property
    def dimension(self) -> int:
        return len(self.coordinates)

    @property
    def order(self) -> int:
        orders = [
            sum(int(n) for _, n in d.variable_count)
            for d in self.expression.doit().atoms(sp.Derivative)
            if d.expr in self.fields
        ]
        return max(orders, default=0)

    @property
    def variable_coefficients(self) -> bool:
        return bool(self.expression.free_symbols & set(self.coordinates))

    def indices(self, order: int, axes: tuple[int, ...] | None = None) -> list[tuple[int, ...]]:
        """Multi-indices whose relation stays within a truncation of total degree ``order``."""
        top = order - self.order
        if top < 0:
            return []
        axes = tuple(range(self.dimension)) if axes is None else axes
        from .multiindex import exponents_of_degree

        return [
            alpha
            for degree in range(top + 1)
            for alpha in exponents_of_degree(self.dimension, degree)
            if all(a == 0 for d, a in enumerate(alpha) if d not in axes)
        ]

    def relations(self, order: int) -> dict[tuple[int, ...], sp.Expr]:
        """The relation (left-hand side, ``= 0``) at every index within the truncation."""
        indices = self.indices(order)
        degree = max((sum(k) for k in indices), default=0)
        series = equation_series(self.expression, self.coordinates, self.fields, degree, where=self.label)
        return {k: series[k] for k in indices}

    def symbolic(self) -> sp.Eq:
        """Stands for the relations in displays: the k-th Taylor coefficient of the equation is zero."""
        return sp.Eq(sp.Symbol(f"[coefficient k of ({sp.sstr(self.expression)})]"), 0, evaluate=False)

    def coefficient_transforms(self) -> dict:
        return {}

    def coefficient_bases(self) -> tuple[sp.IndexedBase, ...]:
        names: list[str] = []
        for n in self.field_names:
            cand = n[0].upper() + n[1:]
            while cand in names:
                cand += "_"
            names.append(cand)
        return tuple(sp.IndexedBase(n) for n in names)

    def source_base(self) -> sp.IndexedBase:
        return sp.IndexedBase("F")


def has_field_function(expr: sp.Expr, fields) -> bool:
    """Whether a field (or a derivative of one) appears inside a function, a denominator or a
    non-integer power: such an equation needs the series form (:class:`NonlinearEquation`)."""
    fields = set(fields)
    for node in sp.preorder_traversal(expr):
        if isinstance(node, sp.Function) and not isinstance(node, AppliedUndef | sp.Derivative):
            if node.atoms(AppliedUndef) & fields:
                return True
        if isinstance(node, sp.Pow) and node.base.atoms(AppliedUndef) & fields:
            if not (node.exp.is_Integer and node.exp > 0):
                return True
    return False
