"""Coordinate-dependent coefficients: hand-derived relations, the generated node-dependent rows
against exact Taylor coefficients (hypothesis), convergence on the shipped scenes, refusals."""

import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dtmgen import Box, Scene, SceneError, SolveOptions, dirichlet, load_scene
from dtmgen.codegen.cache import cached_module, generate
from dtmgen.runtime import LocalSystemError, solve
from dtmgen.runtime.elimination import checked_reduction
from dtmgen.scene import scene_from_toml
from dtmgen.testing import assert_converges, assert_relation
from dtmgen.transform import taylor_coefficient
from dtmgen.transform.multiindex import graded_exponents

x, y = sp.symbols("x y")


def _scene_1d(lhs_of, exact, bounds=(0, 2), name="var1d"):
    u = sp.Function("u")(x)
    lhs = lhs_of(u)
    return Scene(
        name=name,
        coordinates=(x,),
        fields=(u,),
        equations=(sp.Eq(lhs, lhs.subs(u, exact).doit()),),
        domain=Box([list(bounds)]),
        boundary=(dirichlet("all", u, exact),),
        exact={u: exact},
    )


# -- golden: hand-derived relations ---------------------------------------------------------------
def test_variable_coefficient_relation_matches_the_hand_derivation():
    """(1 + x^2) u'' + x u' = f: Th. 13 convolutions with C0 = (1 + x_i^2, 2 x_i, 1) and C1 = (x_i, 1)."""
    scene = _scene_1d(lambda u: (1 + x**2) * u.diff(x, 2) + x * u.diff(x), sp.sin(x))
    assert_relation(
        scene,
        "(1 + x^2)*(k+1)*(k+2)*U[k+2] + 2*x*k*(k+1)*U[k+1] + (k-1)*k*U[k] + x*(k+1)*U[k+1] + k*U[k] = F[k]",
        degree=5,
    )
    with pytest.raises(AssertionError, match=r"(?s)at k = \(2,\).*derived relation"):
        # the last shift term of C0 forgotten: (k - 1) k U[k] vanishes below k = 2
        assert_relation(scene, "(1 + x^2)*(k+1)*(k+2)*U[k+2] + 2*x*k*(k+1)*U[k+1] + x*(k+1)*U[k+1] + k*U[k] = F[k]")


def test_two_dimensional_variable_coefficients_in_the_thesis_notation():
    """x u_y + exp(x y) u: the exponential's transform about the node is a sum over its Taylor terms."""
    u = sp.Function("u")(x, y)
    lhs = u.diff(x, 2) + u.diff(y, 2) + x * u.diff(y) + sp.exp(x * y) * u
    exact = sp.sin(x) * sp.cos(y)
    scene = Scene(
        name="var2d",
        coordinates=(x, y),
        fields=(u,),
        equations=(sp.Eq(lhs, lhs.subs(u, exact).doit()),),
        domain=Box([[0, 1], [0, 1]]),
        boundary=(dirichlet("all", u, exact),),
    )
    # the transforms about (x_i, y_i): x -> (x_i, 1), exp(x y) -> exp(x_i y_i) (1, y_i, x_i, ...); the
    # relation is written out for the indices checked (total degree <= 1)
    assert_relation(
        scene,
        "(k+1)*(k+2)*U[k+2,h] + (h+1)*(h+2)*U[k,h+2] + x*(h+1)*U[k,h+1] + k*(h+1)*U[k-1,h+1] + exp(x*y)*U[k,h]"
        " + k*y*exp(x*y)*U[k-1,h] + h*x*exp(x*y)*U[k,h-1] = F[k,h]",
        degree=1,
    )


def test_biharmonic_relation_matches_the_hand_derivation():
    assert_relation(
        "biharmonic2d",
        "D*((k+1)*(k+2)*(k+3)*(k+4)*W[k+4,h] + 2*(k+1)*(k+2)*(h+1)*(h+2)*W[k+2,h+2]"
        " + (h+1)*(h+2)*(h+3)*(h+4)*W[k,h+4]) = F[k,h]",
    )
    assert_relation("beam", "EI*(k+1)*(k+2)*(k+3)*(k+4)*U[k+4] = F[k]", degree=6)


# -- property: the generated node-dependent rows hold for exact Taylor coefficients -------------------
@st.composite
def variable_problems(draw):
    dim = draw(st.integers(1, 2))
    coords = (x, y)[:dim]
    u = sp.Function("u")(*coords)
    small = st.integers(-2, 2)
    # a second-order operator with random polynomial coefficients; the leading one stays positive
    lead = 2 + sum(sp.Rational(draw(st.integers(1, 3)), 2) * c**2 for c in coords)
    lhs = lead * sum((u.diff(c, 2) for c in coords), sp.Integer(0))
    for c in coords:
        lhs += (draw(small) + draw(small) * coords[0] + draw(small) * c * coords[-1]) * u.diff(c)
    lhs += (draw(small) + draw(small) * coords[0] ** 2) * u
    w = [sp.Rational(draw(st.integers(-3, 3)), 4) for _ in coords]
    exact = sp.exp(sum(wi * c for wi, c in zip(w, coords, strict=True))) * sp.cos(sum(coords) / 2)
    node = tuple(sp.Rational(draw(st.integers(1, 15)), 16) for _ in coords)
    order = draw(st.integers(2, 4))
    return coords, u, lhs, exact, node, order


@pytest.mark.slow
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(variable_problems())
def test_generated_node_dependent_rows_hold_for_exact_taylor_coefficients(problem):
    coords, u, lhs, exact, node, order = problem
    scene = Scene(
        name="prop",
        coordinates=coords,
        fields=(u,),
        equations=(sp.Eq(lhs, lhs.subs(u, exact).doit()),),
        domain=Box([[0, 1]] * len(coords)),
        boundary=(dirichlet("all", u, exact),),
    )
    module = cached_module(scene, order, None, "dtm")
    exps = [tuple(e) for e in graded_exponents(len(coords), order)]
    c = np.array([float(taylor_coefficient(exact, coords, e, node)) for e in exps])
    point = [float(v) for v in node]
    rows = module.constraint_rows(*point)
    sources = module.source_coefficients(*point)
    rhs = module.CONSTRAINT_SOURCES @ sources
    assert np.allclose(rows @ c, rhs, rtol=1e-11, atol=1e-11 * np.abs(rows).max() * np.abs(c).max())
    # the reduction rebuilds every coefficient from the free ones and the sources
    reduced, known, _ = checked_reduction(module, *point, sources=sources)
    free = [exps.index(tuple(e)) for _, e in module.FREE]
    rebuilt = reduced @ c[free] + known
    assert np.allclose(rebuilt, c, rtol=1e-10, atol=1e-10 * np.abs(c).max())


# -- generated code ---------------------------------------------------------------------------------
def test_a_variable_coefficient_module_is_deterministic_and_carries_its_node_functions():
    first = generate("diffusion2d", 4, None, "dtm").text
    assert first == generate("diffusion2d", 4, None, "dtm").text
    for name in (
        "def constraint_rows(x, y):",
        "PIVOT_BLOCKS",
        "PIVOT_STRUCTURE",
        "BOUNDARY_ARGUMENTS",
    ):
        assert name in first
    assert "REDUCTION = np.array" not in first and "CONSTRAINTS = np.array" not in first
    assert "def eliminate(" not in first  # the runtime solves the relations (runtime/elimination.py)
    ssph = generate("diffusion2d", 4, None, "ssph").text
    assert "def constraint_rows(x, y):" in ssph and "PIVOT_ROWS" not in ssph
    constant = generate("poisson2d", 4, None, "dtm").text
    assert "constraint_rows" not in constant and "BOUNDARY_ARGUMENTS" not in constant


def test_the_varying_boundary_rows_depend_on_the_node():
    module = cached_module("diffusion2d", 2, None, "dtm")
    assert module.BOUNDARY_ARGUMENTS["right"] == ("x", "y") and module.BOUNDARY_ARGUMENTS["left"] is None
    rows = module.BOUNDARY_ROWS["right"](np.array([1.0, 1.0]), np.array([0.0, 0.5]))
    k = 1 + 1.0 + np.sin(np.pi * np.array([0.0, 0.5])) / 2  # k(1, y) multiplies the normal derivative
    assert np.allclose(rows[:, 0, 1], k)


# -- convergence -----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("scene", "method", "order", "spacings"),
    [
        ("diffusion2d", "dtm4", 2, (1 / 8, 1 / 16, 1 / 32)),
        ("diffusion2d", "ssph", 4, (1 / 8, 1 / 16, 1 / 32)),
        ("diffusion2d", "dtm3", 4, (1 / 8, 1 / 16, 1 / 32)),
        ("graded_plate", "dtm4", 4, (1 / 4, 1 / 8, 1 / 16)),
        ("diffusion3d", "dtm4", 2, (1 / 4, 1 / 8)),
    ],
)
def test_shipped_variable_coefficient_scenes_converge_at_their_nominal_rate(scene, method, order, spacings):
    assert_converges(scene, method, order, spacings)


def test_variable_coefficients_keep_pattern_sharing_on_a_grid():
    """The per-pattern factors are shared: a uniform grid's interior nodes have one pattern."""
    shared = solve("diffusion2d", SolveOptions(method="dtm4", order=2, spacing=1 / 16))
    alone = solve("diffusion2d", SolveOptions(method="dtm4", order=2, spacing=1 / 16, share_patterns=False))
    assert abs(shared.l2_error_percent - alone.l2_error_percent) < 1e-9 * alone.l2_error_percent + 1e-12
    assert np.allclose(shared.values, alone.values, rtol=0, atol=1e-12)


# -- refusals ---------------------------------------------------------------------------------------
def test_a_coefficient_singular_in_the_domain_is_refused_before_anything_is_written(tmp_path):
    text = """
name = "sing"
coordinates = ["x"]
fields = ["u"]
equations = ["diff(u, x, 2) + u/x = 1"]
[domain]
kind = "box"
bounds = [[0, 1]]
[[boundary]]
where = "all"
kind = "dirichlet"
field = "u"
value = "0"
"""
    (tmp_path / "sing.toml").write_text(text)
    from dtmgen.cli import main

    out = tmp_path / "out"
    assert main(["generate", str(tmp_path / "sing.toml"), "--out", str(out)]) == 2
    assert not out.exists()
    with pytest.raises(SceneError, match=r"coefficient 1/x of u is not finite at x = 0 "):
        generate(scene_from_toml(text), 2)


def test_a_boundary_coefficient_singular_on_its_part_is_refused():
    u = sp.Function("u")(x, y)
    nx, ny = sp.symbols("nx ny")
    from dtmgen import boundary_equations

    scene = Scene(
        name="robin",
        coordinates=(x, y),
        fields=(u,),
        equations=(sp.Eq(u.diff(x, 2) + u.diff(y, 2), 0),),
        domain=Box([[0, 1], [0, 1]]),
        boundary=(dirichlet("all", u, 0), boundary_equations("left", [sp.Eq(nx * u.diff(x) + u / y, 0)])),
    )
    with pytest.raises(SceneError, match=r"u/y|1/y.*not finite at x = 0, y = 0 \(a point of boundary part 'left'\)"):
        generate(scene, 2)


def test_dtm1_and_dtm2_refuse_variable_coefficients_with_what_to_use():
    for method in ("dtm1", "dtm2"):
        with pytest.raises(
            LocalSystemError, match=f"{method} does not support coordinate-dependent.*dtm3, dtm4 or ssph"
        ):
            solve("diffusion2d", SolveOptions(method=method, order=2, spacing=0.25))


def test_a_vanishing_leading_coefficient_names_the_node():
    """x u'' + u' = f on [-1, 1]: the principal part degenerates at x = 0, an interior node."""
    scene = _scene_1d(lambda u: x * u.diff(x, 2) + u.diff(x), x * sp.cos(x), bounds=(-1, 1), name="degenerate")
    with pytest.raises(LocalSystemError, match=r"node 10 at \[0\.0\].*leading coefficient of the PDE vanishes"):
        solve(scene, SolveOptions(method="dtm4", order=2, spacing=0.1))


def test_a_vanishing_leading_coefficient_at_a_dirichlet_node_is_no_obstacle():
    scene = _scene_1d(lambda u: x * u.diff(x, 2) + u.diff(x), x * sp.cos(x), bounds=(0, 1), name="degenerate0")
    errors = [solve(scene, SolveOptions(method="dtm4", order=4, spacing=s)).l2_error_percent for s in (0.1, 0.05)]
    assert errors[1] < errors[0] / 8


def test_the_readme_pdes_parse_with_sympy_derivative_syntax():
    base = load_scene("poisson2d")
    for text in (
        "diff(T, x, 2, y, 2)",
        "diff(T, x, y, y)",
        "diff(T, x, 4)",
        "diff(T, (x, 2), y)",
        "diff(diff(T, x), y)",
    ):
        from dtmgen.scene import Namespace, parse_expression

        T = base.fields[0]
        ns = Namespace(symbols={"x": x, "y": y}, fields={"T": T}, coordinates=(x, y))
        expr = parse_expression(text, ns, where="test")
        assert isinstance(expr.doit(), sp.Derivative) and expr.doit().expr == T
    ns = Namespace(symbols={"x": x, "y": y}, fields={"T": base.fields[0]}, coordinates=(x, y))
    from dtmgen.scene import parse_expression

    assert parse_expression("diff(T, (x, 2), y)", ns, where="t") == parse_expression("diff(T, x, 2, y)", ns, where="t")
