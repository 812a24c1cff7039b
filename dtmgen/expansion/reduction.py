"""Truncation and the reduced local expansion (thesis Eq. 5.5-5.6, 5.11-5.12, 5.15-5.16).

Each node carries, per field, the Taylor expansion of total degree ``order`` about itself
(Eq. 4.10, 4.17). The PDE relations whose coefficients all lie within that truncation are
linear equations ``A c = B s`` between the Taylor coefficients ``c`` and the transforms
``s`` of the source terms. Solving them for *dependent* coefficients leaves

    c = R a + K s                                                       (reduced form)

with ``a`` the free coefficients: the node's expansion is ``P(x - x_i) R a`` plus the known
part ``P(x - x_i) K s``. Pivots are taken on the coefficient that comes *last* in the graded
order among the coefficients of the equation's own field (so ``T(0,2)`` is eliminated in
favour of ``T(2,0)``, as the thesis does; for the plate, U(0,2) and V(0,2)), and the
first ``terms`` free coefficients in graded order are kept (the others set to zero), which
reproduces the thesis's configurations (Eq. 5.12 is order 3 with 6 terms).

The unreduced form (full basis plus the constraint rows ``A``, ``B``) is kept as well:
SSPH and the unreduced DTM variants use it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import sympy as sp

from ..scene.errors import SceneError
from ..scene.model import NORMALS
from ..transform.engine import SceneTransform
from ..transform.multiindex import graded_exponents
from ..transform.relations import Coef, Relation, SourceCoef

FAMILIES = ("dtm", "ssph")


@dataclass(frozen=True)
class BoundaryBlock:
    """Instantiated relations of one boundary equation on one part: ``rows c = sources``."""

    part: str
    kind: str
    label: str
    relations: tuple[Relation, ...]
    rows: sp.Matrix  # (n_relations, n_coefficients); on a curved part, functions of nx, ny, nz
    sources: tuple[SourceCoef | None, ...]  # one per relation (None: homogeneous)
    data: tuple[sp.Expr, ...]  # the source transforms, functions of the node coordinates (and normal)
    curved: bool = False


@dataclass(frozen=True)
class LocalExpansion:
    """The local expansion every node carries, for one (scene, family, order, terms)."""

    transform: SceneTransform
    family: str
    order: int
    terms: int | None
    exponents: tuple[tuple[int, ...], ...]
    coefficients: tuple[Coef, ...]
    constraints: tuple[Relation, ...]
    constraint_matrix: sp.Matrix
    constraint_sources: sp.Matrix
    sources: tuple[SourceCoef, ...]
    source_data: tuple[sp.Expr, ...]
    free: tuple[Coef, ...]
    dependent: tuple[Coef, ...]
    reduction: sp.Matrix
    known: sp.Matrix
    boundary: Mapping[str, tuple[BoundaryBlock, ...]]

    @property
    def dimension(self) -> int:
        return self.transform.scene.dimension

    @property
    def field_count(self) -> int:
        return len(self.transform.scene.fields)

    def basis_expressions(self, offsets: tuple[sp.Symbol, ...]) -> list[list[sp.Expr]]:
        """Reduced basis per field: ``basis[f][j]`` multiplies free coefficient ``j``.

        For the homogeneous Laplace equation at order 3 with 6 terms this is the P of
        Eq. 5.12: ``[1, X, Y, X^2 - Y^2, X Y, X^3 - 3 X Y^2]``.
        """
        return self._combine(self.reduction, offsets)

    def known_expressions(self, offsets: tuple[sp.Symbol, ...]) -> list[list[sp.Expr]]:
        """Known part per field: ``known[f][s]`` multiplies source transform ``s``."""
        return self._combine(self.known, offsets)

    def _combine(self, matrix: sp.Matrix, offsets: tuple[sp.Symbol, ...]) -> list[list[sp.Expr]]:
        n = len(self.exponents)
        monomials = [sp.Mul(*(x**e for x, e in zip(offsets, exp, strict=True))) for exp in self.exponents]
        out = []
        for f in range(self.field_count):
            block = matrix[f * n : (f + 1) * n, :]
            out.append([sp.expand(sum(block[i, j] * monomials[i] for i in range(n))) for j in range(block.cols)])
        return out


def _preference(coef: Coef, position: Mapping[tuple[int, ...], int]) -> tuple[int, int, int]:
    """Graded order across fields: degree, place within the degree, then field."""
    return (coef.degree, position[coef.exponent], coef.field)


def expand(st: SceneTransform, order: int, terms: int | None = None, family: str = "dtm") -> LocalExpansion:
    """Truncate at total degree ``order`` and (family ``dtm``) reduce by the PDE relations."""
    scene = st.scene
    where = f"{scene.origin}"
    if family not in FAMILIES:
        raise SceneError(f"unknown method family {family!r}; choose one of {list(FAMILIES)}")
    if not isinstance(order, int) or isinstance(order, bool) or order < 1:
        raise SceneError(f"order must be a positive integer, got {order!r}")
    if not st.numeric:
        raise ValueError("expand() needs a transform with numeric parameters (transform(scene, numeric=True))")
    if st.order > order:
        raise SceneError(
            f"the PDE has derivatives of order {st.order} but the expansion carries order {order}; "
            f"use --order {st.order} or higher",
            where=where,
        )
    if not st.is_linear:
        raise SceneError(
            "the scene is nonlinear: its relations are derived (dtmgen show) but the reduced "
            "expansion and code generation need linear equations",
            where=where,
        )
    for eq in st.pde:
        if eq.variable_coefficients:
            raise SceneError(
                f"{eq.label} has coefficients that depend on the coordinates; the transform "
                "derives their relations (dtmgen show) but code generation supports constant "
                "coefficients only for now",
                where=where,
            )
    if family == "ssph" and terms is not None:
        raise SceneError("terms selects free coefficients of the reduced (dtm) family; ssph uses the full basis")

    exponents = tuple(graded_exponents(scene.dimension, order))
    position = {e: i for i, e in enumerate(exponents)}
    coefficients = tuple(Coef(f, e) for f in range(len(scene.fields)) for e in exponents)
    column = {c: i for i, c in enumerate(coefficients)}

    constraints = tuple(eq.instantiate(a) for eq in st.pde for a in eq.indices(order))
    sources = tuple(dict.fromkeys(r.source for r in constraints if r.source is not None))
    source_col = {s: i for i, s in enumerate(sources)}
    eq_by_key = {eq.key: eq for eq in st.pde}
    source_data = tuple(eq_by_key[s.key].source_coefficient(s.exponent) for s in sources)
    a_mat = sp.zeros(len(constraints), len(coefficients))
    b_mat = sp.zeros(len(constraints), len(sources))
    for r, rel in enumerate(constraints):
        for c, value in rel.linear.items():
            a_mat[r, column[c]] = value
        if rel.source is not None:
            b_mat[r, source_col[rel.source]] = 1

    if family == "ssph":
        free, dependent = coefficients, ()
        reduction, known = sp.eye(len(coefficients)), sp.zeros(len(coefficients), len(sources))
    else:
        row_fields = [int(r.label.split("[")[1].rstrip("]")) for r in constraints]  # equation i governs field i
        free, dependent, reduction, known = _reduce(a_mat, b_mat, coefficients, position, terms, where, row_fields)

    boundary = {
        part: tuple(_boundary_block(be, order, column, not scene.domain.is_planar(part)) for be in items)
        for part, items in st.boundary.items()
    }
    return LocalExpansion(
        st,
        family,
        order,
        terms,
        exponents,
        coefficients,
        constraints,
        a_mat,
        b_mat,
        sources,
        source_data,
        free,
        dependent,
        reduction,
        known,
        boundary,
    )


def _reduce(a_mat, b_mat, coefficients, position, terms, where, row_fields):
    """Gauss-Jordan elimination with the pivot rule of the module docstring.

    Row ``r`` (a relation of the PDE for field ``row_fields[r]``) is solved for a coefficient
    of its own field when it has one, the latest in the graded order among them; otherwise for
    the latest coefficient of any field. For one field this is "the latest coefficient"
    (Eq. 5.6, 5.12); for systems it keeps each equation governing its own field, so the
    elimination never removes the mixed terms that carry the coupling (Eq. 5.52).
    """
    n_full, n_src = len(coefficients), b_mat.cols
    rank = {i: _preference(coefficients[i], position) for i in range(n_full)}
    pivot_rows: dict[int, list] = {}  # pivot column -> row over [coefficients | sources]
    for r in range(a_mat.rows):
        row = [sp.Rational(a_mat[r, j]) for j in range(n_full)] + [sp.Rational(b_mat[r, j]) for j in range(n_src)]
        for col, prow in pivot_rows.items():
            if row[col] != 0:
                factor = row[col]
                row = [a - factor * b for a, b in zip(row, prow, strict=True)]
        candidates = [j for j in range(n_full) if row[j] != 0]
        if not candidates:
            if any(row[n_full:]):
                raise SceneError("the PDE relations are inconsistent (a source term without unknowns)", where=where)
            continue  # a relation implied by the others
        own = [j for j in candidates if coefficients[j].field == row_fields[r]]
        col = max(own or candidates, key=lambda j: rank[j])
        row = [v / row[col] for v in row]
        for other, prow in pivot_rows.items():
            if prow[col] != 0:
                factor = prow[col]
                pivot_rows[other] = [a - factor * b for a, b in zip(prow, row, strict=True)]
        pivot_rows[col] = row
    dependent_idx = set(pivot_rows)
    free_all = sorted((i for i in range(n_full) if i not in dependent_idx), key=lambda i: rank[i])
    if terms is None:
        kept = free_all
    else:
        if isinstance(terms, bool) or not isinstance(terms, int) or not 1 <= terms <= len(free_all):
            raise SceneError(
                f"terms must be between 1 and {len(free_all)} (the free coefficients at this order), got {terms!r}",
                where=where,
            )
        kept = free_all[:terms]
    reduction = sp.zeros(n_full, len(kept))
    known = sp.zeros(n_full, n_src)
    for j, i in enumerate(kept):
        reduction[i, j] = 1
    for i, prow in pivot_rows.items():
        for j, f in enumerate(kept):
            reduction[i, j] = -prow[f]
        for k in range(n_src):
            known[i, k] = prow[n_full + k]
    free = tuple(coefficients[i] for i in kept)
    dependent = tuple(coefficients[i] for i in sorted(dependent_idx, key=lambda i: rank[i]))
    return free, dependent, reduction, known


def _boundary_block(be, order: int, column: Mapping[Coef, int], curved: bool) -> BoundaryBlock:
    eq = be.equation
    relations = tuple(eq.instantiate(a) for a in eq.indices(order, be.axes))
    rows = sp.zeros(len(relations), len(column))
    for r, rel in enumerate(relations):
        for c, value in rel.linear.items():
            if c not in column:
                continue  # cannot happen within the truncation; kept for safety of indices()
            if value.free_symbols - set(NORMALS):
                raise SceneError(
                    f"{eq.label}: boundary coefficients that depend on the coordinates are not "
                    "supported by code generation yet"
                )
            rows[r, column[c]] = value
    sources = tuple(rel.source for rel in relations)
    data = tuple(eq.source_coefficient(rel.index) if rel.source else sp.Integer(0) for rel in relations)
    return BoundaryBlock(be.part, be.kind, eq.label, relations, rows, sources, data, curved)
