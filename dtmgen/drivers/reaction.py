"""Pointwise reaction terms of transient scenes in the DTM in time (semilinear equations).

A transient equation ``a d^q u/dt^q + L u + R(u) + g = 0`` whose nonlinear terms carry no space
derivative (a reaction ``R``: ``u (1 - u)`` of Fisher-KPP, ``exp(u)``, ``u v``) keeps its linear
space operator ``L`` (drivers/transient.py) and adds ``-R(u_i) / a_i`` at every interior node. The
DTM in time needs the time-Taylor coefficients of ``R(u(t))`` from those of ``u`` (Th. 5 and the
composite-function recursions of Taylor-series integrators, as in transform/composite.py in space):

* sums term by term; products ``C(k) = sum_m A(m) B(k - m)`` (integer powers as repeated products);
* ``w = exp(a)``: ``k W(k) = sum_{j=1..k} j A(j) W(k - j)``;
* ``w = a^p``: ``k A(0) W(k) = sum_{j=1..k} (p j - k + j) A(j) W(k - j)``;
* ``w = log(a)``: ``A(0) W(k) = A(k) - (1/k) sum_{j=1..k-1} j W(j) A(k - j)``;
* ``s = sin(a), c = cos(a)``: ``k S(k) = sum j A(j) C(k - j)``, ``k C(k) = -sum j A(j) S(k - j)``.

Each subexpression keeps its coefficients of the current step, level by level, batched over the
interior nodes: one numpy operation per rule and level, no per-node loop.
"""

from __future__ import annotations

import numpy as np
import sympy as sp
from sympy.core.function import AppliedUndef

from ..scene.errors import SceneError

#: Integer powers written out as repeated products up to this exponent (others by the power rule).
PRODUCT_POWERS = 8


class TimeSeries:
    """The time-Taylor coefficients of one expression in the fields, at a set of nodes.

    ``fields`` are the applied field functions in the order of the coefficient arrays pushed;
    ``constants`` the values at the nodes of every field-free subexpression (the coordinates'
    functions), made by the caller."""

    def __init__(self, expr: sp.Expr, fields: tuple[sp.Expr, ...], constant_value, where: str):
        self.fields = fields
        self.order: list[sp.Expr] = []
        self.kind: dict[sp.Expr, tuple] = {}
        self.constant_value = constant_value
        self.where = where
        self.root = self._build(sp.sympify(expr))
        self.series: dict = {}

    def _build(self, e: sp.Expr):
        if e in self.kind:
            return e
        if not e.atoms(AppliedUndef):
            self.kind[e] = ("constant", self.constant_value(e))
        elif e in self.fields:
            self.kind[e] = ("field", self.fields.index(e))
        elif isinstance(e, sp.Add):
            self.kind[e] = ("add", [self._build(a) for a in e.args])
        elif isinstance(e, sp.Mul):
            self.kind[e] = ("mul", [self._build(a) for a in e.args])
        elif isinstance(e, sp.Pow):
            base = self._build(e.base)
            p = e.exp
            if p.atoms(AppliedUndef):
                raise SceneError(f"a field in an exponent ({e}) has no DTM rule in time", where=self.where)
            if p.is_Integer and 2 <= int(p) <= PRODUCT_POWERS:
                self.kind[e] = ("mul", [base] * int(p))
            else:
                self.kind[e] = ("pow", base, float(p))
        elif isinstance(e, sp.exp):
            self.kind[e] = ("exp", self._build(e.args[0]))
        elif isinstance(e, sp.log):
            self.kind[e] = ("log", self._build(e.args[0]))
        elif isinstance(e, sp.sin | sp.cos):
            inner = self._build(e.args[0])
            pair = (sp.sin(e.args[0]), sp.cos(e.args[0]))
            for member in pair:
                self.kind.setdefault(member, ("trig", inner, pair))
                if member not in self.order:
                    self.order.append(member)
            return e
        else:
            raise SceneError(
                f"the reaction term {e} has no DTM rule in time (sums, products, powers, exp, log, sin, cos of the "
                "fields)",
                where=self.where,
            )
        self.order.append(e)
        return e

    def reset(self) -> None:
        """Start a new step: forget every coefficient."""
        self.series = {e: [] for e in self.kind}
        self.partial: dict = {}

    def push(self, k: int, coefficients: list[np.ndarray]) -> np.ndarray:
        """Level ``k`` of the expression, given level ``k`` of every field (``coefficients[f]``)."""
        for e, (tag, *_) in self.kind.items():
            if tag == "field":
                self.series[e].append(coefficients[self.kind[e][1]])
            elif tag == "constant":
                value = self.kind[e][1]
                self.series[e].append(value if k == 0 else np.zeros_like(value))
        for e in self.order:
            if len(self.series[e]) > k:
                continue  # the other member of a sin/cos pair
            self._level(e, k)
        return self.series[self.root][k]

    def _level(self, e, k: int) -> None:
        tag = self.kind[e][0]
        S = self.series
        if tag == "add":
            S[e].append(sum(S[a][k] for a in self.kind[e][1]))
        elif tag == "mul":
            factors = self.kind[e][1]
            running = S[factors[0]]
            for i, f in enumerate(factors[1:], start=1):
                key = (e, i)
                part = self.partial.setdefault(key, [])
                part.append(sum(running[m] * S[f][k - m] for m in range(k + 1)))
                running = part
            S[e].append(running[k])
        elif tag == "pow":
            _, a, p = self.kind[e]
            A, W = S[a], S[e]
            if k == 0:
                W.append(np.power(A[0], p))
            else:
                total = sum((p * j - k + j) * A[j] * W[k - j] for j in range(1, k + 1))
                W.append(total / (k * A[0]))
        elif tag == "exp":
            A, W = S[self.kind[e][1]], S[e]
            W.append(np.exp(A[0]) if k == 0 else sum(j * A[j] * W[k - j] for j in range(1, k + 1)) / k)
        elif tag == "log":
            A, W = S[self.kind[e][1]], S[e]
            if k == 0:
                W.append(np.log(A[0]))
            else:
                inner = sum(j * W[j] * A[k - j] for j in range(1, k)) / k if k > 1 else 0.0
                W.append((A[k] - inner) / A[0])
        elif tag == "trig":
            _, a, (sin_e, cos_e) = self.kind[e]
            A, Sn, Cs = S[a], S[sin_e], S[cos_e]
            if k == 0:
                Sn.append(np.sin(A[0]))
                Cs.append(np.cos(A[0]))
            else:
                Sn.append(sum(j * A[j] * Cs[k - j] for j in range(1, k + 1)) / k)
                Cs.append(-sum(j * A[j] * Sn[k - j] for j in range(1, k + 1)) / k)
