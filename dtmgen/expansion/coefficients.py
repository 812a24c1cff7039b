"""Coordinate-dependent coefficients must be finite on the closed domain (checked before anything
is generated).

A coefficient ``c(x)`` of a term ``c(x) D^a u`` enters the relations through its Taylor
coefficients about every node (Th. 6, 13, Eq. 4.4): a coefficient that is infinite or undefined at
a point of the domain or of a boundary part it acts on (``u/x`` on ``[0, 1]``) has no expansion
there. The check evaluates every coefficient on a grid of points of the closed domain (ends and
corners included) and on the points of each boundary part, and names the term and a point where
it fails.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from ..scene.domains import sample_points
from ..scene.errors import SceneError
from ..scene.model import NORMALS
from ..transform.engine import SceneTransform
from ..transform.relations import TransformedEquation


def check_finite_coefficients(st: SceneTransform, per_axis: int = 17) -> None:
    """Refuse a scene whose PDE or boundary coefficients are not finite on the closed domain."""
    scene = st.scene
    points, _ = sample_points(scene.domain, None, per_axis)
    for eq in st.pde:
        _check_equation(eq, scene.coordinates, points, None, "the domain")
    for part, items in st.boundary.items():
        points, normals = sample_points(scene.domain, part, per_axis)
        for be in items:
            _check_equation(be.equation, scene.coordinates, points, normals, f"boundary part {part!r}")


def _check_equation(eq: TransformedEquation, coordinates, points, normals, place: str) -> None:
    dim = len(coordinates)
    symbols = (*coordinates, *NORMALS[:dim])
    if normals is None:
        normals = np.zeros_like(points)
    for term in eq.terms:
        coefficient = term.coefficient
        if not coefficient.free_symbols & set(symbols):
            if not coefficient.is_finite:
                raise SceneError(f"{eq.label}: the coefficient {coefficient} of a term is not finite")
            continue
        values = _values(coefficient, symbols, points, normals)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            at = ", ".join(f"{c} = {v:.6g}" for c, v in zip(coordinates, points[bad[0]], strict=True))
            factor = " * ".join(_factor_name(f, eq.field_names, coordinates) for f in term.factors)
            raise SceneError(
                f"{eq.label}: the coefficient {coefficient} of {factor} is not finite at {at} (a point of "
                f"{place}); the DTM expands every coefficient in a Taylor series about each node, so coefficients "
                "must be finite on the closed domain: multiply the equation through by the denominator, or "
                "move the domain away from the singularity"
            )


def _values(expr: sp.Expr, symbols, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    func = sp.lambdify(symbols, expr, modules="numpy")
    with np.errstate(all="ignore"):
        try:
            values = func(*points.T, *normals.T)
        except (ZeroDivisionError, ValueError, OverflowError):  # a scalar expression failing at a point
            values = np.array([_scalar(func, p, n) for p, n in zip(points, normals, strict=True)])
    values = np.asarray(values)
    if np.iscomplexobj(values):
        values = np.where(np.abs(values.imag) > 0, np.nan, values.real)
    return np.broadcast_to(values.astype(float), (len(points),))


def _scalar(func, point, normal) -> float:
    try:
        return complex(func(*point, *normal)).real
    except (ZeroDivisionError, ValueError, OverflowError):
        return float("nan")


def _factor_name(factor, field_names, coordinates) -> str:
    name = field_names[factor.field]
    if not any(factor.derivative):
        return name
    spec = ", ".join(f"{c}, {n}" if n > 1 else str(c) for c, n in zip(coordinates, factor.derivative, strict=True) if n)
    return f"diff({name}, {spec})"
