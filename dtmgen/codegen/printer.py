"""Print SymPy expressions and exact numbers as numpy source text."""

from __future__ import annotations

import sympy as sp
from sympy.printing.numpy import NumPyPrinter


class NpPrinter(NumPyPrinter):
    """NumPy printer that writes ``np.sin`` rather than ``numpy.sin``."""

    def _module_format(self, fqn: str, register: bool = True) -> str:
        text = super()._module_format(fqn, register)
        return "np." + text[len("numpy.") :] if text.startswith("numpy.") else text


_PRINTER = NpPrinter({"fully_qualified_modules": True, "allow_unknown_functions": False})


def expression(expr: sp.Expr) -> str:
    """Numpy source for ``expr``; rationals stay exact fractions such as ``1/3``."""
    return _PRINTER.doprint(expr)


def number(value: sp.Expr) -> str:
    """A literal for an exact number: ``0``, ``-3``, ``1/3`` (IEEE division rounds correctly)."""
    value = sp.nsimplify(value) if not value.is_Rational else value
    if value.is_Integer:
        return str(int(value))
    if value.is_Rational:
        return f"{int(value.p)}/{int(value.q)}"
    return repr(float(value))


def matrix_rows(matrix: sp.Matrix) -> list[str]:
    """One ``[a, b, c]`` line per row."""
    return ["[" + ", ".join(number(matrix[i, j]) for j in range(matrix.cols)) + "]" for i in range(matrix.rows)]
