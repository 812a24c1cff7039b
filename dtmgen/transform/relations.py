"""DTM recursion relations of one equation (Theorems 1-16 of §4.2.4, any dimension).

About a node ``x_i`` every unknown is ``u(x) = sum_k U(k) (x - x_i)^k`` (Eq. 4.10, 4.17).
The theorems map each term of the equation to a relation between transformed
coefficients at the multi-index ``k``:

* linearity (Th. 1, 2, 7, 8): sums and constant factors carry over;
* derivatives (Th. 3, 4, 9-11): ``D^a u -> prod_d (k_d+1)...(k_d+a_d) U(k+a)``;
* known coefficients ``c(x)``, monomials included (Th. 6, 13 as shifts): a convolution
  with the transform ``C(r)`` of ``c`` about the node, ``sum_{r<=k} C(r) ...(k-r)``;
* products of unknowns and their derivatives (Th. 5, 12, 14-16): convolutions over all
  splittings of ``k``;
* the known source ``f`` transforms to ``F(k)`` (Eq. 5.5).

A :class:`TransformedEquation` gives the relation symbolically in the index variables
(:meth:`~TransformedEquation.symbolic`) and instantiated for a concrete multi-index
(:meth:`~TransformedEquation.instantiate`).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping
from dataclasses import dataclass
from math import factorial, prod
from typing import NamedTuple

import sympy as sp

from .multiindex import box, exponents_of_degree, splits
from .taylor import node_symbols, taylor_coefficient
from .terms import FieldFactor, Term

INDEX_NAMES = {1: ("k",), 2: ("k", "h"), 3: ("k", "h", "m")}


def index_symbols(dimension: int) -> tuple[sp.Symbol, ...]:
    """The thesis's index variables: ``k`` (1D), ``k, h`` (2D), ``k, h, m`` (3D)."""
    return tuple(sp.Symbol(n, integer=True, nonnegative=True) for n in INDEX_NAMES[dimension])


class Coef(NamedTuple):
    """Taylor coefficient ``U_field(exponent)`` of an unknown field about the node."""

    field: int
    exponent: tuple[int, ...]

    @property
    def degree(self) -> int:
        return sum(self.exponent)


class SourceCoef(NamedTuple):
    """Transform ``F(exponent)`` of the known right-hand side of equation ``key``."""

    key: str
    exponent: tuple[int, ...]


@dataclass(frozen=True)
class Relation:
    """One instantiated relation: ``sum linear + sum nonlinear = source``.

    Coefficient values may depend on the node coordinates (variable coefficients).
    """

    label: str
    index: tuple[int, ...]
    linear: Mapping[Coef, sp.Expr]
    nonlinear: Mapping[tuple[Coef, ...], sp.Expr]
    source: SourceCoef | None

    @property
    def coefficients(self) -> frozenset[Coef]:
        found = set(self.linear)
        for key in self.nonlinear:
            found.update(key)
        return frozenset(found)

    def lhs(self, values: Mapping[Coef, sp.Expr]) -> sp.Expr:
        """Left-hand side with every coefficient replaced by ``values[coef]``."""
        total = sum((c * values[k] for k, c in self.linear.items()), sp.Integer(0))
        for key, c in self.nonlinear.items():
            total += c * prod(values[k] for k in key)
        return total


@dataclass(frozen=True)
class TransformedEquation:
    """The differential transform of one equation ``sum(terms) = source``."""

    label: str
    key: str
    terms: tuple[Term, ...]
    source: sp.Expr
    coordinates: tuple[sp.Symbol, ...]
    field_names: tuple[str, ...]

    @property
    def dimension(self) -> int:
        return len(self.coordinates)

    @property
    def order(self) -> int:
        """Highest derivative order of a field in the equation."""
        return max(f.order for t in self.terms for f in t.factors)

    @property
    def is_linear(self) -> bool:
        return all(len(t.factors) == 1 for t in self.terms)

    @property
    def has_source(self) -> bool:
        return self.source != 0

    @property
    def variable_coefficients(self) -> bool:
        return not all(t.is_constant(self.coordinates) for t in self.terms)

    # -- instantiation -------------------------------------------------------------
    def indices(self, order: int, axes: tuple[int, ...] | None = None) -> list[tuple[int, ...]]:
        """Multi-indices whose relation stays within a truncation of total degree ``order``.

        The relation at ``k`` involves coefficients up to degree ``|k| + self.order``. With
        ``axes`` only indices that vanish off those axes are returned: a boundary equation
        holds along its face, so only its tangential transforms are relations (Eq. 5.17).
        """
        top = order - self.order
        if top < 0:
            return []
        axes = tuple(range(self.dimension)) if axes is None else axes
        out = []
        for degree in range(top + 1):
            for alpha in exponents_of_degree(self.dimension, degree):
                if all(a == 0 for d, a in enumerate(alpha) if d not in axes):
                    out.append(alpha)
        return out

    def instantiate(self, index: tuple[int, ...], node: tuple[sp.Expr, ...] | None = None) -> Relation:
        """The relation at a concrete multi-index ``index`` (coefficients about ``node``)."""
        index = tuple(int(i) for i in index)
        if len(index) != self.dimension or min(index) < 0:
            raise ValueError(f"index {index} is not a multi-index of dimension {self.dimension}")
        node = node_symbols(self.coordinates) if node is None else node
        linear: dict[Coef, sp.Expr] = defaultdict(lambda: sp.Integer(0))
        nonlinear: dict[tuple[Coef, ...], sp.Expr] = defaultdict(lambda: sp.Integer(0))
        for term in self.terms:
            constant = term.is_constant(self.coordinates)
            shifts = [(0,) * self.dimension] if constant else list(box(index))
            for r in shifts:
                c = term.coefficient if constant else taylor_coefficient(term.coefficient, self.coordinates, r, node)
                if c == 0:
                    continue
                rest = tuple(i - s for i, s in zip(index, r, strict=True))
                for split in splits(rest, len(term.factors)):
                    weight = c
                    key = []
                    for s, f in zip(split, term.factors, strict=True):
                        weight *= _rising(s, f.derivative)
                        key.append(Coef(f.field, tuple(a + b for a, b in zip(s, f.derivative, strict=True))))
                    if len(key) == 1:
                        linear[key[0]] += weight
                    else:
                        nonlinear[tuple(sorted(key))] += weight
        source = SourceCoef(self.key, index) if self.has_source else None
        return Relation(
            self.label,
            index,
            {k: v for k, v in linear.items() if v != 0},
            {k: v for k, v in nonlinear.items() if v != 0},
            source,
        )

    def source_coefficient(self, index: tuple[int, ...], node: tuple[sp.Expr, ...] | None = None) -> sp.Expr:
        """``F(index)`` of the known right-hand side about ``node`` (Eq. 5.5)."""
        return taylor_coefficient(self.source, self.coordinates, tuple(index), node)

    # -- symbolic form ---------------------------------------------------------------
    def coefficient_bases(self) -> tuple[sp.IndexedBase, ...]:
        """Display names of the transformed fields: ``T -> T``, ``v -> V`` (thesis style)."""
        names: list[str] = []
        for n in self.field_names:
            cand = n[0].upper() + n[1:]
            while cand in names:
                cand += "_"
            names.append(cand)
        return tuple(sp.IndexedBase(n) for n in names)

    def source_base(self) -> sp.IndexedBase:
        return sp.IndexedBase("G" if self.key.startswith("bc") else "F")

    def symbolic(self) -> sp.Eq:
        """The transformed equation in the index variables (e.g. Eq. 5.5, 5.11, 5.51)."""
        k = index_symbols(self.dimension)
        bases = self.coefficient_bases()
        total = sp.Integer(0)
        for j, term in enumerate(self.terms):
            total += self._symbolic_term(j, term, k, bases)
        rhs = self.source_base()[k] if self.has_source else sp.Integer(0)
        return sp.Eq(total, rhs, evaluate=False)

    def coefficient_transforms(self) -> dict[sp.IndexedBase, sp.Expr]:
        """Legend for the symbolic form: ``C_j`` is the transform of term ``j``'s coefficient."""
        return {
            sp.IndexedBase(f"C{j}"): t.coefficient
            for j, t in enumerate(self.terms)
            if not t.is_constant(self.coordinates)
        }

    def _symbolic_term(self, j: int, term: Term, k, bases) -> sp.Expr:
        dim = self.dimension
        constant = term.is_constant(self.coordinates)
        parts = len(term.factors) + (0 if constant else 1)
        # Dummy multi-indices R_1..R_{parts-1}; the last part takes what is left of k.
        dummies = [tuple(sp.Symbol(_dummy_name(p, d, dim), integer=True) for d in range(dim)) for p in range(parts - 1)]
        pieces = list(dummies)
        remaining = tuple(k[d] - sum(p[d] for p in dummies) for d in range(dim))
        pieces.append(remaining)
        expr = term.coefficient if constant else sp.Integer(1)
        offset = 0
        if not constant:
            expr *= sp.IndexedBase(f"C{j}")[pieces[0]]
            offset = 1
        for f, piece in zip(term.factors, pieces[offset:], strict=True):
            weight = prod(
                (piece[d] + m for d in range(dim) for m in range(1, f.derivative[d] + 1)),
                start=sp.Integer(1),
            )
            expr *= weight * bases[f.field][tuple(piece[d] + f.derivative[d] for d in range(dim))]
        limits = []
        used: list[tuple[sp.Expr, ...]] = []
        for dummy in dummies:
            for d in range(dim):
                upper = k[d] - sum(u[d] for u in used)
                limits.append((dummy[d], 0, upper))
            used.append(dummy)
        return sp.Sum(expr, *limits) if limits else expr


def _dummy_name(part: int, axis: int, dimension: int) -> str:
    letter = "rst"[part] if part < 3 else f"r{part}"
    return letter if dimension == 1 else f"{letter}{axis + 1}"


def _rising(s: tuple[int, ...], a: tuple[int, ...]) -> int:
    """``prod_d (s_d + 1) ... (s_d + a_d)`` of Theorems 4 and 11."""
    return prod(factorial(si + ai) // factorial(si) for si, ai in zip(s, a, strict=True))


__all__ = [
    "Coef",
    "FieldFactor",
    "Relation",
    "SourceCoef",
    "Term",
    "TransformedEquation",
    "index_symbols",
]
