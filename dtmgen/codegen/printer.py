"""Print SymPy expressions and exact numbers as numpy source text."""

from __future__ import annotations

import numpy as np
import sympy as sp
from sympy.printing.numpy import NumPyPrinter

from ..scene.errors import SceneError


class NpPrinter(NumPyPrinter):
    """NumPy printer that writes ``np.sin`` rather than ``numpy.sin``."""

    def _module_format(self, fqn: str, register: bool = True) -> str:
        text = super()._module_format(fqn, register)
        return "np." + text[len("numpy.") :] if text.startswith("numpy.") else text


_PRINTER = NpPrinter({"fully_qualified_modules": True, "allow_unknown_functions": False})


def expression(expr: sp.Expr, with_printer: NpPrinter | None = None) -> str:
    """Numpy source for ``expr``; rationals stay exact fractions such as ``1/3``. An exact number
    in it that no double holds (``10**616``) is refused: numpy would raise an OverflowError on it,
    or (below 2.2e-308) take it for zero. ``with_printer``: another :class:`NpPrinter` (one that
    prints shared subexpressions by name, :mod:`.shared`)."""
    for value in expr.atoms(sp.Rational):
        number(value)  # refuses a number outside double precision's range
    return (with_printer or _PRINTER).doprint(expr)


#: Digits to which an exact irrational number is evaluated before it is rounded to a double.
ROUNDING_DIGITS = 40


def number(value: sp.Expr) -> str:
    """A literal for an exact number: ``0``, ``-3``, ``1/3`` (IEEE division rounds correctly); an
    exact irrational number (``pi/2``, ``sqrt(2)/6``) as the double nearest its value, evaluated to
    :data:`ROUNDING_DIGITS` digits first (so the literal is the correctly rounded value, the same on
    every machine: docs/methods.md, "Exact constants"). A number outside double precision's range
    is refused (:class:`~dtmgen.scene.SceneError`)."""
    value = sp.sympify(value)
    if value.is_Float:
        value = sp.nsimplify(value)
    if value.is_Rational:  # exact comparisons: no evaluation for the common case
        p, q = abs(int(value.p)), int(value.q)
        outside = p > _LARGEST_INT * q or 0 < p * _INVERSE_SMALLEST_INT < q
    else:
        size = abs(float(sp.N(value, 20))) if value.is_finite else float("inf")
        outside = not size <= _LARGEST or 0 < size < _SMALLEST
    if outside:
        raise SceneError(
            f"the generated module needs the number {sp.N(value, 6)}, outside double precision's range (magnitudes "
            f"{_SMALLEST:.3g} to {_LARGEST:.3g}); scale the equation or the units so its coefficients stay within it"
        )
    if value.is_Integer:  # beyond 2^53 as the nearest double: numpy holds no wider integer in a float array
        return str(int(value)) if abs(int(value)) <= 2**53 else repr(float(int(value)))
    if value.is_Rational:
        return f"{int(value.p)}/{int(value.q)}"
    return repr(float(sp.N(value, ROUNDING_DIGITS)))


_LARGEST = float(np.finfo(float).max)
_SMALLEST = float(np.finfo(float).tiny)
_LARGEST_INT = int(_LARGEST)
_INVERSE_SMALLEST_INT = 2**1022  # 1 / tiny, exactly


def matrix_rows(matrix: sp.Matrix) -> list[str]:
    """One ``[a, b, c]`` line per row."""
    return ["[" + ", ".join(number(matrix[i, j]) for j in range(matrix.cols)) + "]" for i in range(matrix.rows)]
