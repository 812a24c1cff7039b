"""DTM recursions for elementary functions of a field (the composite-function theorems).

With ``u(x) = sum_k U(k) (x - x_i)^k`` about a node, the transform ``W`` of ``w = f(u)`` follows
from an ODE that ``f`` satisfies, differentiated along one axis ``d`` with ``k_d > 0``; the
products become convolutions (Th. 5, 12). ``W(0) = f(U(0))`` and, for ``k != 0``, with the
convolution ``(A * B)_d(k) = sum_{r <= k, r_d >= 1} r_d A(r) B(k - r)`` (the transform of
``(d_d a) b`` times ``k_d``):

* ``exp``: ``w' = w u'``, so ``k_d W(k) = (U * W)_d(k)``;
* ``log``: ``u w' = u'``: ``k_d U(0) W(k) = k_d U(k) - sum_{0 < r < k} r_d W(r) U(k - r)``;
* ``power`` ``u^a`` (``sqrt`` is ``a = 1/2``, ``1/u`` is ``a = -1``): ``u w' = a w u'``:
  ``k_d U(0) W(k) = sum_{0 < r <= k} (a r_d - (k_d - r_d)) U(r) W(k - r)``;
* ``sin`` and ``cos`` together: ``s' = c u'``, ``c' = -s u'``: ``k_d S(k) = (U * C)_d(k)``,
  ``k_d C(k) = -(U * S)_d(k)``; ``sinh``, ``cosh`` likewise with ``+``;
* ``tanh``: ``w' = (1 - w^2) u'``, with ``v = w^2`` convolved alongside.

These are the recursions of Taylor-series ODE integrators, in any dimension. They act on arrays
of coefficients ``(..., n_e)`` in a graded exponent order (``exponents``), batched over the
leading axes (nodes), and are exact to rounding (``tests/test_composite.py`` checks them against
SymPy's series of random compositions).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import lru_cache

import numpy as np

#: The elementary functions of a field these rules transform.
RULES = ("exp", "log", "power", "sqrt", "reciprocal", "sin", "cos", "sinh", "cosh", "tanh")


class _Convolution:
    """Index tables for convolutions over a graded exponent set, built once per set."""

    def __init__(self, exponents: Sequence[Sequence[int]]):
        self.exponents = [tuple(int(v) for v in e) for e in exponents]
        self.index = {e: i for i, e in enumerate(self.exponents)}
        self.dimension = len(self.exponents[0])
        if self.exponents[0] != (0,) * self.dimension:
            raise ValueError("the exponents must start with the zero exponent (graded order)")
        for e in self.exponents:  # a graded set is closed under r <= k: every split is in it
            for r in np.ndindex(*(v + 1 for v in e)):
                if tuple(r) not in self.index:
                    raise ValueError(f"exponent {tuple(r)} below {e} is missing: use a graded (total degree) set")
        self.axis = []  # the axis each nonzero exponent is differentiated along: its first nonzero one
        self.splits = []  # (r index, k - r index, r_d) for r <= k, r != 0, with r_d the axis' entry
        for e in self.exponents:
            if not any(e):
                self.axis.append(-1)
                self.splits.append(([], [], []))
                continue
            d = next(a for a, v in enumerate(e) if v)
            rows, rests, weights = [], [], []
            for r in np.ndindex(*(v + 1 for v in e)):
                r = tuple(r)
                if not any(r):
                    continue
                rest = tuple(a - b for a, b in zip(e, r, strict=True))
                rows.append(self.index[r])
                rests.append(self.index[rest])
                weights.append(r[d])
            self.axis.append(d)
            self.splits.append((np.array(rows, dtype=int), np.array(rests, dtype=int), np.array(weights, dtype=float)))

    def order(self, k: int) -> int:
        return self.exponents[k][self.axis[k]]


@lru_cache(maxsize=64)
def _cached_convolution(exponents: tuple[tuple[int, ...], ...]) -> _Convolution:
    return _Convolution(exponents)


def _convolution(exponents) -> _Convolution:
    """The index tables of an exponent set, built once per set (the time stepping of reaction
    terms asks for the same short sets every step)."""
    return _cached_convolution(tuple(tuple(int(v) for v in e) for e in exponents))


def transform_function(name: str, U: np.ndarray, exponents, exponent: float | None = None) -> np.ndarray:
    """The transform ``W (..., n_e)`` of ``f(u)`` from ``U (..., n_e)`` (``f`` one of :data:`RULES`;
    ``exponent`` the power ``a`` of ``power``)."""
    conv = _convolution(exponents)
    U = np.asarray(U, dtype=float)
    if name == "sqrt":
        name, exponent = "power", 0.5
    elif name == "reciprocal":
        name, exponent = "power", -1.0
    if name == "exp":
        return _ode(
            conv,
            U,
            lambda k, W, rows, rests, weights: (weights * U[..., rows] * W[..., rests]).sum(-1),
            np.exp(U[..., 0]),
        )
    if name == "log":
        return _log(conv, U)
    if name == "power":
        if exponent is None:
            raise ValueError("power needs its exponent")
        return _power(conv, U, float(exponent))
    if name in ("sin", "cos", "sinh", "cosh"):
        s, c = _sin_cos(conv, U, hyperbolic=name in ("sinh", "cosh"))
        return s if name in ("sin", "sinh") else c
    if name == "tanh":
        return _tanh(conv, U)
    raise ValueError(f"unknown function {name!r}; the rules are {list(RULES)}")


def _ode(conv: _Convolution, U, step: Callable, start) -> np.ndarray:
    """``W`` with ``W(0) = start`` and ``k_d W(k) = step(k, W, splits of k)`` in graded order."""
    W = np.zeros(U.shape)
    W[..., 0] = start
    for k in range(1, len(conv.exponents)):
        rows, rests, weights = conv.splits[k]
        W[..., k] = step(k, W, rows, rests, weights) / conv.order(k)
    return W


def _log(conv: _Convolution, U) -> np.ndarray:
    W = np.zeros(U.shape)
    W[..., 0] = np.log(U[..., 0])
    for k in range(1, len(conv.exponents)):
        rows, rests, weights = conv.splits[k]
        kd = conv.order(k)
        inner = rests != 0  # 0 < r < k: the r = k term is the U(k) W(0)-free one moved to the left
        total = kd * U[..., k] - (weights[inner] * W[..., rows[inner]] * U[..., rests[inner]]).sum(-1)
        W[..., k] = total / (kd * U[..., 0])
    return W


def _power(conv: _Convolution, U, a: float) -> np.ndarray:
    W = np.zeros(U.shape)
    W[..., 0] = U[..., 0] ** a
    for k in range(1, len(conv.exponents)):
        rows, rests, weights = conv.splits[k]
        kd = conv.order(k)
        factor = a * weights - (kd - weights)
        W[..., k] = (factor * U[..., rows] * W[..., rests]).sum(-1) / (kd * U[..., 0])
    return W


def _sin_cos(conv: _Convolution, U, hyperbolic: bool) -> tuple[np.ndarray, np.ndarray]:
    S, C = np.zeros(U.shape), np.zeros(U.shape)
    S[..., 0] = np.sinh(U[..., 0]) if hyperbolic else np.sin(U[..., 0])
    C[..., 0] = np.cosh(U[..., 0]) if hyperbolic else np.cos(U[..., 0])
    sign = 1.0 if hyperbolic else -1.0
    for k in range(1, len(conv.exponents)):
        rows, rests, weights = conv.splits[k]
        kd = conv.order(k)
        S[..., k] = (weights * U[..., rows] * C[..., rests]).sum(-1) / kd
        C[..., k] = sign * (weights * U[..., rows] * S[..., rests]).sum(-1) / kd
    return S, C


def _tanh(conv: _Convolution, U) -> np.ndarray:
    W, V = np.zeros(U.shape), np.zeros(U.shape)  # V: the transform of w^2
    W[..., 0] = np.tanh(U[..., 0])
    V[..., 0] = W[..., 0] ** 2
    for k in range(1, len(conv.exponents)):
        rows, rests, weights = conv.splits[k]
        kd = conv.order(k)
        # k_d W(k) = (U * (1 - V))_d(k); 1 - V has transform (1 - V(0), -V(1), ...)
        one_minus = -V[..., rests]
        one_minus[..., rests == 0] += 1.0
        W[..., k] = (weights * U[..., rows] * one_minus).sum(-1) / kd
        V[..., k] = _product_at(conv, W, W, k)
    return W


def _product_at(conv: _Convolution, A, B, k: int) -> np.ndarray:
    """The transform of ``a b`` at index ``k`` (Th. 5): ``sum_{r <= k} A(r) B(k - r)``."""
    rows, rests, _ = conv.splits[k]
    return A[..., 0] * B[..., k] + (A[..., rows] * B[..., rests]).sum(-1)


def product(A: np.ndarray, B: np.ndarray, exponents) -> np.ndarray:
    """The transform of a product of two functions (Th. 5, 12): the full convolution, batched."""
    conv = _convolution(exponents)
    out = np.zeros(np.broadcast_shapes(np.shape(A), np.shape(B)))
    out[..., 0] = A[..., 0] * B[..., 0]
    for k in range(1, len(conv.exponents)):
        out[..., k] = _product_at(conv, A, B, k)
    return out
