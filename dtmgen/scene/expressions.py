"""Parse user text into SymPy expressions without ``eval``.

The text is parsed by :func:`ast.parse` (which only builds a syntax tree) and the tree is
walked against a whitelist: declared names, numbers, arithmetic, a fixed set of elementary
functions, ``diff(expr, x[, n], ...)`` (or SymPy's ``diff(expr, (x, n), ...)``) for
derivatives and ``sum(term, n, a, b)`` for finite series (exact solutions such as Eq. 5.8).
Everything else (attribute access, subscripts,
keywords, lambdas, strings, unknown or dunder names) raises :class:`SceneError` quoting the
text. Decimal literals become exact rationals, so ``0.33`` is ``33/100``.
"""

from __future__ import annotations

import ast
from collections.abc import Mapping
from dataclasses import dataclass, field

import sympy as sp

from .errors import SceneError

FUNCTIONS: dict[str, sp.FunctionClass] = {
    "sin": sp.sin,
    "cos": sp.cos,
    "tan": sp.tan,
    "exp": sp.exp,
    "log": sp.log,
    "sqrt": sp.sqrt,
    "sinh": sp.sinh,
    "cosh": sp.cosh,
    "tanh": sp.tanh,
    "asin": sp.asin,
    "acos": sp.acos,
    "atan": sp.atan,
    "atan2": sp.atan2,
    "Abs": sp.Abs,
    "abs": sp.Abs,
}
CONSTANTS: dict[str, sp.Expr] = {"pi": sp.pi, "E": sp.E}
#: Names the user may not declare (functions, constants, the outward normal and the
#: special forms of the expression language).
RESERVED = frozenset(FUNCTIONS) | frozenset(CONSTANTS) | {"nx", "ny", "nz", "diff", "sum"}

MAX_TEXT = 20_000
MAX_DEPTH = 200
MAX_EXPONENT = 100
MAX_SERIES_TERMS = 100_000


@dataclass(frozen=True)
class Namespace:
    """What a piece of user text may refer to."""

    symbols: Mapping[str, sp.Symbol]
    fields: Mapping[str, sp.Expr] = field(default_factory=dict)  # name -> T(x, y)
    coordinates: tuple[sp.Symbol, ...] = ()


def parse_expression(text: object, namespace: Namespace, *, where: str) -> sp.Expr:
    """Parse one expression (a string or a plain number) in ``namespace``."""
    if isinstance(text, bool):
        raise SceneError("expected an expression or a number, got a boolean", where=where)
    if isinstance(text, int | float):
        text = repr(text)
    if not isinstance(text, str):
        raise SceneError(f"expected an expression string, got {type(text).__name__}", where=where)
    if len(text) > MAX_TEXT:
        raise SceneError(f"expression longer than {MAX_TEXT} characters", where=where)
    if not text.strip():
        raise SceneError("empty expression", where=where, text=text)
    try:
        # '^' means power, as in printed mathematics; translating it before parsing keeps
        # the precedence of '**' (Python's '^' would bind looser than '*').
        tree = ast.parse(text.strip().replace("^", "**"), mode="eval")
    except SyntaxError as exc:
        raise SceneError(f"not a valid expression ({exc.msg})", where=where, text=text) from None
    return _Builder(namespace, where, text).build(tree.body, 0)


def parse_equation(text: object, namespace: Namespace, *, where: str) -> sp.Eq:
    """Parse ``"lhs = rhs"`` into an unevaluated ``Eq``."""
    if not isinstance(text, str):
        raise SceneError("an equation must be a string 'lhs = rhs'", where=where)
    if any(op in text for op in ("==", "<=", ">=", "!=")) or text.count("=") != 1:
        raise SceneError("an equation needs exactly one '=' between its two sides", where=where, text=text)
    lhs, rhs = text.split("=")
    return sp.Eq(
        parse_expression(lhs, namespace, where=where),
        parse_expression(rhs, namespace, where=where),
        evaluate=False,
    )


class _Builder:
    def __init__(self, namespace: Namespace, where: str, text: str):
        self.ns = namespace
        self.where = where
        self.text = text
        self.bound: dict[str, sp.Symbol] = {}

    def fail(self, message: str) -> SceneError:
        return SceneError(message, where=self.where, text=self.text)

    def build(self, node: ast.AST, depth: int) -> sp.Expr:
        if depth > MAX_DEPTH:
            raise self.fail("expression nested too deeply")
        method = getattr(self, f"_{type(node).__name__}", None)
        if method is None:
            raise self.fail(f"{_describe(node)} is not allowed in a scene expression")
        return method(node, depth + 1)

    def _Constant(self, node: ast.Constant, depth: int) -> sp.Expr:
        value = node.value
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(f"constant {value!r} is not a number")
        if isinstance(value, float):
            if value != value or value in (float("inf"), float("-inf")):
                raise self.fail("non-finite number")
            return sp.Rational(repr(value))
        return sp.Integer(value)

    def _Name(self, node: ast.Name, depth: int) -> sp.Expr:
        name = node.id
        if name.startswith("_"):
            raise self.fail(f"name {name!r} is not allowed (names may not start with '_')")
        if name in self.bound:
            return self.bound[name]
        if name in self.ns.symbols:
            return self.ns.symbols[name]
        if name in self.ns.fields:
            return self.ns.fields[name]
        if name in CONSTANTS:
            return CONSTANTS[name]
        if name in FUNCTIONS or name in ("diff", "sum"):
            raise self.fail(f"function {name!r} must be called with arguments")
        known = sorted(set(self.ns.symbols) | set(self.ns.fields))
        raise self.fail(f"unknown name {name!r}; declared names here are {known}")

    def _UnaryOp(self, node: ast.UnaryOp, depth: int) -> sp.Expr:
        operand = self.build(node.operand, depth)
        if isinstance(node.op, ast.USub):
            return -operand
        if isinstance(node.op, ast.UAdd):
            return operand
        raise self.fail(f"operator {type(node.op).__name__} is not allowed")

    def _BinOp(self, node: ast.BinOp, depth: int) -> sp.Expr:
        left = self.build(node.left, depth)
        right = self.build(node.right, depth)
        op = node.op
        if isinstance(op, ast.Add):
            return left + right
        if isinstance(op, ast.Sub):
            return left - right
        if isinstance(op, ast.Mult):
            return left * right
        if isinstance(op, ast.Div):
            if right == 0:
                raise self.fail("division by zero")
            return left / right
        if isinstance(op, ast.Pow):
            if right.is_number and abs(right) > MAX_EXPONENT:
                raise self.fail(f"exponent {right} is larger than {MAX_EXPONENT}")
            if left == 0 and right.is_number and right.is_negative:
                raise self.fail("division by zero")
            return left**right
        raise self.fail(f"operator {type(op).__name__} is not allowed")

    def _Call(self, node: ast.Call, depth: int) -> sp.Expr:
        if not isinstance(node.func, ast.Name):
            raise self.fail(f"{_describe(node.func)} cannot be called; only named functions")
        name = node.func.id
        if node.keywords:
            raise self.fail(f"keyword arguments are not allowed in {name}(...)")
        if any(isinstance(a, ast.Starred) for a in node.args):
            raise self.fail(f"starred arguments are not allowed in {name}(...)")
        if name == "diff":
            return self._diff(node, depth)
        if name == "sum":
            return self._sum(node, depth)
        if name not in FUNCTIONS:
            allowed = sorted(FUNCTIONS) + ["diff", "sum"]
            raise self.fail(f"function {name!r} is not allowed; allowed functions are {allowed}")
        args = [self.build(a, depth) for a in node.args]
        try:
            return FUNCTIONS[name](*args)
        except (TypeError, ValueError) as exc:
            raise self.fail(f"bad arguments to {name}(...): {exc}") from None

    def _diff(self, node: ast.Call, depth: int) -> sp.Expr:
        if len(node.args) < 2:
            raise self.fail("diff needs an expression and at least one coordinate: diff(T, x, 2)")
        target = self.build(node.args[0], depth)
        spec: list[tuple[sp.Symbol, int]] = []
        args: list[ast.AST] = []
        for arg in node.args[1:]:  # SymPy's tuple form diff(T, (x, 2)) is diff(T, x, 2)
            if isinstance(arg, ast.Tuple):
                if len(arg.elts) != 2:
                    raise self.fail("diff: a tuple names a coordinate and a count: diff(T, (x, 2))")
                args.extend(arg.elts)
            else:
                args.append(arg)
        for arg in args:
            if isinstance(arg, ast.Constant) and type(arg.value) is int:
                if not spec:
                    raise self.fail("diff: a count must follow a coordinate")
                if not 1 <= arg.value <= 20:
                    raise self.fail("diff: derivative counts must be between 1 and 20")
                sym, count = spec[-1]
                spec[-1] = (sym, count + arg.value - 1)
                continue
            if not isinstance(arg, ast.Name) or arg.id not in {c.name for c in self.ns.coordinates}:
                coords = [c.name for c in self.ns.coordinates]
                raise self.fail(f"diff: differentiate with respect to a coordinate {coords}")
            spec.append((self.ns.symbols[arg.id], 1))
        return sp.Derivative(target, *spec)

    def _sum(self, node: ast.Call, depth: int) -> sp.Expr:
        if len(node.args) != 4 or not isinstance(node.args[1], ast.Name):
            raise self.fail("sum needs four arguments: sum(term, n, first, last)")
        index = node.args[1].id
        if index in self.ns.symbols or index in self.ns.fields or index in RESERVED:
            raise self.fail(f"sum: the index {index!r} clashes with a declared name")
        bounds = []
        for arg in node.args[2:]:
            value = self.build(arg, depth)
            if not value.is_Integer:
                raise self.fail("sum: the first and last index must be integers")
            bounds.append(int(value))
        if bounds[1] - bounds[0] > MAX_SERIES_TERMS:
            raise self.fail(f"sum: at most {MAX_SERIES_TERMS} terms")
        symbol = sp.Symbol(index, integer=True)
        self.bound[index] = symbol
        try:
            term = self.build(node.args[0], depth)
        finally:
            del self.bound[index]
        return sp.Sum(term, (symbol, bounds[0], bounds[1]))


def _describe(node: ast.AST) -> str:
    if isinstance(node, ast.Attribute):
        return f"attribute access '.{node.attr}'"
    if isinstance(node, ast.Subscript):
        return "subscripting '[...]'"
    if isinstance(node, ast.Lambda):
        return "lambda"
    if isinstance(node, ast.Compare):
        return "comparison"
    return f"syntax '{type(node).__name__}'"
