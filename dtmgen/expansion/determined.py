"""Boundary conditions that leave a polynomial undetermined are refused before generation.

Only derivative conditions on every part of a Poisson problem leave a constant free; traction
conditions on every edge of an elastic plate leave its rigid motions (translations, the rotation
``u = -y, v = x``) free. Such a mode is a polynomial of degree below the PDE's order that solves
the homogeneous PDE and satisfies every homogeneous boundary condition. The discrete system would
be singular, or worse, near-singular with a silent shift. :func:`check_determined` looks for these
modes among all polynomials of degree below the highest derivative order (in every field at
once), by evaluating the homogeneous operators at sample points of the domain and of each part
and computing the null space of the resulting matrix.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from ..scene.domains import sample_points
from ..scene.errors import SceneError
from ..scene.model import NORMALS, Scene
from ..transform.multiindex import graded_exponents


def check_determined(scene: Scene, per_axis: int = 7) -> None:
    """Raise :class:`SceneError` naming a polynomial the conditions leave undetermined."""
    degree = max(max(scene.field_orders) - 1, 0)
    coords = scene.coordinates
    dim = len(coords)
    normals = NORMALS[:dim]
    basis = [(f, e) for f in range(len(scene.fields)) for e in graded_exponents(dim, degree)]
    monomial = [sp.Mul(*(c**k for c, k in zip(coords, e, strict=True))) for _, e in basis]
    zero = {f: sp.Integer(0) for f in scene.fields}

    def homogeneous(expr: sp.Expr) -> sp.Expr:
        expr = scene.substitute_parameters(expr)
        return expr - expr.xreplace(zero).doit()

    blocks = []
    pde_points, _ = sample_points(scene.domain, None, per_axis)
    for eq in scene.equations:
        operator = homogeneous(eq.lhs - eq.rhs)
        blocks.append(_columns(operator, scene, basis, monomial, pde_points, None))
    for part in scene.domain.parts:
        points, outward = sample_points(scene.domain, part, per_axis)
        for bc in scene.conditions_on(part):
            for eq in bc.equations:
                operator = homogeneous(eq.lhs - eq.rhs)
                blocks.append(_columns(operator, scene, basis, monomial, points, (normals, outward)))
    matrix = np.vstack(blocks)
    rows = np.abs(matrix).max(axis=1, keepdims=True)  # traction rows carry E0 / (1 - nu0^2) beside unit values
    matrix = matrix / np.where(rows > 0, rows, 1.0)
    scale = np.abs(matrix).max(axis=0, keepdims=True)
    scale[scale == 0] = 1.0
    _, singular, vt = np.linalg.svd(matrix / scale, full_matrices=True)
    rank = int(np.sum(singular > 1e-9 * max(1.0, singular[0] if singular.size else 1.0)))
    if rank == len(basis):
        return
    mode = vt[rank] / scale[0]
    mode /= mode[np.argmax(np.abs(mode))]
    parts = []
    for f, name in enumerate(scene.field_names):
        poly = sum(
            (
                sp.nsimplify(round(float(c), 6)) * m
                for c, (g, _), m in zip(mode, basis, monomial, strict=True)
                if g == f
            ),
            sp.Integer(0),
        )
        if poly != 0:
            parts.append(f"{name} = {sp.sstr(sp.expand(poly))}")
    raise SceneError(
        f"the boundary conditions do not determine the solution: {', '.join(parts)} (with every other field zero) "
        "solves the homogeneous PDE and satisfies every homogeneous boundary condition, so it can be added to any "
        "solution; give a condition on the value (a Dirichlet or Robin condition) on some part, or fix the "
        "rigid motions of a body loaded only by tractions",
        where=scene.origin,
    )


def _columns(operator, scene: Scene, basis, monomial, points: np.ndarray, normal) -> np.ndarray:
    """``(points, basis)``: the homogeneous operator applied to each basis polynomial."""
    coords = scene.coordinates
    out = np.zeros((len(points), len(basis)))
    for j, ((f, _), m) in enumerate(zip(basis, monomial, strict=True)):
        value = operator.xreplace({g: (m if i == f else sp.Integer(0)) for i, g in enumerate(scene.fields)}).doit()
        if value == 0:
            continue
        symbols = coords if normal is None else (*coords, *normal[0])
        args = points.T if normal is None else (*points.T, *normal[1].T)
        with np.errstate(all="ignore"):
            values = sp.lambdify(symbols, value, modules="numpy")(*args)
        out[:, j] = np.nan_to_num(np.broadcast_to(np.asarray(values, dtype=float), (len(points),)))
    return out
