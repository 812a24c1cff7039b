"""Print the columns of one data function with their repeated subexpressions computed once.

The source transforms ``F(k)`` of a right-hand side and the tangential transforms of boundary data
repeat the same functions of the node in every column (poisson2d at order 8: 28 source columns, 4
distinct sines and cosines). :func:`shared_columns` names each whole subexpression that occurs more
than once (``_t0 = np.sin(x)``) and prints every column with those names in its place.

Unlike :func:`sympy.cse`, it never regroups the factors of a product or the terms of a sum: a
shared name stands only for a subexpression the column's own printed text evaluates as one unit (a
function's value, a power, a parenthesised sum, a whole term), and the column is printed in the
order the printer gives the original expression. Each column therefore performs the same
floating-point operations in the same order as its text without temporaries, and its values are
the same to the last bit.
"""

from __future__ import annotations

import re

import sympy as sp

from . import printer


class _SharedPrinter(printer.NpPrinter):
    """The numpy printer with given subexpressions printed as their temporaries' names."""

    def __init__(self, names: dict[sp.Expr, str]):
        super().__init__({"fully_qualified_modules": True, "allow_unknown_functions": False})
        self._names = names
        self._root: sp.Expr | None = None

    def _print(self, expr, **kwargs) -> str:
        name = self._names.get(expr) if isinstance(expr, sp.Expr) else None
        if name is not None and expr is not self._root:
            return name
        return super()._print(expr, **kwargs)

    def text(self, expr: sp.Expr, *, defining: bool = False) -> str:
        """``expr`` as numpy source; ``defining``: the temporary's own value (its root printed out)."""
        self._root = expr if defining else None
        try:
            return printer.expression(expr, self)
        finally:
            self._root = None


def _shareable(expr: sp.Basic) -> bool:
    """A subexpression a temporary may stand for: node-dependent, not a bare name or number, and
    printed as one unit wherever it occurs (a negative power prints as a division of its parent
    product, ``2*x/y``, so it is not one)."""
    if not isinstance(expr, sp.Expr) or expr.is_Atom or not expr.free_symbols:
        return False
    return not (expr.is_Pow and expr.exp.is_negative)


def _repeated(exprs: list[sp.Expr]) -> list[sp.Expr]:
    """The shareable subexpressions met more than once, as :func:`sympy.cse`'s tree pass finds
    them (a repeated subexpression's own parts are counted once), inner ones before outer ones,
    in the order of first occurrence."""
    seen: set[sp.Expr] = set()
    repeated: set[sp.Expr] = set()

    def visit(expr: sp.Basic) -> None:
        if not isinstance(expr, sp.Basic) or expr.is_Atom:
            return
        if _shareable(expr):
            if expr in seen:
                repeated.add(expr)
                return
            seen.add(expr)
        for arg in expr.args:
            visit(arg)

    for e in exprs:
        visit(e)
    ordered: list[sp.Expr] = []
    placed: set[sp.Expr] = set()

    def place(expr: sp.Basic) -> None:  # postorder: a temporary's parts are defined before it
        if not isinstance(expr, sp.Basic) or expr.is_Atom or expr in placed:
            return
        for arg in expr.args:
            place(arg)
        placed.add(expr)
        if expr in repeated:
            ordered.append(expr)

    for e in exprs:
        place(e)
    return ordered


def shared_columns(exprs: list[sp.Expr], prefix: str = "_t") -> tuple[list[tuple[str, str]], list[str]]:
    """``(temporaries, columns)`` as numpy source: ``(name, value)`` of each subexpression met
    more than once among ``exprs`` (coordinates already in place of the node symbols), and each
    expression's text with those names in it. A temporary used only in the definition of one other
    temporary is printed into it instead (no name for a single use)."""
    exprs = [sp.sympify(e) for e in exprs]
    candidates = _repeated(exprs)
    while True:
        names = {e: f"{prefix}{i}" for i, e in enumerate(candidates)}
        p = _SharedPrinter(names)
        values = [(names[e], p.text(e, defining=True)) for e in candidates]
        columns = [p.text(e) for e in exprs]
        used = _uses(names.values(), [v for _, v in values], columns, prefix)
        single = [e for e in candidates if used[names[e]] < 2]
        if not single:
            return values, columns
        candidates = [e for e in candidates if e not in single]


def _uses(names, values: list[str], columns: list[str], prefix: str) -> dict[str, int]:
    """How often each temporary's name occurs in the printed text (a name is a whole token)."""
    counts = dict.fromkeys(names, 0)
    token = re.compile(rf"\b{re.escape(prefix)}\d+\b")
    for text in [*values, *columns]:
        for match in token.findall(text):
            if match in counts:
                counts[match] += 1
    return counts
