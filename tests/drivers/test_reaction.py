"""Reaction terms of transient scenes in the DTM in time (drivers/reaction.py): the recursions
against SymPy's series, the Fisher-KPP front against its exact travelling wave."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

import dtmgen
from dtmgen.drivers.reaction import TimeSeries

t = sp.Symbol("t")
u = sp.Function("u")(sp.Symbol("x"))
v = sp.Function("v")(sp.Symbol("x"))


@pytest.mark.parametrize(
    "expr",
    [
        u * (1 - u),
        u**3 - 2 * u * v,
        sp.exp(u),
        sp.log(u),
        u ** sp.Rational(1, 2),
        u**-1,
        pytest.param(sp.sin(u) * sp.cos(v), marks=pytest.mark.slow),
    ],
)
def test_the_time_recursions_reproduce_sympys_series(expr):
    """u(t) and v(t) given by their Taylor coefficients at two 'nodes'; each rule's coefficients
    must be those of SymPy's series of the composition."""
    order = 7
    a = [[1.3, -0.4, 0.25, 0.1, -0.05, 0.02, 0.01, -0.003], [0.7, 0.3, -0.2, 0.05, 0.04, -0.01, 0.002, 0.001]]
    b = [[0.5, 0.2, 0.1, -0.1, 0.03, 0.0, -0.01, 0.002], [-0.2, 0.6, 0.0, 0.1, -0.02, 0.01, 0.0, 0.004]]
    series = TimeSeries(expr, (u, v), lambda e: np.full(2, float(e)), "test")
    series.reset()
    got = np.array(
        [series.push(k, [np.array([a[0][k], a[1][k]]), np.array([b[0][k], b[1][k]])]) for k in range(order + 1)]
    )
    for node in range(2):
        us = sum(sp.Float(c) * t**k for k, c in enumerate(a[node]))
        vs = sum(sp.Float(c) * t**k for k, c in enumerate(b[node]))
        exact = sp.series(expr.xreplace({u: us, v: vs}), t, 0, order + 1).removeO()
        want = [float(exact.coeff(t, k)) for k in range(order + 1)]
        np.testing.assert_allclose(got[:, node], want, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("q", [1, pytest.param(2, marks=pytest.mark.slow), pytest.param(3, marks=pytest.mark.slow)])
def test_fisher_kpp_steps_at_the_taylor_order(q):
    errors = [
        dtmgen.solve(
            "fisher1d",
            dtmgen.SolveOptions(
                method="dtm4",
                order=8,
                spacing=0.125,
                time=dtmgen.TimeOptions(steps=steps, integrator="taylor", time_order=q),
            ),
        ).l2_error_percent
        for steps in (400, 800)
    ]
    assert math.log2(errors[0] / errors[1]) == pytest.approx(q, abs=0.1)


@pytest.mark.slow
def test_fisher_kpp_converges_in_space():
    errors = [
        dtmgen.solve(
            "fisher1d",
            dtmgen.SolveOptions(method="dtm4", order=6, spacing=h, time=dtmgen.TimeOptions(steps=400, time_order=6)),
        ).l2_error_percent
        for h in (0.5, 0.25)
    ]
    assert errors[1] < errors[0] / 30 and errors[1] < 1e-5
