"""Render a local expansion into a numpy module with the jinja2 template ``module.py.j2``."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import sympy as sp

from .._version import __version__
from ..expansion.reduction import LocalExpansion
from ..scene.model import NORMALS
from ..transform.series import coefficient_symbol
from ..transform.taylor import node_symbols
from . import printer
from .hashing import generator_fingerprint, request_key, scene_hash
from .seal import seal
from .shared import shared_columns
from .template import TEMPLATE_NAME, compiled_template, module_filename, template_text  # noqa: F401  (re-exported)

OFFSET_NAMES = ("dx", "dy", "dz")


@dataclass(frozen=True)
class GeneratedModule:
    """Source text of one generated module and what it was made from."""

    expansion: LocalExpansion
    text: str
    key: str

    @property
    def filename(self) -> str:
        return module_filename(
            self.expansion.transform.scene.name,
            self.expansion.family,
            self.expansion.order,
            self.expansion.terms,
        )


def render(expansion: LocalExpansion) -> GeneratedModule:
    """Deterministic module text (same expansion, same bytes), sealed with its checksum."""
    body = compiled_template().render(**_context(expansion))
    scene = expansion.transform.scene
    keep = tuple(p.name for p in expansion.parameters)
    key = request_key(scene, expansion.family, expansion.order, expansion.terms, template_text(), keep)
    return GeneratedModule(expansion, seal(body), key)


def _context(le: LocalExpansion) -> dict:
    scene = le.transform.scene
    dim = scene.dimension
    nodes = node_symbols(scene.coordinates)
    to_coords = dict(zip(nodes, scene.coordinates, strict=True))

    def flat_index(e: tuple[int, ...]) -> str:
        return repr(tuple(int(v) for v in e))

    def column(expr: sp.Expr) -> str:
        return printer.expression(sp.sympify(expr).xreplace(to_coords))

    boundary = []
    normals = [n.name for n in NORMALS[:dim]]
    coordinate_names = [c.name for c in scene.coordinates]
    for part, blocks in le.boundary.items():
        curved = any(b.curved for b in blocks)
        varying = any(b.varying for b in blocks)
        index, kinds, values, entries = [], [], [], []
        matrix = sp.Matrix.vstack(*(b.rows for b in blocks)) if blocks else sp.zeros(0, len(le.coefficients))
        for block in blocks:
            for rel, value in zip(block.relations, block.data, strict=True):
                index.append(flat_index(rel.index))
                kinds.append(block.kind)
                values.append(value)
        data_temporaries, data = _data_columns(values, to_coords)
        temporaries = []
        if varying:
            temporaries, entries = _shared_entries(matrix, to_coords)
        elif curved:
            entries = _entries(matrix, column)
        arguments = (coordinate_names if varying else []) + (normals if curved else [])
        boundary.append(
            {
                "name": part,
                "rows": [] if curved or varying else printer.matrix_rows(matrix),
                "index": _tuple(index),
                "kinds": _tuple(f'"{k}"' for k in kinds),
                "data": data,
                "data_temporaries": data_temporaries,
                "data_count": len(values),
                "curved": curved,
                "varying": varying,
                "function": curved or varying,
                "arguments": arguments,
                "arguments_literal": _tuple(f'"{a}"' for a in arguments),
                "entries": entries,
                "temporaries": temporaries,
                "shape": (matrix.rows, matrix.cols),
            }
        )
    varying = le.varying
    column_of = {c: i for i, c in enumerate(le.coefficients)}
    constraint_temporaries, constraint_entries = (
        _shared_entries(le.constraint_matrix, to_coords) if varying and not le.nonlinear else ([], [])
    )

    context = {
        **_eigen_context(le, to_coords),
        "scene_name": scene.name,
        "scene_hash": scene_hash(scene),
        "version": __version__,
        "fingerprint": generator_fingerprint(),
        "family": le.family,
        "order": le.order,
        "terms": le.terms,
        "summary": _summary(le),
        "coordinates": [c.name for c in scene.coordinates],
        "fields": list(scene.field_names),
        "exponents": [repr(list(e)) for e in le.exponents],
        "free": [f"({c.field}, {flat_index(c.exponent)})" for c in le.free],
        "dependent": [f"({c.field}, {flat_index(c.exponent)})" for c in le.dependent],
        "reduction": [] if varying else printer.matrix_rows(le.reduction),
        "known": [] if varying else printer.matrix_rows(le.known),
        "varying": varying,
        "any_varying_boundary": any(p["varying"] for p in boundary),
        "constraint_temporaries": constraint_temporaries,
        "constraint_entries": constraint_entries,
        "constraint_shape": (le.constraint_matrix.rows, le.constraint_matrix.cols),
        "pivot_rows": _tuple(str(r) for r in le.pivot_rows),
        "pivot_blocks": _tuple(f"({lo}, {hi})" for lo, hi in _degree_blocks(le.dependent)),
        "pivot_structure": [
            _tuple(str(c) for c in range(le.constraint_matrix.cols) if le.constraint_matrix[r, c] != 0)
            for r in le.pivot_rows
        ]
        if varying
        else [],
        "dependent_columns": _tuple(str(column_of[c]) for c in le.dependent),
        "free_columns": _tuple(str(column_of[c]) for c in le.free),
        "coefficient_transforms": _coefficient_transforms(le),
        "nonlinear": le.nonlinear,
        **(_nonlinear_context(le, to_coords) if le.nonlinear else {}),
        "constraint_equation": _tuple(str(int(r.label.split("[")[1].rstrip("]"))) for r in le.constraints),
        "coordinates_literal": _tuple(f'"{c.name}"' for c in scene.coordinates),
        "fields_literal": _tuple(f'"{f}"' for f in scene.field_names),
        "parts_literal": _tuple(f'"{p}"' for p in le.boundary),
        "normals": normals,
        "constraint_index": [flat_index(r.index) for r in le.constraints],
        "constraints": [] if varying else printer.matrix_rows(le.constraint_matrix),
        "constraint_sources": printer.matrix_rows(le.constraint_sources),
        "sources": [f"({int(s.key[3:])}, {flat_index(s.exponent)})" for s in le.sources],
        **_source_context(le, to_coords),
        "boundary": boundary,
    }
    return context


def _data_columns(values, to_coords) -> tuple[list[tuple[str, str]], list[tuple[int, str]]]:
    """The nonzero columns of one data function, ``(j, numpy source)``, with the temporaries
    their repeated subexpressions share (:func:`~dtmgen.codegen.shared.shared_columns`): each
    column's value is the same double it is printed on its own."""
    exprs = [sp.sympify(v).xreplace(to_coords) for v in values]
    nonzero = [j for j, e in enumerate(exprs) if e != 0]
    temporaries, texts = shared_columns([exprs[j] for j in nonzero])
    return temporaries, list(zip(nonzero, texts, strict=True))


def _source_context(le: LocalExpansion, to_coords) -> dict:
    """``source_coefficients()``: its shared temporaries and its nonzero columns with their names."""
    temporaries, columns = _data_columns(le.source_data, to_coords)
    names = [_source_name(s) for s in le.sources]
    return {
        "source_temporaries": temporaries,
        "source_columns": [(j, text, names[j]) for j, text in columns],
        "source_count": len(names),
    }


def _eigen_context(le: LocalExpansion, to_coords) -> dict:
    """An eigen scene's entries: the eigenvalue's name, the relations' part it multiplies
    (``EIGEN_CONSTRAINTS``, or ``eigen_constraint_rows()`` where it depends on the node) and the
    known part of a constant reduction (``EIGEN_KNOWN``); nothing for other scenes."""
    if le.eigenvalue is None:
        return {"eigenvalue": None}
    nodes = set(to_coords)
    varying = any(entry.free_symbols & nodes for entry in le.eigen_matrix)
    temporaries, entries = _shared_entries(le.eigen_matrix, to_coords) if varying else ([], [])
    return {
        "eigenvalue": le.eigenvalue.name,
        "eigen_varying": varying,
        "eigen_constraints": [] if varying else printer.matrix_rows(le.eigen_matrix),
        "eigen_temporaries": temporaries,
        "eigen_entries": entries,
        "eigen_known": [] if le.eigen_known is None else printer.matrix_rows(le.eigen_known),
    }


def _degree_blocks(dependent) -> list[tuple[int, int]]:
    """``(first, end)`` of each run of dependent coefficients of one degree (they come graded)."""
    blocks: list[tuple[int, int]] = []
    for i, c in enumerate(dependent):
        if blocks and dependent[blocks[-1][0]].degree == c.degree:
            blocks[-1] = (blocks[-1][0], i + 1)
        else:
            blocks.append((i, i + 1))
    return blocks


def _entries(matrix: sp.Matrix, column) -> list[tuple[int, int, str]]:
    """``(row, column, numpy source)`` of a matrix's nonzero entries, node symbols as coordinates."""
    return [(r, c, column(matrix[r, c])) for r in range(matrix.rows) for c in range(matrix.cols) if matrix[r, c] != 0]


def _shared_entries(matrix: sp.Matrix, to_coords) -> tuple[list[tuple[str, str]], list[tuple[int, int, str]]]:
    """The nonzero entries of a node-dependent matrix with their common subexpressions computed
    once (``_t0 = np.sin(np.pi*y)``, ...): ``(temporaries, entries)`` as numpy source. The
    transforms of one coefficient about the node repeat its functions in every entry (diffusion2d
    at order 4: 51 entries, 4 distinct functions)."""
    items = [
        (r, c, sp.sympify(matrix[r, c]).xreplace(to_coords))
        for r in range(matrix.rows)
        for c in range(matrix.cols)
        if matrix[r, c] != 0
    ]
    names = (sp.Symbol(f"_t{i}") for i in itertools.count())
    replacements, reduced = sp.cse([e for *_, e in items], symbols=names)
    temporaries = [(str(name), printer.expression(value)) for name, value in replacements]
    entries = [(r, c, printer.expression(e)) for (r, c, _), e in zip(items, reduced, strict=True)]
    return temporaries, entries


def _nonlinear_context(le: LocalExpansion, to_coords) -> dict:
    """The residuals of a nonlinear expansion's relations and their Jacobian (and the residuals'
    derivative in the symbolic parameters) as numpy source with shared subexpressions: the
    coefficient symbols become the columns ``_c<j> = c[..., j]``."""
    symbols = [coefficient_symbol(c.field, c.exponent) for c in le.coefficients]
    columns = {s: sp.Symbol(f"_c{j}") for j, s in enumerate(symbols)}
    replace = {**to_coords, **columns}
    residuals = [sp.sympify(g).xreplace(replace) for g in le.residuals]
    jacobian = [
        (r, c, le.constraint_matrix[r, c].xreplace(replace))
        for r in range(le.constraint_matrix.rows)
        for c in range(le.constraint_matrix.cols)
        if le.constraint_matrix[r, c] != 0
    ]
    derivatives = [
        (r, k, sp.diff(g, p).xreplace(replace))
        for k, p in enumerate(le.parameters)
        for r, g in enumerate(le.residuals)
        if sp.diff(g, p) != 0
    ]
    expressions = residuals + [e for *_, e in jacobian] + [e for *_, e in derivatives]
    names = (sp.Symbol(f"_t{i}") for i in itertools.count())
    replacements, reduced = sp.cse(expressions, symbols=names)
    used = sorted(
        {
            int(str(s)[2:])
            for e in [*expressions, *(v for _, v in replacements)]
            for s in e.free_symbols
            if str(s).startswith("_c")
        }
    )
    n_r = len(residuals)
    n_j = len(jacobian)
    return {
        "nonlinear_columns": [(f"_c{j}", j) for j in used],
        "nonlinear_temporaries": [(str(n), printer.expression(v)) for n, v in replacements],
        "residual_entries": [(r, printer.expression(e)) for r, e in enumerate(reduced[:n_r]) if e != 0],
        "jacobian_entries": [
            (r, c, printer.expression(e)) for (r, c, _), e in zip(jacobian, reduced[n_r : n_r + n_j], strict=True)
        ],
        "parameter_entries": [
            (r, k, printer.expression(e)) for (r, k, _), e in zip(derivatives, reduced[n_r + n_j :], strict=True)
        ],
        "kept_parameters": [p.name for p in le.parameters],
        "residual_count": n_r,
    }


def _coefficient_transforms(le: LocalExpansion) -> list[str]:
    """``C<j> = transform of <coefficient>`` for the coordinate-dependent coefficients of each PDE."""
    lines = []
    for eq in le.transform.pde:
        for base, c in eq.coefficient_transforms().items():
            lines.append(f"{eq.label}: {base} = transform of {c}")
    return lines


def _source_name(s) -> str:
    return f"F{int(s.key[3:])}{tuple(s.exponent)}"


def _tuple(items) -> str:
    """A Python tuple literal of already-printed items: ``()``, ``(a,)``, ``(a, b)``."""
    items = list(items)
    if len(items) == 1:
        return f"({items[0]},)"
    return "(" + ", ".join(items) + ")"


def _summary(le: LocalExpansion) -> str:
    lines = ["Transformed PDEs (DTM theorems, §4.2.4):"]
    for eq in le.transform.pde:
        lines.append(f"    {eq.symbolic()}")
    for line in _coefficient_transforms(le):
        lines.append(f"    {line} about the node")
    if le.family == "dtm" and le.varying:
        lines.append(
            f"Reduced basis ({len(le.free)} free coefficients of {len(le.coefficients)}): it depends on the node, "
            "the relations PIVOT_ROWS solved at each node."
        )
    elif le.family == "dtm":
        scene = le.transform.scene
        offsets = sp.symbols(OFFSET_NAMES[: scene.dimension])
        lines.append(f"Reduced basis ({len(le.free)} free coefficients of {len(le.coefficients)}):")
        for name, field in zip(scene.field_names, le.basis_expressions(offsets), strict=True):
            lines.append(f"    {name}: {field}")
    else:
        lines.append(f"Full Taylor basis ({len(le.coefficients)} coefficients), PDE collocated.")
    return "\n".join(lines)
