"""Weight (kernel) functions and their exact derivatives (Eq. 2.7-2.12, 5.3, 5.9, 5.31, Table 6.1).

Kernels are radial functions of ``q = |xi - x| / h`` with compact support ``q <= radius``.
All work happens in offsets scaled by the smoothing length (``X = (xi - x) / h``); the
normalising constant ``G / (h sqrt(pi))^lambda`` cancels in every method and is left out
(as the thesis notes after Eq. 5.3). Derivatives of any order are derived symbolically once
per (kernel, parameter, dimension, multi-index) and cached; a derivative that does not exist
at the node itself (the linear and quadratic weights have a kink there) is refused.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..codegen.store import default_cache_dir
from ..scene import lazy_sympy as sp  # SymPy only where a derivative is derived (not from the disk cache)
from .kernel_cache import KernelDerivativeCache


@lru_cache(maxsize=1)
def _q():
    """The profiles' distance variable."""
    return sp.Symbol("q", nonnegative=True)


@dataclass(frozen=True)
class KernelSpec:
    name: str
    description: str
    parameter: str  # "rho" (support radius in units of h) or "d" (CSRBF shape parameter)
    default: float
    profile: Callable[[sp.Expr, sp.Expr], sp.Expr]  # (q, parameter) -> W on 0 <= q <= radius
    radius: Callable[[float], float]


def _scaled(f):
    """Eq. 2.7-2.11 are written for support 2; stretch them to support rho."""
    return lambda q, rho: f(2 * q / rho)


def _csrbf(f):
    """Table 6.1: functions of r/d with support r <= d."""
    return lambda q, d: f(q / d)


KERNELS: dict[str, KernelSpec] = {
    spec.name: spec
    for spec in (
        KernelSpec("linear", "linear weight, Eq. 2.7", "rho", 2.0, _scaled(lambda s: (2 - s) / 4), lambda p: p),
        KernelSpec(
            "quadratic", "quadratic weight, Eq. 2.8", "rho", 2.0, _scaled(lambda s: 1 - s + s**2 / 4), lambda p: p
        ),
        KernelSpec(
            "quartic-spline",
            "quadratic (quartic) spline, Eq. 2.9",
            "rho",
            2.0,
            _scaled(lambda s: 1 - sp.Rational(3, 2) * s**2 + s**3 - sp.Rational(3, 16) * s**4),
            lambda p: p,
        ),
        KernelSpec(
            "cubic-bspline",
            "cubic B-spline, Eq. 2.10 (second branch read as (2 - d)^3/4)",
            "rho",
            2.0,
            _scaled(
                lambda s: sp.Piecewise(
                    (1 - sp.Rational(3, 2) * s**2 + sp.Rational(3, 4) * s**3, s < 1), ((2 - s) ** 3 / 4, True)
                )
            ),
            lambda p: p,
        ),
        KernelSpec(
            "revised-gauss",
            "revised Gauss, Eq. 2.11",
            "rho",
            2.0,
            _scaled(lambda s: sp.exp(-(s**2)) - sp.exp(-4)),
            lambda p: p,
        ),
        KernelSpec(
            "rsgf",
            "revised super Gauss (rho^2 - q^2) exp(-q^2), Eq. 2.12, 5.3, 5.9, 5.31",
            "rho",
            4.0,
            lambda q, rho: (rho**2 - q**2) * sp.exp(-(q**2)),
            lambda p: p,
        ),
        KernelSpec(
            "wu-c2",
            "Wu-C2, Table 6.1",
            "d",
            2.0,
            _csrbf(lambda s: (1 - s) ** 5 * (8 + 40 * s + 48 * s**2 + 25 * s**3 + 5 * s**4)),
            lambda p: p,
        ),
        KernelSpec(
            "wu-c4",
            "Wu-C4, Table 6.1",
            "d",
            2.0,
            _csrbf(lambda s: (1 - s) ** 6 * (6 + 36 * s + 82 * s**2 + 72 * s**3 + 30 * s**4 + 5 * s**5)),
            lambda p: p,
        ),
        KernelSpec(
            "wendland-c2", "Wendland-C2, Table 6.1", "d", 2.0, _csrbf(lambda s: (1 - s) ** 4 * (1 + 4 * s)), lambda p: p
        ),
        KernelSpec(
            "wendland-c4",
            "Wendland-C4, Table 6.1",
            "d",
            2.0,
            _csrbf(lambda s: (1 - s) ** 6 * (3 + 18 * s + 35 * s**2)),
            lambda p: p,
        ),
        KernelSpec(
            "wendland-c6",
            "Wendland-C6, Table 6.1",
            "d",
            2.0,
            _csrbf(lambda s: (1 - s) ** 8 * (1 + 8 * s + 25 * s**2 + 32 * s**3)),
            lambda p: p,
        ),
        *(
            KernelSpec(
                f"revised-gauss-{roman.lower()}",
                f"Revised Gauss-{roman}, Table 6.1",
                "d",
                2.0,
                _csrbf(lambda s, n=n: (1 - s**2) ** n * sp.exp(-(s**2))),
                lambda p: p,
            )
            for roman, n in (("I", 4), ("II", 6), ("III", 8), ("IV", 10))
        ),
    )
}


class KernelError(ValueError):
    """A kernel asked for something it does not have (an unknown name, a missing derivative)."""


@dataclass(frozen=True)
class Kernel:
    """A kernel with its parameter fixed: ``rho`` (support in units of h) or shape ``d``."""

    name: str
    parameter: float

    def __post_init__(self):
        if self.name not in KERNELS:
            raise KernelError(f"unknown kernel {self.name!r}; choose one of {sorted(KERNELS)}")
        if not np.isfinite(self.parameter) or self.parameter <= 0:
            raise KernelError(f"kernel parameter must be positive, got {self.parameter!r}")

    @classmethod
    def make(cls, name: str, parameter: float | None = None) -> Kernel:
        spec = KERNELS.get(name)
        if spec is None:
            raise KernelError(f"unknown kernel {name!r}; choose one of {sorted(KERNELS)}")
        return cls(name, float(spec.default if parameter is None else parameter))

    @property
    def spec(self) -> KernelSpec:
        return KERNELS[self.name]

    @property
    def radius(self) -> float:
        """Support radius in units of the smoothing length."""
        return self.spec.radius(self.parameter)

    def __call__(self, offsets: np.ndarray, derivative: tuple[int, ...] | None = None) -> np.ndarray:
        """``D^derivative W`` at scaled offsets ``(..., dim)``; zero outside the support."""
        offsets = np.asarray(offsets, dtype=float)
        dim = offsets.shape[-1]
        # plain ints: numpy integers (multi-indices taken from exponent arrays) hash alike but
        # would print as np.int64(...) in the derivative cache file
        derivative = (0,) * dim if derivative is None else tuple(int(d) for d in derivative)
        func, at_origin = _derivative_function(self.name, self.parameter, dim, derivative)
        if dim <= 2:  # x^2 + y^2 as two products: the einsum's value, at a third of its cost (small arrays)
            q2 = offsets[..., 0] * offsets[..., 0]
            if dim == 2:
                q2 += offsets[..., 1] * offsets[..., 1]
        else:
            q2 = np.einsum("...d,...d->...", offsets, offsets)
        inside = q2 <= (self.radius * (1 + 1e-12)) ** 2
        with np.errstate(all="ignore"):
            values = func(*np.moveaxis(offsets, -1, 0))
        values = np.asarray(values, dtype=float)
        if values.shape != q2.shape or not values.flags.writeable or values.base is not None:  # a constant, a view
            values = np.broadcast_to(values, q2.shape).copy()
        values[q2 == 0] = at_origin
        values[~inside] = 0.0
        return values


def _expression(name: str, parameter: float, dim: int, derivative: tuple[int, ...]):
    xs = sp.symbols(f"X0:{dim}", real=True)
    r = sp.sqrt(sum(x**2 for x in xs))
    q = _q()
    expr = KERNELS[name].profile(q, sp.nsimplify(parameter)).subs(q, r)
    for axis, count in enumerate(derivative):
        if count:
            expr = sp.diff(expr, xs[axis], count)
    return xs, expr


def _one_sided(xs, expr) -> tuple[sp.Expr, sp.Expr]:
    """Limits of ``expr`` at the node along a generic direction and its opposite."""
    t = sp.Symbol("t", positive=True)
    direction = {
        1: [1],
        2: [sp.Rational(3, 5), sp.Rational(4, 5)],
        3: [sp.Rational(2, 7), sp.Rational(3, 7), sp.Rational(6, 7)],
    }[len(xs)]
    plus = sp.limit(expr.subs(dict(zip(xs, [t * c for c in direction], strict=True))), t, 0, "+")
    minus = sp.limit(expr.subs(dict(zip(xs, [-t * c for c in direction], strict=True))), t, 0, "+")
    return plus, minus


@lru_cache(maxsize=64)
def _disk_cache(name: str, parameter: float, dim: int, folder: Path) -> KernelDerivativeCache:
    return KernelDerivativeCache(name, parameter, dim, folder)


@lru_cache(maxsize=512)
def _derivative_function(name: str, parameter: float, dim: int, derivative: tuple[int, ...]):
    """Numpy function for ``D^derivative W`` and its value at the node itself.

    A kernel supplies derivatives only if it is C^1 at the node: the linear and quadratic
    weights have a kink there and supply none (§5.1). Where a higher derivative has different
    one-sided limits at the node (the third derivative of the C^2 kernels Wu-C2 and
    Wendland-C2) the value there is their mean, zero for odd derivatives of a radial kernel;
    this is the value the thesis's Table 6.2 implies (docs/methods.md).

    Derived once per process and kept as printed numpy code in the disk cache
    (:mod:`.kernel_cache`), so later processes skip the symbolic work.
    """
    cache = _disk_cache(name, parameter, dim, default_cache_dir() / "kernels")
    hit = cache.get(derivative)
    if hit is not None:
        return hit
    xs, expr = _expression(name, parameter, dim, derivative)
    if not expr.has(sp.Piecewise) and all(p.exp.is_integer for p in expr.atoms(sp.Pow)):
        # no roots or branches (a profile in q^2: rsgf, revised Gauss): a rational function of
        # exponentials and polynomials, continuous wherever it is defined; if it is defined at the
        # node, both one-sided limits equal its value there
        at_node = expr.subs({x: 0 for x in xs}, simultaneous=True)
        if at_node.is_finite and at_node.is_real:
            return cache.add(derivative, xs, expr, float(at_node))
    plus, minus = _one_sided(xs, expr)
    if not (plus.is_finite and minus.is_finite):
        raise KernelError(f"kernel {name!r} has an unbounded derivative {derivative} at the node")
    if sp.simplify(plus - minus) != 0 and any(derivative):
        for axis in range(dim):
            first = tuple(int(a == axis) for a in range(dim))
            fp, fm = _one_sided(*_expression(name, parameter, dim, first))
            if sp.simplify(fp - fm) != 0:
                raise KernelError(
                    f"kernel {name!r} has no continuous first derivative at the node (its profile has a kink "
                    f"at q = 0), so it has no derivative {derivative}; the DTM methods need kernel derivatives: "
                    "use rsgf, a spline or a CSRBF"
                )
    return cache.add(derivative, xs, expr, float((plus + minus) / 2))
