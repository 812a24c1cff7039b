"""Nonlinear relations from the local series: the generated residuals vanish on exact Taylor
coefficients, their Jacobian is the exact derivative, and they agree with the term-by-term
theorems on linear and product equations."""

import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dtmgen import Box, Scene, dirichlet
from dtmgen.codegen.cache import cached_module
from dtmgen.transform import taylor_coefficient, transform
from dtmgen.transform.multiindex import graded_exponents
from dtmgen.transform.series import coefficient_symbol, equation_series

x, y = sp.symbols("x y")
lam = sp.Symbol("lam")
u = sp.Function("u")(x, y)

OPERATORS = {
    "bratu": lambda w: w.diff(x, 2) + w.diff(y, 2) + lam * sp.exp(w),
    "conduction": lambda w: (1 + w**2) * (w.diff(x, 2) + w.diff(y, 2)) + 2 * w * (w.diff(x) ** 2 + w.diff(y) ** 2),
    "burgers": lambda w: w * w.diff(x) - sp.Rational(1, 10) * (w.diff(x, 2) + w.diff(y, 2)),
    "surface": lambda w: (
        (1 + w.diff(y) ** 2) * w.diff(x, 2)
        - 2 * w.diff(x) * w.diff(y) * w.diff(x, y)
        + (1 + w.diff(x) ** 2) * w.diff(y, 2)
    ),
    "root": lambda w: w.diff(x, 2) + w.diff(y, 2) - sp.sqrt(1 + w**2) + sp.sin(w) / (2 + w),
}


def _scene(name, exact):
    lhs = OPERATORS[name](u)
    return Scene(
        name=name,
        coordinates=(x, y),
        fields=(u,),
        parameters={lam: 1},
        equations=(sp.Eq(lhs, lhs.subs(u, exact).doit().subs(lam, 1)),),
        domain=Box([[0, 1], [0, 1]]),
        boundary=(dirichlet("all", u, exact),),
        exact={u: exact},
    )


@pytest.mark.slow
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.sampled_from(sorted(OPERATORS)),
    st.sampled_from(["ssph", "dtm"]),
    st.integers(2, 4),
    st.tuples(st.integers(1, 7), st.integers(1, 7)),
)
def test_generated_residuals_vanish_on_exact_taylor_coefficients(name, family, order, node):
    exact = sp.sin(x + 2 * y) / 3 + sp.exp(x * y / 2) / 4
    scene = _scene(name, exact)
    module = cached_module(scene, order, None, family, keep=("lam",))
    point = tuple(sp.Rational(v, 8) for v in node)
    exponents = [tuple(e) for e in module.EXPONENTS]
    c = np.array([float(taylor_coefficient(exact, (x, y), e, point)) for e in exponents])
    residuals = module.relation_residuals(*map(float, point), c, 1.0)
    assert np.allclose(residuals, 0, atol=1e-12 * max(1, np.abs(c).max()))
    # the Jacobian is the derivative (checked against central differences at a perturbed state)
    state = c + 0.05 * np.cos(np.arange(len(c)))
    jacobian = module.relation_jacobian(*map(float, point), state, 1.0)
    step = 1e-6
    for j in range(len(c)):
        shift = np.zeros(len(c))
        shift[j] = step
        difference = module.relation_residuals(*map(float, point), state + shift, 1.0) - module.relation_residuals(
            *map(float, point), state - shift, 1.0
        )
        assert np.allclose(jacobian[:, j], difference / (2 * step), rtol=1e-6, atol=1e-6)
    slope = module.relation_parameter_derivative(*map(float, point), state, 1.0)[:, 0]
    moved = module.relation_residuals(*map(float, point), state, 1.0 + step) - module.relation_residuals(
        *map(float, point), state, 1.0 - step
    )
    assert np.allclose(slope, moved / (2 * step), rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("name", ["burgers", "surface"])
def test_the_series_relations_are_the_theorems_on_product_equations(name):
    lhs = OPERATORS[name](u)
    st_ = transform(
        Scene(
            name="p",
            coordinates=(x, y),
            fields=(u,),
            equations=(sp.Eq(lhs, 0),),
            domain=Box([[0, 1], [0, 1]]),
            boundary=(dirichlet("all", u, 0),),
        )
    )
    eq = st_.pde[0]
    series = equation_series(lhs, (x, y), (u,), 3)
    for index in graded_exponents(2, 3):
        rel = eq.instantiate(index)
        theorems = rel.lhs({c: coefficient_symbol(c.field, c.exponent) for c in rel.coefficients})
        assert sp.expand(theorems - series[tuple(index)]) == 0, index
