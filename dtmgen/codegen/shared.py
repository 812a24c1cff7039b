"""Print the columns of one data function with their repeated subexpressions computed once.

The source transforms ``F(k)`` of a right-hand side and the tangential transforms of boundary data
repeat the same functions of the node in every column (poisson2d at order 8: 28 source columns, 4
distinct sines and cosines). :func:`shared_columns` names each whole subexpression that occurs more
than once (``_t0 = np.sin(x)``) and prints every column with those names in its place.

Unlike :func:`sympy.cse`, it never regroups the factors of a product or the terms of a sum: a
shared name stands only for a subexpression the column's own printed text evaluates as one unit (a
function's value, a power or the power a product divides by, a parenthesised sum, a whole term; none
that holds the index of a sum around it), and the column is printed in the order the printer gives
the original expression. Each column therefore performs the same
floating-point operations in the same order as its text without temporaries, and its values are
the same to the last bit.
"""

from __future__ import annotations

import re
from collections.abc import Callable

import sympy as sp

from . import printer


class SharedNames:
    """A printer mixin: the subexpressions in ``names`` print as their temporaries' names (the
    one being defined, ``root``, as its value)."""

    names: dict[sp.Expr, str] = {}
    root: sp.Expr | None = None

    def _print(self, expr, **kwargs) -> str:
        name = self.names.get(expr) if isinstance(expr, sp.Expr) else None
        if name is not None and expr is not self.root:
            return name
        return super()._print(expr, **kwargs)

    def parenthesize(self, item, level, *args, **kwargs) -> str:
        name = self.names.get(item) if isinstance(item, sp.Expr) else None
        if name is not None and item is not self.root:
            return name  # a name needs no parentheses, whatever it stands for
        return super().parenthesize(item, level, *args, **kwargs)


class _SharedNpPrinter(SharedNames, printer.NpPrinter):
    """The generated modules' numpy printer (``np.sin``) with shared names."""


def _module_text(p: SharedNames, expr: sp.Expr) -> str:
    return printer.expression(expr, p)  # refuses a number outside double precision's range


def _shareable(expr: sp.Basic) -> bool:
    """A subexpression a temporary may stand for: node-dependent, not a bare name or number, and
    printed as one unit wherever it occurs (a negative power is not: it prints as a division of its
    parent product, ``2*x/y``; :func:`_printed` gives the unit there)."""
    if not isinstance(expr, sp.Expr) or expr.is_Atom or not expr.free_symbols:
        return False
    if expr.is_Mul and len(expr.args) == 2 and expr.args[0] is sp.S.NegativeOne and expr.args[1].is_Atom:
        return False  # -y: a negation costs nothing to repeat
    return not (expr.is_Pow and expr.exp.is_negative)


def _printed(expr: sp.Basic, parent: sp.Basic | None) -> sp.Basic:
    """The node the printer prints for ``expr``: in a product, a power of negative rational
    exponent is written as a division by the power of the opposite exponent (``x*y**(-1/2)`` as
    ``x/np.sqrt(y)``, SymPy's code printers' ``_print_Mul``), so that power is the unit."""
    if (
        isinstance(parent, sp.Mul)
        and expr.is_Pow
        and expr.is_commutative
        and expr.exp.is_Rational
        and expr.exp.is_negative
        and expr.exp != -1
    ):
        return sp.Pow(expr.base, -expr.exp, evaluate=False)
    return expr


def _repeated(exprs: list[sp.Expr]) -> list[sp.Expr]:
    """The shareable subexpressions met more than once, as :func:`sympy.cse`'s tree pass finds
    them (a repeated subexpression's own parts are counted once), inner ones before outer ones,
    in the order of first occurrence."""
    seen: set[sp.Expr] = set()
    repeated: set[sp.Expr] = set()

    def visit(expr: sp.Basic, parent: sp.Basic | None = None, bound: frozenset = frozenset()) -> None:
        expr = _printed(expr, parent)
        if not isinstance(expr, sp.Basic) or expr.is_Atom:
            return
        if _shareable(expr) and not expr.free_symbols & bound:  # a sum's index stays in its sum
            if expr in seen:
                repeated.add(expr)
                return
            seen.add(expr)
        inner = bound | frozenset(getattr(expr, "bound_symbols", ()))
        for arg in expr.args:
            visit(arg, expr, inner)

    for e in exprs:
        visit(e)
    ordered: list[sp.Expr] = []
    placed: set[sp.Expr] = set()

    def place(expr: sp.Basic, parent: sp.Basic | None = None) -> None:  # postorder: parts defined first
        expr = _printed(expr, parent)
        if not isinstance(expr, sp.Basic) or expr.is_Atom or expr in placed:
            return
        for arg in expr.args:
            place(arg, expr)
        placed.add(expr)
        if expr in repeated:
            ordered.append(expr)

    for e in exprs:
        place(e)
    return ordered


def shared_columns(
    exprs: list[sp.Expr],
    prefix: str = "_t",
    make_printer: Callable[[], SharedNames] | None = None,
    text: Callable[[SharedNames, sp.Expr], str] = _module_text,
) -> tuple[list[tuple[str, str]], list[str]]:
    """``(temporaries, columns)`` as numpy source: ``(name, value)`` of each subexpression met
    more than once among ``exprs`` (coordinates already in place of the node symbols), and each
    expression's text with those names in it. A temporary used only in the definition of one other
    temporary is printed into it instead (no name for a single use). ``make_printer`` and ``text``:
    another printer with :class:`SharedNames` and how it prints an expression (the generated
    modules' by default)."""
    if make_printer is None:

        def make_printer() -> SharedNames:
            return _SharedNpPrinter({"fully_qualified_modules": True, "allow_unknown_functions": False})

    exprs = [sp.sympify(e) for e in exprs]
    candidates = _repeated(exprs)
    while True:
        names = {e: f"{prefix}{i}" for i, e in enumerate(candidates)}
        p = make_printer()
        p.names = names
        values = []
        for e in candidates:
            p.root = e
            values.append((names[e], text(p, e)))
        p.root = None
        columns = [text(p, e) for e in exprs]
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
