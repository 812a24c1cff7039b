"""Split an equation into the terms the DTM theorems act on.

Every additive term of ``lhs - rhs`` is ``c(x) * D^a1 u1 * D^a2 u2 * ...``: a known
coefficient ``c`` (numbers, parameters, the outward normal, any function of the
coordinates) times zero or more derivatives of the unknown fields. Terms without a field
form the known source ``f``; the equation then reads ``sum of terms = f``.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import sympy as sp
from sympy.core.function import AppliedUndef

from ..scene.errors import SceneError


@dataclass(frozen=True, order=True)
class FieldFactor:
    """``D^derivative`` of field number ``field`` (multi-index over the coordinates)."""

    field: int
    derivative: tuple[int, ...]

    @property
    def order(self) -> int:
        return sum(self.derivative)


@dataclass(frozen=True)
class Term:
    """``coefficient * prod(factors)``; a term with two or more factors is nonlinear."""

    coefficient: sp.Expr
    factors: tuple[FieldFactor, ...]

    def is_constant(self, coordinates: tuple[sp.Symbol, ...]) -> bool:
        return not (self.coefficient.free_symbols & set(coordinates))


def decompose(
    expr: sp.Expr,
    coordinates: tuple[sp.Symbol, ...],
    fields: tuple[sp.Expr, ...],
    *,
    where: str = "",
) -> tuple[tuple[Term, ...], sp.Expr]:
    """Terms of ``expr = 0`` and its source: ``expr = sum(terms) - source``."""
    expanded = sp.expand(expr.doit(), power_exp=False, power_base=False, log=False)
    grouped: dict[tuple[FieldFactor, ...], sp.Expr] = defaultdict(lambda: sp.Integer(0))
    source = sp.Integer(0)
    for term in sp.Add.make_args(expanded):
        coefficient = sp.Integer(1)
        factors: list[FieldFactor] = []
        for factor in sp.Mul.make_args(term):
            found = _field_factor(factor, coordinates, fields)
            if found is not None:
                factors.extend(found)
            elif factor.atoms(AppliedUndef) & set(fields) or _has_field_derivative(factor, fields):
                raise SceneError(
                    "an unknown field appears inside a function, a denominator or a non-integer "
                    "power; the DTM theorems (Th. 1-16) cover sums, derivatives and products of "
                    "fields only",
                    where=where,
                    text=str(factor),
                )
            else:
                coefficient *= factor
        if factors:
            key = tuple(sorted(factors))
            grouped[key] += coefficient
        else:
            source -= coefficient
    terms = tuple(Term(sp.factor_terms(c), key) for key, c in sorted(grouped.items(), key=_term_key) if c != 0)
    return terms, source


def _term_key(item: tuple[tuple[FieldFactor, ...], sp.Expr]):
    factors = item[0]
    return (len(factors), [(-f.order, f.field, tuple(-d for d in f.derivative)) for f in factors])


def _has_field_derivative(expr: sp.Expr, fields: tuple[sp.Expr, ...]) -> bool:
    return any(d.expr in fields for d in expr.atoms(sp.Derivative))


def _field_factor(
    factor: sp.Expr, coordinates: tuple[sp.Symbol, ...], fields: tuple[sp.Expr, ...]
) -> list[FieldFactor] | None:
    base, power = factor, 1
    if isinstance(factor, sp.Pow) and factor.exp.is_Integer and factor.exp > 0:
        base, power = factor.base, int(factor.exp)
    if base in fields:
        return [FieldFactor(fields.index(base), (0,) * len(coordinates))] * power
    if isinstance(base, sp.Derivative) and base.expr in fields:
        counts = dict(base.variable_count)
        alpha = tuple(int(counts.get(c, 0)) for c in coordinates)
        return [FieldFactor(fields.index(base.expr), alpha)] * power
    return None
